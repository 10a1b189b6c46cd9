//! [`NativeAgent`]: an engine agent for Python. In a game it acts on the observation
//! Rust already holds ([`crate::game::Game::act`]), so no dict is built; called on its
//! own it reads a reference observation dict (as JSON). SimpleAgent and SmartSimple draw
//! from a Python-compatible random stream that `seed(s)` sets as `random.seed(s)` would,
//! so they make the reference's decisions exactly.

use crate::spec;
use agents::pyrandom::PyRandom;
use agents::simple::SimpleAgent;
use agents::smart::SmartSimpleAgent;
use agents::Agent;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyList;
use pyo3::IntoPyObjectExt;
use rules::{Move, Observation};
use std::sync::Mutex;

/// The agent inside: the reference's SimpleAgent and its smart variants with a
/// re-seedable Python-compatible stream, or any other engine agent.
enum Inner {
    Simple(SimpleAgent<PyRandom>),
    Smart(SmartSimpleAgent<PyRandom>),
    Other(Box<dyn Agent>),
}

/// An engine agent: `NativeAgent("simple", seed)`, or an ONNX policy file's path.
#[pyclass(module = "pommer._engine")]
pub struct NativeAgent {
    /// In a mutex only because Python objects must be shareable between threads (the
    /// engine's agents are `Send`, not `Sync`); every use holds `&mut self`, which takes
    /// it without locking.
    inner: Mutex<Inner>,
    spec: String,
}

impl NativeAgent {
    fn inner(&mut self) -> &mut Inner {
        self.inner.get_mut().unwrap_or_else(|e| e.into_inner())
    }

    /// The agent's action on `obs` and, in radio games, the words it sends with it (the
    /// `talker` talks; SimpleAgent and its variants are silent).
    pub fn play_on(&mut self, obs: &Observation) -> Move {
        match self.inner() {
            Inner::Simple(a) => a.play(obs),
            Inner::Smart(a) => a.play(obs),
            Inner::Other(a) => a.play(obs),
        }
    }
}

#[pymethods]
impl NativeAgent {
    /// The agent `spec` names (see `pommer._engine.agent_names()`, or a `….onnx` path,
    /// `….onnx+sample` to sample), its randomness seeded by `seed`.
    #[new]
    #[pyo3(signature = (spec, seed = 0))]
    fn new(spec: &str, seed: u64) -> PyResult<NativeAgent> {
        let inner = match spec {
            "simple" => Inner::Simple(SimpleAgent::new(PyRandom::seeded(seed))),
            "smart_simple" => Inner::Smart(SmartSimpleAgent::new(PyRandom::seeded(seed))),
            "smart_simple_nobomb" => {
                Inner::Smart(SmartSimpleAgent::no_bomb(PyRandom::seeded(seed)))
            }
            other => Inner::Other(spec::agent(other, seed, &mut spec::Policies::new())?),
        };
        Ok(NativeAgent {
            inner: Mutex::new(inner),
            spec: spec.to_string(),
        })
    }

    /// Re-seeds the agent's random stream as Python's `random.seed(seed)` seeds it
    /// (SimpleAgent and SmartSimple; other agents refuse).
    fn seed(&mut self, seed: u64) -> PyResult<()> {
        let spec = self.spec.clone();
        match self.inner() {
            Inner::Simple(a) => a.rng_mut().seed(seed),
            Inner::Smart(a) => a.rng_mut().seed(seed),
            Inner::Other(_) => {
                return Err(PyValueError::new_err(format!(
                    "agent '{spec}' has no Python-compatible random stream to seed"
                )))
            }
        }
        Ok(())
    }

    /// The action on one observation, given as the reference's JSON of its dict: an
    /// action id, or in radio games `[action, word, word]` when the agent talks.
    fn act_json<'py>(&mut self, py: Python<'py>, json: &str) -> PyResult<Bound<'py, PyAny>> {
        let obs = Observation::from_json(json)
            .map_err(|e| PyValueError::new_err(format!("the observation: {e}")))?;
        move_object(py, self.play_on(&obs))
    }

    /// Forgets the game played so far (before a new one).
    fn reset(&mut self) {
        match self.inner() {
            Inner::Simple(a) => a.reset(),
            Inner::Smart(a) => a.reset(),
            Inner::Other(a) => a.reset(),
        }
    }

    /// What made this agent.
    #[getter]
    fn spec(&self) -> &str {
        &self.spec
    }
}

/// A move as the reference's agents answer: the action id when silent, else `[action,
/// word, word]` (what [`Game::step`] takes back).
pub fn move_object(py: Python<'_>, play: Move) -> PyResult<Bound<'_, PyAny>> {
    match play.message {
        None => play.action.id().into_bound_py_any(py),
        Some([w1, w2]) => Ok(PyList::new(py, [play.action.id(), w1, w2])?.into_any()),
    }
}
