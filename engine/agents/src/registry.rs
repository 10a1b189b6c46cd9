//! Agents by name: the one place that the CLI, the server and the trainer create agents.

use super::basic::{RandomAgent, StaticAgent, TalkerAgent};
use super::search::{SearchAgent, DEFAULT_SEARCH_MS};
use super::simple::SimpleAgent;
use super::smart::SmartSimpleAgent;
use super::{Agent, FastRng};
use rand::SeedableRng;
use std::fmt;

/// The names [`create`] knows, with what each is.
pub const AGENTS: [(&str, &str); 6] = [
    ("static", "always Stop"),
    ("random", "uniform over the six actions"),
    ("simple", "the reference SimpleAgent, exactly"),
    (
        "smart_simple",
        "SimpleAgent that never takes a definitely suicidal action (SS)",
    ),
    (
        "smart_simple_nobomb",
        "SmartSimple that never lays bombs (SS-NB)",
    ),
    (
        "talker",
        "random, sending two random words with each action in radio games",
    ),
];

/// Agents that plan with the engine, spending milliseconds of CPU per move: [`create`]
/// makes them (for `pommer battle`, the trainer's opponents and evaluations), but the
/// server does not host them yet, as every hosted agent must have its CPU bounded per
/// client first.
pub const PLANNERS: [(&str, &str); 1] = [(
    "search",
    "plans with the engine: rollouts of SimpleAgents from its own observation, per move within --search-ms",
)];

/// Whether [`create`] knows `name`.
pub fn known(name: &str) -> bool {
    AGENTS.iter().chain(&PLANNERS).any(|(n, _)| *n == name)
}

/// Settings of the agents that have any (from the command line of whoever hosts them).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Options {
    /// `search`'s budget per move, in milliseconds (`--search-ms`).
    pub search_ms: u32,
}

impl Default for Options {
    fn default() -> Options {
        Options {
            search_ms: DEFAULT_SEARCH_MS,
        }
    }
}

/// A name that [`create`] does not know.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnknownAgent(pub String);

impl fmt::Display for UnknownAgent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let names: Vec<&str> = AGENTS.iter().chain(&PLANNERS).map(|(n, _)| *n).collect();
        write!(
            f,
            "unknown agent '{}': known agents are {}",
            self.0,
            names.join(", ")
        )
    }
}

impl std::error::Error for UnknownAgent {}

/// A new agent of kind `name`, its randomness seeded by `seed`, with the default
/// [`Options`].
pub fn create(name: &str, seed: u64) -> Result<Box<dyn Agent>, UnknownAgent> {
    create_with(name, seed, Options::default())
}

/// A new agent of kind `name`, its randomness seeded by `seed`, set up by `options`.
pub fn create_with(
    name: &str,
    seed: u64,
    options: Options,
) -> Result<Box<dyn Agent>, UnknownAgent> {
    let rng = || FastRng::seed_from_u64(seed);
    Ok(match name {
        "static" => Box::new(StaticAgent),
        "random" => Box::new(RandomAgent::new(rng())),
        "simple" => Box::new(SimpleAgent::new(rng())),
        "smart_simple" => Box::new(SmartSimpleAgent::new(rng())),
        "smart_simple_nobomb" => Box::new(SmartSimpleAgent::no_bomb(rng())),
        "talker" => Box::new(TalkerAgent::new(rng())),
        "search" => Box::new(SearchAgent::new(options.search_ms, seed)),
        _ => return Err(UnknownAgent(name.to_string())),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_listed_name_creates_an_agent_and_others_are_refused_with_the_list() {
        for (name, _) in AGENTS.iter().chain(&PLANNERS) {
            assert!(create(name, 1).is_ok(), "{name}");
            assert!(known(name));
        }
        assert!(!known("simpel"));
        let err = create("simpel", 1).err().unwrap().to_string();
        assert_eq!(
            err,
            "unknown agent 'simpel': known agents are static, random, simple, smart_simple, smart_simple_nobomb, talker, search"
        );
    }
}
