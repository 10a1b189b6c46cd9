//! `pommer._engine`: the engine's crates as a Python extension module. The Python package
//! `pommer` (beside this crate, in `pommer/`) builds the reference's API, PettingZoo and
//! Gymnasium on top of three classes:
//!
//! - [`game::Game`]: one game — reset, step, the reference's observation dicts and state
//!   JSON, an RGB picture;
//! - [`agent::NativeAgent`]: an engine agent (SimpleAgent and the rest, or an ONNX policy)
//!   that plays inside Rust, or from a reference observation dict;
//! - [`vec_env::VecEnv`]: many games stepped in worker threads without the GIL, writing
//!   feature rows and rewards into numpy arrays it owns.
//!
//! Where the time goes is in `docs/python.md`; the rules themselves live in `rules`.

mod agent;
mod dicts;
mod game;
mod spec;
mod vec_env;

use pyo3::prelude::*;

/// The extension module.
#[pymodule]
fn _engine(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<game::Game>()?;
    m.add_class::<game::Featurizer>()?;
    m.add_class::<agent::NativeAgent>()?;
    m.add_class::<vec_env::VecEnv>()?;
    m.add_function(wrap_pyfunction!(spec::env_ids, m)?)?;
    m.add_function(wrap_pyfunction!(spec::agent_names, m)?)?;
    m.add_function(wrap_pyfunction!(spec::feature_layouts, m)?)?;
    m.add("NUM_ACTIONS", rules::ALL_ACTIONS.len())?;
    Ok(())
}
