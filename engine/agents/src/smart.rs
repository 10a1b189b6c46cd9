//! SmartSimple (SS) and SmartSimple-NoBomb (SS-NB): the paper's opponents, SimpleAgent with
//! an action filter that blocks definitely suicidal actions (see [`super::safety`]).

use super::safety;
use super::simple::SimpleAgent;
use super::{Agent, AgentRng, FastRng};
use rules::action::Action;
use rules::observation::Observation;

/// The order in which SimpleAgent considers moves when nothing else decides (its random
/// fallback's list): the fallbacks tried after its own choice.
pub(crate) const FALLBACK: [Action; 5] = [
    Action::Stop,
    Action::Left,
    Action::Right,
    Action::Up,
    Action::Down,
];

/// SimpleAgent whose choice is replaced, when definitely suicidal, by the first action in
/// SimpleAgent's fallback order (Stop, Left, Right, Up, Down) that is not; Stop if none is.
/// With `no_bomb`, Bomb is never played (SS-NB): a Bomb choice is treated as blocked.
#[derive(Debug)]
pub struct SmartSimpleAgent<R: AgentRng = FastRng> {
    simple: SimpleAgent<R>,
    no_bomb: bool,
}

impl<R: AgentRng> SmartSimpleAgent<R> {
    /// SmartSimple around a SimpleAgent drawing from `rng`.
    pub fn new(rng: R) -> Self {
        SmartSimpleAgent {
            simple: SimpleAgent::new(rng),
            no_bomb: false,
        }
    }

    /// SmartSimple-NoBomb around a SimpleAgent drawing from `rng`.
    pub fn no_bomb(rng: R) -> Self {
        SmartSimpleAgent {
            simple: SimpleAgent::new(rng),
            no_bomb: true,
        }
    }

    /// The random stream of the SimpleAgent inside (to re-seed it).
    pub fn rng_mut(&mut self) -> &mut R {
        self.simple.rng_mut()
    }

    /// Whether this is the NoBomb variant.
    pub fn forbids_bombs(&self) -> bool {
        self.no_bomb
    }
}

impl<R: AgentRng> Agent for SmartSimpleAgent<R> {
    fn act(&mut self, obs: &Observation) -> Action {
        let choice = self.simple.act(obs);
        let allowed = !(self.no_bomb && choice == Action::Bomb);
        if allowed && !safety::is_suicidal(obs, choice) {
            return choice;
        }
        let mut order = arrayvec::ArrayVec::<Action, 6>::new();
        if allowed {
            order.push(choice);
        }
        order.extend(FALLBACK.into_iter().filter(|&a| a != choice));
        safety::first_safe(obs, &order)
    }

    fn reset(&mut self) {
        self.simple.reset();
    }
}
