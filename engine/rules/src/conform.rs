//! Replaying games recorded from the reference (format: `tests/fixtures/conformance/README.md`)
//! and comparing every state, reward, done, info and observation with what was recorded.

use crate::action::Action;
use crate::config::{GameType, Rules, MAX_AGENTS};
use crate::json::JsonError;
use crate::state::{Message, State};
use serde::Deserialize;
use serde_json::Value;
use std::fmt;
use std::io::{BufRead, BufReader, Read};
use std::path::Path;

/// One recorded game.
#[derive(Debug, Clone, Deserialize)]
pub struct Trace {
    pub id: String,
    pub scenario: String,
    pub env: String,
    pub game_type: u8,
    pub board_size: u8,
    pub agent_view_size: Option<u8>,
    pub partially_observable: bool,
    pub max_steps: u32,
    /// Agent kind per seat (`simple`, `random`, `kicker`, `static`).
    pub agents: Vec<String>,
    pub initial_state: Value,
    pub initial_obs: Option<Vec<Value>>,
    pub steps: Vec<TraceStep>,
}

/// One recorded step.
#[derive(Debug, Clone, Deserialize)]
pub struct TraceStep {
    pub actions: Vec<u8>,
    /// In radio games, what each seat sent with its action (`[w1, w2]`) or `null`.
    #[serde(default)]
    pub messages: Option<Vec<Option<Vec<u8>>>>,
    /// The `random.seed` each SimpleAgent seat was given before it acted.
    pub rng_seeds: Vec<Option<u64>>,
    pub state: Value,
    pub rewards: Vec<i64>,
    pub done: bool,
    pub info: Value,
    #[serde(default)]
    pub obs: Option<Vec<Value>>,
}

impl Trace {
    /// The rules of the recorded env. The reference caps blast strength at the view size,
    /// or 10 when the env has none.
    pub fn rules(&self) -> Result<Rules, String> {
        let game_type = GameType::from_id(self.game_type)
            .ok_or_else(|| format!("game {}: unknown game_type {}", self.id, self.game_type))?;
        let view = self.agent_view_size.unwrap_or(0);
        Ok(Rules {
            game_type,
            max_steps: self.max_steps,
            partially_observable: self.partially_observable,
            view_size: view,
            max_blast_strength: Rules::blast_cap(view),
        })
    }

    /// The actions of step `i` as a joint action.
    pub fn actions(&self, i: usize) -> Result<[Action; MAX_AGENTS], String> {
        let mut out = [Action::Stop; MAX_AGENTS];
        for (seat, &a) in self.steps[i].actions.iter().enumerate().take(MAX_AGENTS) {
            out[seat] = Action::from_id(a).ok_or_else(|| {
                format!(
                    "game {} step {}: seat {seat} sent unknown action {a}",
                    self.id,
                    i + 1
                )
            })?;
        }
        Ok(out)
    }

    /// The messages of step `i` (all silent where the recording has none).
    pub fn messages(&self, i: usize) -> Result<[Option<Message>; MAX_AGENTS], String> {
        let mut out = [None; MAX_AGENTS];
        let Some(sent) = &self.steps[i].messages else {
            return Ok(out);
        };
        for (seat, m) in sent.iter().enumerate().take(MAX_AGENTS) {
            out[seat] = match m.as_deref() {
                None => None,
                Some(&[a, b]) => Some([a, b]),
                Some(other) => {
                    return Err(format!(
                        "game {} step {}: seat {seat} sent {} words, a radio message has 2",
                        self.id,
                        i + 1,
                        other.len()
                    ))
                }
            };
        }
        Ok(out)
    }
}

/// Why traces could not be read.
#[derive(Debug, thiserror::Error)]
pub enum TraceError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: line {line}: {message}")]
    Line {
        path: String,
        line: usize,
        message: String,
    },
}

