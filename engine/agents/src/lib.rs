//! The reference's baseline agents and the paper's opponents, behind one [`Agent`] trait
//! that matches, the server and the trainer use, created by name from [`registry`].

pub mod basic;
pub mod battle;
pub mod conform;
pub mod pyrandom;
pub mod registry;
pub mod safety;
pub mod search;
pub mod simple;
pub mod smart;

use rules::state::Message;
use rules::{Action, Move, Observation};

/// Something that picks an action from an observation, once per step of a game.
pub trait Agent: Send {
    /// The action for this step. Called only while the agent is alive.
    fn act(&mut self, obs: &Observation) -> Action;

    /// In radio games, the words sent with the action [`Agent::act`] just chose (read once
    /// after each `act`); `None`, the default, is silence — what the reference's agents,
    /// which answer a bare action id, send.
    fn message(&mut self) -> Option<Message> {
        None
    }

    /// [`Agent::act`] with, in radio games, the words [`Agent::message`] sends with it:
    /// what a match seat, the HTTP agent protocol and `/act` play.
    fn play(&mut self, obs: &Observation) -> Move {
        let action = self.act(obs);
        let message = if obs.game_type.has_radio() {
            self.message()
        } else {
            None
        };
        Move { action, message }
    }

    /// Forgets everything about the previous game (called before a new one).
    fn reset(&mut self) {}
}

/// A source of randomness for agents, with the two draws the reference's agents make
/// through Python's `random` module.
pub trait AgentRng: Send {
    /// Whether an agent drawing from this stream must make every draw the reference makes,
    /// in the reference's order, so that from the reference's seed it takes the
    /// reference's actions (true for [`PyRandom`](pyrandom::PyRandom)); otherwise it draws
    /// only what decides its action: the same policy, every action as likely given the
    /// observation, from fewer draws.
    const REPLAYS_REFERENCE: bool;
    /// A float uniform in [0, 1) (`random.random()`).
    fn random(&mut self) -> f64;
    /// An index uniform in `0..n`, `n > 0` (what `random.choice` draws).
    fn below(&mut self, n: usize) -> usize;
}

/// The fast generator agents use outside tests.
pub type FastRng = rand::rngs::SmallRng;

impl AgentRng for FastRng {
    const REPLAYS_REFERENCE: bool = false;
    #[inline]
    fn random(&mut self) -> f64 {
        rand::Rng::random(self)
    }
    #[inline]
    fn below(&mut self, n: usize) -> usize {
        rand::Rng::random_range(self, 0..n)
    }
}
