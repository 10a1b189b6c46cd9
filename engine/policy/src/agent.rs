//! A policy as an engine [`Agent`]: a match seat that plays an ONNX policy through the one
//! decision of [`crate::decision`].

use crate::decision::{Pick, Seat};
use crate::file::Policy;
use agents::Agent;
use rules::{Action, Observation};
use std::sync::Arc;

/// An agent over an ONNX policy: each step is [`Seat::decide`] with the policy's one-row
/// inference. A decision that fails (inference error, NaN logits — which a loaded
/// policy's check makes rare) plays Stop: an agent must answer every step.
pub struct PolicyAgent {
    policy: Arc<Policy>,
    seat: Seat,
    row: Box<[f32]>,
}

impl PolicyAgent {
    /// An agent playing `policy`, picking by `pick`, its samples drawn from `seed`.
    pub fn new(policy: Arc<Policy>, pick: Pick, seed: u64) -> PolicyAgent {
        PolicyAgent {
            row: vec![0.0; policy.layout().row_len()].into_boxed_slice(),
            seat: policy.seat(pick, seed),
            policy,
        }
    }
}

impl Agent for PolicyAgent {
    fn act(&mut self, obs: &Observation) -> Action {
        let policy = &self.policy;
        self.seat
            .decide(obs, &mut self.row, |row, out| policy.score(row, out))
            .map_or(Action::Stop, |choice| choice.action)
    }

    fn reset(&mut self) {
        self.seat.reset();
    }
}
