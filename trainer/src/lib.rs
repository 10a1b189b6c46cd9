//! Reproduces "School of hard knocks: Curriculum analysis for Pommerman with a fixed
//! computational budget" on this project's engine: imitation of SimpleAgent, then vanilla
//! PPO with GAE over a budget of games and a curriculum of opponents, with the paper's
//! shaped reward; ONNX checkpoints as `docs/model.md` defines them.
//!
//! One concept per module:
//! - [`config`]: every hyperparameter, paper defaults.
//! - [`model`]: the policy and value MLPs (plain weights, sparse one-row inference).
//! - [`nn`]: their training arithmetic: sparse batched forward and backward, Adam.
//! - [`netfile`]: the learner's state file for resuming.
//! - [`store`]: compact storage of feature rows.
//! - [`onnx`]: writing (and reading back) the ONNX policy files.
//! - [`imitation`]: SimpleAgent games and supervised training.
//! - the tracking module (Eq. 1, Table 1) is `features::reward`, shared with the Python
//!   package's vectorised env.
//! - [`curriculum`]: the paper's presets, scaling, custom curricula, the cycle schedule.
//! - [`ppo`]: GAE, the clipped loss, the learner.
//! - [`rollout`]: playing a cycle's games on worker threads.
//! - [`run`]: the run directory, checkpoints, metrics, resume, publishing; [`files`]: its
//!   files written whole or not at all.
//! - [`eval`]: win/loss/tie tables with intervals.
//! - [`metrics`]: a run's metrics.jsonl read back; training win rates per opponent.
//! - [`plot`]: PNG training curves from run directories (the paper's figures).

pub mod config;
pub mod curriculum;
pub mod eval;
pub mod files;
pub mod imitation;
pub mod metrics;
pub mod model;
pub mod netfile;
pub mod nn;
pub mod onnx;
pub mod plot;
pub mod ppo;
pub mod rollout;
pub mod run;
pub mod store;
pub mod study;
