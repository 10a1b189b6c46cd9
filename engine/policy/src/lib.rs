//! Playing a policy. A crate of its own above `rules`, `agents` and `features`, so the game
//! and its rule-based agents build without tract, and the one place where an observation
//! becomes a policy's action:
//! - [`decision`]: featurize with the seat's memory, score, filter, pick ([`Seat`]) — what
//!   the server's routes and match seats and the trainer's rollouts all call;
//! - [`meta`]: what a file's metadata says (layout, filter: [`Meta`]), which a seat carries;
//! - [`file`](mod@file): ONNX policy files run with tract ([`Policy`]), checked before anyone plays them;
//! - [`sparse`]: the same MLPs evaluated skipping zero inputs, which [`Policy`] uses where
//!   a file is one;
//! - [`agent`]: a policy as an engine agent ([`PolicyAgent`]), for match seats.

pub mod agent;
pub mod decision;
pub mod file;
pub mod meta;
pub mod sparse;

pub use agent::PolicyAgent;
pub use decision::{Choice, Logits, NoAction, Pick, Seat, NUM_ACTIONS};
pub use file::{check_on_samples, content_hash, load_dir, sample_rows, Policy};
pub use meta::{Meta, ACTION_FILTER_KEY, SUICIDAL_FILTER};
