//! SimpleAgent's decisions in games recorded from the reference: each recorded decision
//! made again from the observation the reference's agent saw, with its RNG re-seeded as the
//! recording says (the rules' side of the recordings is `rules::conform`).

use crate::pyrandom::PyRandom;
use crate::simple::SimpleAgent;
use crate::Agent;
use rules::conform::Trace;
use rules::{Action, Observation, State};

/// Counts from replaying recorded SimpleAgent decisions.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct AgentTally {
    pub decisions: usize,
    pub matched: usize,
    /// Of those, decisions made on observations the reference recorded (the rest see
    /// observations rebuilt by the engine from the recorded actions).
    pub with_recorded_obs: usize,
    pub matched_with_recorded_obs: usize,
    /// One line per differing decision: game, step, seat, expected and actual action.
    pub mismatches: Vec<String>,
}

impl AgentTally {
    /// Adds another tally.
    pub fn add(&mut self, o: AgentTally) {
        self.decisions += o.decisions;
        self.matched += o.matched;
        self.with_recorded_obs += o.with_recorded_obs;
        self.matched_with_recorded_obs += o.matched_with_recorded_obs;
        self.mismatches.extend(o.mismatches);
    }
}

/// Drives every SimpleAgent seat of a recorded game with the observations it saw (the
/// recorded ones where the game has them, else the engine's), re-seeding its Python-
/// compatible RNG with the recorded seed before each decision, and compares each action
/// with the recorded one. Errors only when the recording itself cannot be used.
pub fn replay_simple_agents(trace: &Trace) -> Result<AgentTally, String> {
    let mut tally = AgentTally::default();
    let rules = trace.rules()?;
    let mut state = State::from_json_value(trace.initial_state.clone(), rules)
        .map_err(|e| format!("game {}: initial_state: {e}", trace.id))?;
    let seats: Vec<usize> = (0..trace.agents.len())
        .filter(|&s| trace.agents[s] == "simple")
        .collect();
    let mut agents: Vec<SimpleAgent<PyRandom>> = seats
        .iter()
        .map(|_| SimpleAgent::new(PyRandom::seeded(0)))
        .collect();
    let recorded = trace.initial_obs.is_some();
    for (i, step) in trace.steps.iter().enumerate() {
        let seen = if i == 0 {
            trace.initial_obs.as_ref()
        } else {
            trace.steps[i - 1].obs.as_ref()
        };
        for (agent, &seat) in agents.iter_mut().zip(&seats) {
            let at = format!("game {} step {} seat {seat}", trace.id, i + 1);
            let expected = *step
                .actions
                .get(seat)
                .ok_or_else(|| format!("{at}: no recorded action"))?;
            if !state.agents[seat].alive {
                if expected != 0 {
                    return Err(format!("{at}: a dead seat sent action {expected}"));
                }
                continue;
            }
            let obs = match seen.and_then(|all| all.get(seat)) {
                Some(v) => Observation::from_json_value(v)
                    .map_err(|e| format!("{at}: recorded observation: {e}"))?,
                None => state.observation(seat),
            };
            let seed = step
                .rng_seeds
                .get(seat)
                .copied()
                .flatten()
                .ok_or_else(|| format!("{at}: no rng seed"))?;
            agent.rng_mut().seed(seed);
            let actual = agent.act(&obs).id();
            tally.decisions += 1;
            tally.with_recorded_obs += recorded as usize;
            if actual == expected {
                tally.matched += 1;
                tally.matched_with_recorded_obs += recorded as usize;
            } else {
                let name = |a: u8| Action::from_id(a).map_or("?", Action::name);
                tally.mismatches.push(format!(
                    "{at}: expected {} ({expected}), got {} ({actual})",
                    name(expected),
                    name(actual)
                ));
            }
        }
        state.send(&trace.messages(i)?);
        state.step(&trace.actions(i)?);
    }
    Ok(tally)
}
