//! A finished game as JSON: the reference network server's replay fields (`board`,
//! `actions`, `mode`, `reward`) plus what re-simulates it exactly — the initial state in
//! `get_json_info()` form, hidden items included, and in radio games the words sent — and
//! who played.

use crate::action::Action;
use crate::config::{Config, MAX_AGENTS};
use crate::json::JsonError;
use crate::outcome::Outcome;
use crate::state::{Message, State};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

/// One recorded game.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Replay {
    /// The initial board, rows of item ids (reference field).
    pub board: Vec<Vec<u8>>,
    /// Each step's actions, one per seat (reference field).
    pub actions: Vec<Vec<u8>>,
    /// The env id (reference field), e.g. `PommeTeamCompetition-v0`.
    pub mode: String,
    /// Final rewards per seat (reference field).
    pub reward: Vec<i8>,
    /// The initial state as `get_json_info()` gives it (each value a JSON string).
    pub initial_state: Map<String, Value>,
    /// Agent name per seat.
    pub agents: Vec<String>,
    /// `Win`, `Tie` or `Incomplete`, and the winning seats.
    pub result: String,
    pub winners: Vec<u8>,
    pub steps: u32,
    /// In radio games, each step's words per seat (`null`: silence), which the teammates
    /// saw; absent in other games.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub messages: Vec<Vec<Option<Message>>>,
}

impl Replay {
    /// Starts the replay of a game of `config` from `initial`.
    pub fn new(config: &Config, initial: &State, agents: Vec<String>) -> Replay {
        Replay {
            board: initial.board.to_rows(),
            actions: Vec::new(),
            mode: config.env_id.clone(),
            reward: Vec::new(),
            initial_state: initial.to_json_info(&[]),
            agents,
            result: "Incomplete".into(),
            winners: Vec::new(),
            steps: 0,
            messages: Vec::new(),
        }
    }

    /// Records one step's actions and, in radio games, the words sent with them.
    pub fn push(&mut self, actions: &[Action], messages: Option<&[Option<Message>]>) {
        self.actions.push(actions.iter().map(|a| a.id()).collect());
        if let Some(m) = messages {
            self.messages.push(m.to_vec());
        }
        self.steps += 1;
    }

    /// Records how the game ended.
    pub fn finish(&mut self, outcome: &Outcome) {
        self.reward = outcome.rewards().to_vec();
        self.result = outcome.info.result.name().to_string();
        self.winners = outcome.info.winners.to_vec();
    }

    /// Plays the recorded actions (and words) from the initial state again: the final
    /// state and the last step's outcome (`None` for a game without steps).
    pub fn resimulate(&self) -> Result<(State, Option<Outcome>), JsonError> {
        self.play_back(|_| {})
    }

    /// [`Replay::resimulate`], showing `visit` every state on the way, the initial one
    /// first.
    pub fn play_back(
        &self,
        mut visit: impl FnMut(&State),
    ) -> Result<(State, Option<Outcome>), JsonError> {
        let config = Config::by_name(&self.mode).map_err(|e| JsonError::Field {
            field: "mode".into(),
            problem: e.to_string(),
        })?;
        let radio = config.rules.game_type.has_radio();
        if !self.messages.is_empty() && (!radio || self.messages.len() != self.actions.len()) {
            return Err(JsonError::Field {
                field: "messages".into(),
                problem: format!(
                    "{} steps of words for {} steps of actions in a {} game",
                    self.messages.len(),
                    self.actions.len(),
                    self.mode
                ),
            });
        }
        let mut state =
            State::from_json_value(Value::Object(self.initial_state.clone()), config.rules)?;
        visit(&state);
        let mut last = None;
        for (i, step) in self.actions.iter().enumerate() {
            let mut actions = [Action::Stop; MAX_AGENTS];
            for (seat, &a) in step.iter().enumerate().take(MAX_AGENTS) {
                actions[seat] = Action::from_id(a).ok_or_else(|| JsonError::Field {
                    field: format!("actions[{i}][{seat}]"),
                    problem: format!("{a} is not an action id (0..=5)"),
                })?;
            }
            if radio {
                let mut said = [None; MAX_AGENTS];
                if let Some(m) = self.messages.get(i) {
                    for (seat, words) in m.iter().enumerate().take(MAX_AGENTS) {
                        said[seat] = *words;
                    }
                }
                state.send(&said);
            }
            last = Some(state.step(&actions));
            visit(&state);
        }
        Ok((state, last))
    }
}
