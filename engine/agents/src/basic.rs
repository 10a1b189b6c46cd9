//! The reference's trivial baselines: an agent that always stops and one that acts at random.

use super::{Agent, AgentRng, FastRng};
use rules::action::{Action, ALL_ACTIONS};
use rules::observation::Observation;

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
