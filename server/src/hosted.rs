//! Hosted agents by name: the engine's agents (through its registry) and, later, one
//! `ppo:<name>` agent per ONNX policy file.

use crate::config::ServerConfig;
use engine::agents::{registry, Agent};
use serde::Serialize;

/// One hosted agent as `GET /agents` lists it.
#[derive(Debug, Clone, Serialize, PartialEq, Eq)]
pub struct AgentInfo {
    pub name: String,
    /// `builtin` or `onnx`.
    pub kind: String,
    pub version: String,
}

/// The agents this server hosts.
pub struct AgentHost {}

impl AgentHost {
    /// The engine's agents (and the policies in `config.policies`, once supported).
    pub fn new(_config: &ServerConfig) -> anyhow::Result<AgentHost> {
        Ok(AgentHost {})
    }

    /// Every hosted agent.
    pub fn list(&self) -> Vec<AgentInfo> {
        registry::AGENTS
            .iter()
            .map(|(name, _)| AgentInfo {
                name: name.to_string(),
                kind: "builtin".into(),
                version: env!("CARGO_PKG_VERSION").into(),
            })
            .collect()
    }

    /// Whether `name` is hosted; the error lists the hosted names.
    pub fn check(&self, name: &str) -> Result<(), String> {
        self.create(name, 0).map(drop)
    }

    /// A new agent of `name` for one game (or one `/act` session), seeded by `seed`.
    pub fn create(&self, name: &str, seed: u64) -> Result<Box<dyn Agent>, String> {
        registry::create(name, seed).map_err(|e| e.to_string())
    }
}
