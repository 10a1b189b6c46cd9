//! A policy as an engine [`Agent`]: a match seat that plays an ONNX policy through the one
//! decision of [`crate::decision`].

use crate::decision::{Pick, Seat};
use crate::file::Policy;
use agents::Agent;
use rules::{Action, Observation};
use std::sync::Arc;

/// An agent over an ONNX policy: each step is [`Seat::decide`] with the policy's one-row
/// inference. A decision that fails (inference error, NaN logits — which a loaded
/// policy's check makes rare) plays Stop and is counted in [`PolicyAgent::failures`].
pub struct PolicyAgent {
    policy: Arc<Policy>,
    seat: Seat,
    row: Box<[f32]>,
    failures: u64,
}

impl PolicyAgent {
    /// An agent playing `policy`, picking by `pick`, its samples drawn from `seed`.
    pub fn new(policy: Arc<Policy>, pick: Pick, seed: u64) -> PolicyAgent {
        PolicyAgent {
            row: vec![0.0; policy.layout().row_len()].into_boxed_slice(),
            seat: policy.seat(pick, seed),
            policy,
            failures: 0,
        }
    }

    /// Decisions that failed and played Stop.
    pub fn failures(&self) -> u64 {
        self.failures
    }
}

impl Agent for PolicyAgent {
    fn act(&mut self, obs: &Observation) -> Action {
        let policy = &self.policy;
        match self
            .seat
            .decide(obs, &mut self.row, |row, out| policy.score(row, out))
        {
            Ok(choice) => choice.action,
            Err(_) => {
                self.failures += 1;
                Action::Stop
            }
        }
    }

    fn reset(&mut self) {
        self.seat.reset();
    }
}
