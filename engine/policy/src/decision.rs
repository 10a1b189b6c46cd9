//! The one policy decision: featurize this observation (with this seat's memory), score the
//! row with the network, apply the action filter the policy file asks for, pick the action
//! greedily or by sampling. Every player of a policy goes through a [`Seat`] — match seats
//! ([`crate::PolicyAgent`]), the server's `/act` and agent-protocol routes, the trainer's
//! rollouts and evaluation — so the same observation, memory, policy and seed give the
//! same action wherever it is played, with one rule for NaN.

use crate::meta::Meta;
use agents::safety::block_suicidal;
use agents::FastRng;
use features::{Layout, Memory};
use rand::{Rng, SeedableRng};
use rules::{Action, Observation, ALL_ACTIONS};
use std::fmt;

/// Actions a policy scores (Stop, Up, Down, Left, Right, Bomb).
pub const NUM_ACTIONS: usize = 6;

/// Logits over the six actions.
pub type Logits = [f32; NUM_ACTIONS];

/// How a seat picks its action from the (filtered) logits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pick {
    /// The action of the largest logit (the first of equals).
    Greedy,
    /// An action drawn from the softmax of the logits, as a PPO policy was trained.
    Sample,
}

/// Logits from which no action can be picked: every one is NaN. A loaded policy's check
/// refuses files that give NaN on sample observations, so this means a broken input or
/// model; callers report it instead of playing an arbitrary action.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoAction(pub Logits);

impl fmt::Display for NoAction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "the policy gave no usable logit: {:?}", self.0)
    }
}

impl std::error::Error for NoAction {}

/// What a seat decided, with what a learner records of it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Choice {
    pub action: Action,
    /// The logits after the action filter: the distribution the action was chosen from.
    pub logits: Logits,
    /// The actions the filter blocked, as bits (bit `a` for action `a`).
    pub blocked: u8,
}

impl Choice {
    /// The log-probability of the chosen action under the softmax of [`Choice::logits`].
    pub fn log_prob(&self) -> f32 {
        let l = &self.logits;
        let max = finite_max(l);
        let sum: f32 = l
            .iter()
            .filter(|x| !x.is_nan())
            .map(|x| (x - max).exp())
            .sum();
        l[self.action.id() as usize] - max - sum.ln()
    }
}

/// One seat playing a policy through a game: the layout and filter its file names, how it
/// picks, what it remembers of the game so far and the generator of its sampled actions.
/// A plain value: no allocation per decision.
#[derive(Clone, Debug)]
pub struct Seat {
    meta: Meta,
    pick: Pick,
    memory: Memory,
    rng: FastRng,
    seed: u64,
}

impl Seat {
    /// A seat of a policy with metadata `meta`, picking by `pick`, its samples drawn from
    /// `seed`.
    pub fn new(meta: Meta, pick: Pick, seed: u64) -> Seat {
        Seat {
            meta,
            pick,
            memory: Memory::new(),
            rng: FastRng::seed_from_u64(seed),
            seed,
        }
    }

    /// The layout of the rows [`Seat::featurize`] writes.
    pub fn layout(&self) -> Layout {
        self.meta.layout
    }

    /// Forgets the game: a fresh memory and the generator back at its seed.
    pub fn reset(&mut self) {
        *self = Seat::new(self.meta, self.pick, self.seed);
    }

    /// Writes the row of `obs`, the next observation of this seat's game, into `row`
    /// (`layout().row_len()` floats), remembering it for the layouts that use memory.
    pub fn featurize(&mut self, obs: &Observation, row: &mut [f32]) {
        self.meta
            .layout
            .featurize_remembering(obs, &mut self.memory, row);
    }

    /// Chooses from the network's `logits` for `obs`: the file's action filter, then the
    /// pick. NaN logits never win and are never drawn; an error when all are NaN.
    pub fn choose(&mut self, obs: &Observation, mut logits: Logits) -> Result<Choice, NoAction> {
        let blocked = if self.meta.action_filter {
            block_suicidal(obs, &mut logits)
        } else {
            0
        };
        let action = match self.pick {
            Pick::Greedy => greedy(&logits),
            Pick::Sample => sample(&logits, &mut self.rng),
        }
        .ok_or(NoAction(logits))?;
        Ok(Choice {
            action: ALL_ACTIONS[action],
            logits,
            blocked,
        })
    }

    /// The whole decision for `obs`: featurize into `row`, score it with `score` (the
    /// network: one row in, six logits out), choose.
    pub fn decide(
        &mut self,
        obs: &Observation,
        row: &mut [f32],
        score: impl FnOnce(&[f32], &mut Logits) -> anyhow::Result<()>,
    ) -> anyhow::Result<Choice> {
        self.featurize(obs, row);
        let mut logits = [0.0; NUM_ACTIONS];
        score(row, &mut logits)?;
        Ok(self.choose(obs, logits)?)
    }
}

