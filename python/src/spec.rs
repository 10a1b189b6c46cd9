//! What Python names by string — env ids, agent kinds, feature layouts — read into the
//! engine's values, every unknown name refused with a `ValueError` listing the known ones.

use agents::Agent;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use rules::Config;
use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

/// The config of env id (or short name) `name`.
pub fn config(name: &str) -> PyResult<Config> {
    Config::by_name(name).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// The feature layout called `name`.
pub fn layout(name: &str) -> PyResult<features::Layout> {
    features::Layout::from_name(name).map_err(PyValueError::new_err)
}

/// Policies loaded by path, so that many agents of one file share it.
pub type Policies = HashMap<String, Arc<policy::Policy>>;

/// An engine agent from its spec: a name of the agent registry (`simple`, `smart_simple`,
/// ...) or the path of an ONNX policy file (`….onnx`, played greedily; `….onnx+sample`
/// samples from its softmax), its randomness seeded by `seed`. A policy file is loaded
/// once into `policies`.
pub fn agent(spec: &str, seed: u64, policies: &mut Policies) -> PyResult<Box<dyn Agent>> {
    if let Some((path, pick)) = policy_spec(spec) {
        let policy = match policies.get(path) {
            Some(p) => p.clone(),
            None => {
                let p = load_policy(path)?;
                policies.insert(path.to_string(), p.clone());
                p
            }
        };
        return Ok(Box::new(policy::PolicyAgent::new(policy, pick, seed)));
    }
    agents::registry::create(spec, seed).map_err(|e| {
        PyValueError::new_err(format!("{e}, or the path of an ONNX policy file (….onnx)"))
    })
}

/// The path and pick of a policy spec, if `spec` names an ONNX file.
pub fn policy_spec(spec: &str) -> Option<(&str, policy::Pick)> {
    if let Some(path) = spec.strip_suffix("+sample") {
        return path
            .ends_with(".onnx")
            .then_some((path, policy::Pick::Sample));
    }
    spec.ends_with(".onnx")
        .then_some((spec, policy::Pick::Greedy))
}

/// The ONNX policy at `path`, checked as the server checks an upload.
pub fn load_policy(path: &str) -> PyResult<Arc<policy::Policy>> {
    let name = Path::new(path)
        .file_stem()
        .map_or("policy".into(), |s| s.to_string_lossy().into_owned());
    policy::Policy::load(&name, Path::new(path))
        .map(Arc::new)
        .map_err(|e| PyValueError::new_err(format!("{e:#}")))
}

/// The reference env ids this package plays.
#[pyfunction]
pub fn env_ids() -> Vec<&'static str> {
    rules::config::ENV_IDS.to_vec()
}

/// The engine agents by name, each with what it is.
#[pyfunction]
pub fn agent_names() -> Vec<(&'static str, &'static str)> {
    agents::registry::AGENTS.to_vec()
}

/// The feature layouts (`docs/model.md`), each with its row length.
#[pyfunction]
pub fn feature_layouts() -> Vec<(&'static str, usize)> {
    features::Layout::ALL
        .iter()
        .map(|l| (l.name(), l.row_len()))
        .collect()
}