/// Reads a trace file: JSON Lines, gzip-compressed when the name ends in `.gz`.
pub fn read_traces(path: &Path) -> Result<Vec<Trace>, TraceError> {
    let name = path.display().to_string();
    let file = std::fs::File::open(path).map_err(|source| TraceError::Io {
        path: name.clone(),
        source,
    })?;
    let reader: Box<dyn Read> = if name.ends_with(".gz") {
        Box::new(flate2::read::MultiGzDecoder::new(file))
    } else {
        Box::new(file)
    };
    let mut out = Vec::new();
    for (i, line) in BufReader::new(reader).lines().enumerate() {
        let line = line.map_err(|e| TraceError::Line {
            path: name.clone(),
            line: i + 1,
            message: format!("cannot read ({e}); the file may be truncated"),
        })?;
        if line.trim().is_empty() {
            continue;
        }
        let trace: Trace = serde_json::from_str(&line).map_err(|e| TraceError::Line {
            path: name.clone(),
            line: i + 1,
            message: if e.is_eof() {
                format!("the game is cut off ({e}); the file may be truncated")
            } else {
                e.to_string()
            },
        })?;
        out.push(trace);
    }
    Ok(out)
}

/// The first difference between what the reference recorded and what we computed.
#[derive(Debug, Clone, PartialEq)]
pub struct Mismatch {
    pub game: String,
    /// 0 for the initial observations, else the step number (1-based).
    pub step: usize,
    /// The seat whose observation differs, if it is an observation.
    pub seat: Option<usize>,
    /// Path of the differing field, e.g. `state.agents[1].position`.
    pub field: String,
    pub expected: Value,
    pub actual: Value,
}

impl fmt::Display for Mismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "game {} step {}", self.game, self.step)?;
        if let Some(seat) = self.seat {
            write!(f, " seat {seat}")?;
        }
        write!(
            f,
            " field {}: expected {}, got {}",
            self.field, self.expected, self.actual
        )
    }
}

/// Counts from replaying games.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Tally {
    pub games: usize,
    pub steps: usize,
    pub steps_matched: usize,
    pub observations: usize,
    pub observations_matched: usize,
}

impl Tally {
    /// Adds another tally.
    pub fn add(&mut self, o: &Tally) {
        self.games += o.games;
        self.steps += o.steps;
        self.steps_matched += o.steps_matched;
        self.observations += o.observations;
        self.observations_matched += o.observations_matched;
    }

    /// Whether everything counted matched.
    pub fn all_match(&self) -> bool {
        self.steps == self.steps_matched && self.observations == self.observations_matched
    }
}

/// The first path at which `actual` differs from `expected`; numbers compare by value
/// (the traces write whole floats as ints).
pub fn first_difference(
    expected: &Value,
    actual: &Value,
    path: &str,
) -> Option<(String, Value, Value)> {
    match (expected, actual) {
        (Value::Number(a), Value::Number(b)) => {
            (a.as_f64() != b.as_f64()).then(|| (path.to_string(), expected.clone(), actual.clone()))
        }
        (Value::Array(a), Value::Array(b)) => {
            if a.len() != b.len() {
                return Some((format!("{path} (length)"), a.len().into(), b.len().into()));
            }
            a.iter()
                .zip(b)
                .enumerate()
                .find_map(|(i, (x, y))| first_difference(x, y, &format!("{path}[{i}]")))
        }
        (Value::Object(a), Value::Object(b)) => {
            for (k, x) in a {
                let p = format!("{path}.{k}");
                match b.get(k) {
                    Some(y) => {
                        if let Some(d) = first_difference(x, y, &p) {
                            return Some(d);
                        }
                    }
                    None => return Some((p, x.clone(), Value::Null)),
                }
            }
            b.keys()
                .find(|k| !a.contains_key(*k))
                .map(|k| (format!("{path}.{k}"), Value::Null, b[k].clone()))
        }
        _ => (expected != actual).then(|| (path.to_string(), expected.clone(), actual.clone())),
    }
}