/// The largest logit that is not NaN (`-inf` when there is none).
fn finite_max(logits: &Logits) -> f32 {
    logits
        .iter()
        .copied()
        .filter(|x| !x.is_nan())
        .fold(f32::NEG_INFINITY, f32::max)
}

/// The index of the largest logit, the first of equals; NaN never wins. `None` when every
/// logit is NaN.
pub fn greedy(logits: &Logits) -> Option<usize> {
    let mut best: Option<usize> = None;
    for (i, &l) in logits.iter().enumerate() {
        if !l.is_nan() && best.is_none_or(|b| l > logits[b]) {
            best = Some(i);
        }
    }
    best
}

/// An index drawn from the softmax of the logits (NaN ones have no mass); the greedy one
/// when no logit has mass (all `-inf` or NaN). `None` when every logit is NaN.
pub fn sample(logits: &Logits, rng: &mut impl Rng) -> Option<usize> {
    let max = finite_max(logits);
    let mut p = [0f64; NUM_ACTIONS];
    let mut total = 0.0;
    for (pi, &l) in p.iter_mut().zip(logits) {
        let e = ((l - max) as f64).exp();
        *pi = if e.is_finite() { e } else { 0.0 };
        total += *pi;
    }
    if total <= 0.0 {
        return greedy(logits);
    }
    let mut u = rng.random::<f64>() * total;
    for (i, &pi) in p.iter().enumerate() {
        if u < pi {
            return Some(i);
        }
        u -= pi;
    }
    // Rounding left `u` past the last bucket: the last action with any probability.
    p.iter().rposition(|&pi| pi > 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn greedy_takes_the_first_largest_and_nan_never_wins() {
        assert_eq!(greedy(&[0.0, 1.0, 3.0, 3.0, -1.0, 2.0]), Some(2));
        assert_eq!(greedy(&[f32::NAN, 1.0, 0.0, 0.0, 0.0, 0.0]), Some(1));
        assert_eq!(greedy(&[0.0, f32::NAN, 1.0, 0.0, 0.0, 0.0]), Some(2));
        assert_eq!(greedy(&[f32::NEG_INFINITY; 6]), Some(0));
        assert_eq!(greedy(&[f32::NAN; 6]), None);
    }

    #[test]
    fn sampling_follows_the_softmax_and_skips_nan() {
        let mut rng = FastRng::seed_from_u64(1);
        let logits = [0.0, (2.0f32).ln(), f32::NEG_INFINITY, 0.0, f32::NAN, 0.0];
        let mut counts = [0usize; 6];
        let n = 60_000;
        for _ in 0..n {
            counts[sample(&logits, &mut rng).unwrap()] += 1;
        }
        // Probabilities 1/6, 2/6, 0, 1/6, 0, 1/6 (of the five with mass).
        assert_eq!((counts[2], counts[4]), (0, 0));
        for (i, want) in [(0, 1.0 / 5.0), (1, 2.0 / 5.0), (3, 1.0 / 5.0)] {
            let got = counts[i] as f64 / n as f64;
            assert!((got - want).abs() < 0.01, "action {i}: {got} vs {want}");
        }
        let huge = [1e30, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert_eq!(sample(&huge, &mut rng), Some(0));
        assert_eq!(sample(&[f32::NAN; 6], &mut rng), None);
    }

    #[test]
    fn a_seat_chooses_refuses_all_nan_and_replays_after_reset() {
        let game = rules::Game::new(rules::Config::team()).unwrap();
        let obs = game.new_initial_state(3).observation(0);
        let meta = Meta {
            layout: Layout::Egocentric,
            action_filter: false,
        };
        let mut seat = Seat::new(meta, Pick::Greedy, 0);
        let c = seat.choose(&obs, [0.0, 0.0, 5.0, 0.0, 0.0, 1.0]).unwrap();
        assert_eq!((c.action, c.blocked), (Action::Down, 0));
        assert!((c.log_prob() - (5.0 - (5.0f32.exp() + 1.0f32.exp() + 4.0).ln())).abs() < 1e-5);
        let err = seat.choose(&obs, [f32::NAN; 6]).unwrap_err();
        assert!(err.0.iter().all(|l| l.is_nan()), "{err}");
        let mut sampler = Seat::new(meta, Pick::Sample, 9);
        let flat = [0.0; 6];
        let first: Vec<Action> = (0..20)
            .map(|_| sampler.choose(&obs, flat).unwrap().action)
            .collect();
        sampler.reset();
        let again: Vec<Action> = (0..20)
            .map(|_| sampler.choose(&obs, flat).unwrap().action)
            .collect();
        assert_eq!(first, again);
        assert!(first.iter().any(|&a| a != first[0]), "flat logits vary");
    }
}
