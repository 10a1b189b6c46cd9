//! The reference's trivial baselines: an agent that always stops and one that acts at
//! random; and a random agent that talks, for radio games.

use super::{Agent, AgentRng, FastRng};
use rules::action::{Action, ALL_ACTIONS};
use rules::config::RADIO_VOCAB_SIZE;
use rules::observation::Observation;
use rules::state::Message;

/// Always Stop (the paper's ST opponent).
#[derive(Debug, Default, Clone)]
pub struct StaticAgent;

impl Agent for StaticAgent {
    fn act(&mut self, _obs: &Observation) -> Action {
        Action::Stop
    }
}

/// Uniform over the six actions (the reference's `RandomAgent`).
#[derive(Debug, Clone)]
pub struct RandomAgent<R: AgentRng = FastRng> {
    rng: R,
}

impl<R: AgentRng> RandomAgent<R> {
    /// A random agent drawing from `rng`.
    pub fn new(rng: R) -> RandomAgent<R> {
        RandomAgent { rng }
    }
}

impl<R: AgentRng> Agent for RandomAgent<R> {
    fn act(&mut self, _obs: &Observation) -> Action {
        ALL_ACTIONS[self.rng.below(6)]
    }
}

/// [`RandomAgent`]'s moves, sending two uniform random words with every action: a partner
/// that talks, for trying radio clients and protocols (the conformance files' `talker`
/// seats play so too).
#[derive(Debug, Clone)]
pub struct TalkerAgent<R: AgentRng = FastRng> {
    rng: R,
}

impl<R: AgentRng> TalkerAgent<R> {
    /// A talker drawing its moves and words from `rng`.
    pub fn new(rng: R) -> TalkerAgent<R> {
        TalkerAgent { rng }
    }
}

impl<R: AgentRng> Agent for TalkerAgent<R> {
    fn act(&mut self, _obs: &Observation) -> Action {
        ALL_ACTIONS[self.rng.below(6)]
    }

    fn message(&mut self) -> Option<Message> {
        let vocab = RADIO_VOCAB_SIZE as usize;
        Some([self.rng.below(vocab) as u8, self.rng.below(vocab) as u8])
    }
}