fn info_value(outcome: &crate::Outcome) -> Value {
    let mut m = serde_json::Map::new();
    m.insert("result".into(), (outcome.info.result as u8).into());
    if outcome.info.result == crate::GameResult::Win {
        m.insert(
            "winners".into(),
            outcome
                .info
                .winners
                .iter()
                .map(|&w| Value::from(w))
                .collect(),
        );
    }
    Value::Object(m)
}

/// Compares each seat's observation of `state` with the recorded ones.
fn check_observations(
    trace: &Trace,
    step: usize,
    state: &State,
    recorded: &[Value],
    tally: &mut Tally,
) -> Result<(), Box<Mismatch>> {
    for (seat, expected) in recorded.iter().enumerate() {
        tally.observations += 1;
        let actual = state.observation(seat).to_json_value();
        if let Some((field, e, a)) = first_difference(expected, &actual, "obs") {
            return Err(Box::new(Mismatch {
                game: trace.id.clone(),
                step,
                seat: Some(seat),
                field,
                expected: e,
                actual: a,
            }));
        }
        tally.observations_matched += 1;
    }
    Ok(())
}

/// Replays one game. Counts every recorded step and observation; stops at the first
/// mismatch and returns it with the counts so far.
pub fn replay(trace: &Trace) -> (Tally, Result<(), Box<Mismatch>>) {
    let mut tally = Tally {
        games: 1,
        steps: trace.steps.len(),
        ..Tally::default()
    };
    let total_obs: usize = trace.initial_obs.as_ref().map_or(0, Vec::len)
        + trace
            .steps
            .iter()
            .map(|s| s.obs.as_ref().map_or(0, Vec::len))
            .sum::<usize>();
    let fail = |field: String, detail: String, step: usize| {
        Box::new(Mismatch {
            game: trace.id.clone(),
            step,
            seat: None,
            field,
            expected: Value::String("a valid recording".into()),
            actual: Value::String(detail),
        })
    };
    let result = (|| {
        let rules = trace.rules().map_err(|e| fail("game_type".into(), e, 0))?;
        let mut state = State::from_json_value(trace.initial_state.clone(), rules)
            .map_err(|e: JsonError| fail("initial_state".into(), e.to_string(), 0))?;
        let mut obs_tally = Tally::default();
        if let Some(obs) = &trace.initial_obs {
            check_observations(trace, 0, &state, obs, &mut obs_tally)?;
        }
        for (i, step) in trace.steps.iter().enumerate() {
            let n = i + 1;
            let actions = trace.actions(i).map_err(|e| fail("actions".into(), e, n))?;
            let messages = trace
                .messages(i)
                .map_err(|e| fail("messages".into(), e, n))?;
            state.send(&messages);
            let outcome = state.step(&actions);
            let mismatch = |field: String, expected: Value, actual: Value| {
                Box::new(Mismatch {
                    game: trace.id.clone(),
                    step: n,
                    seat: None,
                    field,
                    expected,
                    actual,
                })
            };
            if let Some((f, e, a)) = first_difference(&step.state, &state.to_json_value(), "state")
            {
                return Err(mismatch(f, e, a));
            }
            let rewards: Value = outcome.rewards().iter().map(|&r| Value::from(r)).collect();
            let expected_rewards: Value = step.rewards.iter().map(|&r| Value::from(r)).collect();
            if let Some((f, e, a)) = first_difference(&expected_rewards, &rewards, "rewards") {
                return Err(mismatch(f, e, a));
            }
            if step.done != outcome.done {
                return Err(mismatch(
                    "done".into(),
                    step.done.into(),
                    outcome.done.into(),
                ));
            }
            if let Some((f, e, a)) = first_difference(&step.info, &info_value(&outcome), "info") {
                return Err(mismatch(f, e, a));
            }
            if let Some(obs) = &step.obs {
                check_observations(trace, n, &state, obs, &mut obs_tally)?;
            }
            tally.steps_matched += 1;
            tally.observations_matched = obs_tally.observations_matched;
        }
        tally.observations_matched = obs_tally.observations_matched;
        Ok(())
    })();
    tally.observations = total_obs;
    (tally, result)
}
