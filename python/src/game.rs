//! [`Game`]: one game for Python — the engine's [`rules::State`] with the observations
//! after its last step, the reference's state JSON in and out, and an RGB picture. The
//! reference's env class (`pommer.envs.Pomme`) is Python around this.

use crate::agent::{move_object, NativeAgent};
use crate::dicts;
use crate::spec;
use numpy::{PyArray3, PyArrayMethods};
use pyo3::exceptions::{PyIndexError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rand::SeedableRng;
use rules::{Action, GameRng, Move, Observation, Outcome, State, MAX_AGENTS};

/// One game of an env id: its state, each seat's observation after the last step, the
/// actions of that step, and the generator new boards are drawn from.
#[pyclass(module = "pommer._engine")]
pub struct Game {
    game: rules::Game,
    state: State,
    obs: [Observation; MAX_AGENTS],
    outcome: Outcome,
    /// The last step's actions (the reference's `_intended_actions`).
    intended: Vec<Action>,
    rng: GameRng,
}

/// One observer's feature rows along a game (`docs/model.md`): the layout and, for
/// memory layouts, what the observer remembers. Featurize once per step.
#[pyclass(module = "pommer._engine")]
pub struct Featurizer {
    layout: features::Layout,
    memory: features::Memory,
}

#[pymethods]
impl Featurizer {
    /// Rows of layout `layout` (`egocentric`, `egocentric_memory` or `board`).
    #[new]
    fn new(layout: &str) -> PyResult<Featurizer> {
        Ok(Featurizer {
            layout: spec::layout(layout)?,
            memory: features::Memory::new(),
        })
    }

    /// The row of `seat`'s observation in `game` now, as a new float32 array.
    fn featurize<'py>(
        &mut self,
        py: Python<'py>,
        game: &Game,
        seat: usize,
    ) -> PyResult<Bound<'py, numpy::PyArray1<f32>>> {
        let obs = &game.obs[game.seat(seat)?];
        let mut row = vec![0.0; self.layout.row_len()];
        self.layout
            .featurize_remembering(obs, &mut self.memory, &mut row);
        Ok(numpy::PyArray1::from_vec(py, row))
    }

    /// Forgets what was seen (before a new game).
    fn reset(&mut self) {
        self.memory = features::Memory::new();
    }

    /// Values per row.
    #[getter]
    fn row_len(&self) -> usize {
        self.layout.row_len()
    }
}

/// `actions` as the engine's, checked: one action id 0-5 per seat in play.
pub fn actions_of(raw: &[i64], seats: usize) -> PyResult<[Action; MAX_AGENTS]> {
    if raw.len() != seats {
        return Err(PyValueError::new_err(format!(
            "actions: {} given, this game has {seats} agents",
            raw.len()
        )));
    }
    let mut out = [Action::Stop; MAX_AGENTS];
    for (seat, (&a, o)) in raw.iter().zip(out.iter_mut()).enumerate() {
        *o = u8::try_from(a)
            .ok()
            .and_then(Action::from_id)
            .ok_or_else(|| {
                PyValueError::new_err(format!(
                    "actions[{seat}]: {a} is not an action (0 Stop, 1 Up, 2 Down, 3 Left, 4 Right, 5 Bomb)"
                ))
            })?;
    }
    Ok(out)
}

impl Game {
    fn observe(&mut self) {
        self.state
            .observe_all(&mut self.obs[..self.game.num_agents()]);
    }

    fn seat(&self, seat: usize) -> PyResult<usize> {
        if seat < self.game.num_agents() {
            Ok(seat)
        } else {
            Err(PyIndexError::new_err(format!(
                "seat {seat}: this game has {} agents",
                self.game.num_agents()
            )))
        }
    }
}

#[pymethods]
impl Game {
    /// A game of env id `env_id` (see `pommer.REGISTRY`), its boards drawn from `seed`.
    #[new]
    #[pyo3(signature = (env_id, seed = 0))]
    fn new(env_id: &str, seed: u64) -> PyResult<Game> {
        let config = spec::config(env_id)?;
        let game = rules::Game::new(config).map_err(PyValueError::new_err)?;
        let mut rng = GameRng::seed_from_u64(seed);
        let state = game.new_initial_state_with(&mut rng);
        let size = game.config().board_size;
        let outcome = Outcome::of(&state);
        let mut g = Game {
            game,
            state,
            obs: std::array::from_fn(|_| Observation::empty(size)),
            outcome,
            intended: Vec::new(),
            rng,
        };
        g.observe();
        Ok(g)
    }

    /// Draws the next boards from `seed` (the same seed, the same sequence of games).
    fn seed(&mut self, seed: u64) {
        self.rng = GameRng::seed_from_u64(seed);
    }

    /// A new game: the next board of the generator.
    fn reset(&mut self) {
        self.game.reset(&mut self.state, &mut self.rng);
        self.outcome = Outcome::of(&self.state);
        self.intended.clear();
        self.observe();
    }

    /// A new game that is the reference's own for `seed`: the board, items and agents that
    /// `random.seed(seed); env.reset()` gives in the reference (`rules::boardgen::reference`,
    /// exact for CPython 3.8 to 3.10). The fast generator's sequence is left as it was.
    fn reset_reference(&mut self, seed: u64) -> PyResult<()> {
        self.state = self
            .game
            .reference_initial_state(seed)
            .map_err(PyValueError::new_err)?;
        self.outcome = Outcome::of(&self.state);
        self.intended.clear();
        self.observe();
        Ok(())
    }

    /// Plays one step with one action per seat — an action id, or in the radio game
    /// `[action, word, word]` as the reference's radio env takes it — and returns
    /// `(rewards, done)` (the info dict is [`Game::info`]).
    fn step(&mut self, actions: Vec<Bound<'_, PyAny>>) -> PyResult<(Vec<i8>, bool)> {
        let n = self.game.num_agents();
        let mut ids = Vec::with_capacity(n);
        let mut messages = [None; MAX_AGENTS];
        for (seat, a) in actions.iter().enumerate() {
            match a.extract::<i64>() {
                Ok(id) => ids.push(id),
                Err(_) => {
                    let (id, message) = radio_action(a, seat, self.game.config())?;
                    ids.push(id);
                    if let Some(m) = messages.get_mut(seat) {
                        *m = Some(message);
                    }
                }
            }
        }
        let actions = actions_of(&ids, n)?;
        if self.game.config().rules.game_type.has_radio() {
            self.state.send(&messages);
        }
        self.outcome = self.state.step(&actions);
        self.intended.clear();
        self.intended.extend_from_slice(&actions[..n]);
        self.observe();
        Ok((self.outcome.rewards().to_vec(), self.outcome.done))
    }

    /// [`Game::step`] and what the reference's `env.step` returns, in one call:
    /// `(observations, rewards, done, info)`.
    #[allow(clippy::type_complexity)]
    fn step_observe<'py>(
        &mut self,
        py: Python<'py>,
        actions: Vec<Bound<'py, PyAny>>,
    ) -> PyResult<(Bound<'py, PyList>, Vec<i8>, bool, Bound<'py, PyDict>)> {
        let (rewards, done) = self.step(actions)?;
        Ok((self.observations(py)?, rewards, done, self.info(py)?))
    }

    /// The info dict of the last step (`{"result": Result.X, "winners"?: [...]}`).
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        dicts::info(py, &self.outcome.info)
    }

    /// Every seat's observation dict, as the reference's `get_observations()`.
    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let n = self.game.num_agents();
        let alive = dicts::alive_list(py, &self.obs[0])?;
        let list = PyList::empty(py);
        for obs in &self.obs[..n] {
            list.append(dicts::observation(py, obs, &alive)?)?;
        }
        Ok(list)
    }

    /// The observation dict of `seat`.
    fn observation<'py>(&self, py: Python<'py>, seat: usize) -> PyResult<Bound<'py, PyDict>> {
        let obs = &self.obs[self.seat(seat)?];
        dicts::observation(py, obs, &dicts::alive_list(py, obs)?)
    }

    /// The action `agent` (an engine agent) takes on `seat`'s observation, inside Rust:
    /// an action id, or in radio games `[action, word, word]` when the agent talks.
    fn act<'py>(
        &self,
        py: Python<'py>,
        seat: usize,
        agent: &mut NativeAgent,
    ) -> PyResult<Bound<'py, PyAny>> {
        move_object(py, agent.play_on(&self.obs[self.seat(seat)?]))
    }

    /// The actions of `agents` (one engine agent per seat, in seat order) on their
    /// seats' observations in one call, each as [`Game::act`] gives it; dead seats send
    /// Stop.
    fn act_all<'py>(
        &self,
        py: Python<'py>,
        mut agents: Vec<PyRefMut<'_, NativeAgent>>,
    ) -> PyResult<Vec<Bound<'py, PyAny>>> {
        if agents.len() != self.game.num_agents() {
            return Err(PyValueError::new_err(format!(
                "agents: {} given, this game has {} agents",
                agents.len(),
                self.game.num_agents()
            )));
        }
        agents
            .iter_mut()
            .enumerate()
            .map(|(seat, a)| {
                let play = if self.state.agents[seat].alive {
                    a.play_on(&self.obs[seat])
                } else {
                    Move::silent(Action::Stop)
                };
                move_object(py, play)
            })
            .collect()
    }

    /// The reference's `get_json_info()`: each key's value a JSON string.
    fn get_json_info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (k, v) in self.state.to_json_info(&self.intended) {
            d.set_item(k, v.as_str().unwrap_or_default())?;
        }
        Ok(d)
    }

    /// Replaces the state by `json` (the `get_json_info()` form, as one JSON object, or its
    /// decoded form), as the reference's `set_json_info()`: the game goes on from there.
    fn set_json(&mut self, json: &str) -> PyResult<()> {
        let value: serde_json::Value = serde_json::from_str(json)
            .map_err(|e| PyValueError::new_err(format!("the game state: {e}")))?;
        let intended = intended_actions(&value)?;
        let state = State::from_json_value(value, self.game.config().rules)
            .map_err(|e| PyValueError::new_err(format!("the game state: {e}")))?;
        if state.board.size() != self.game.config().board_size {
            return Err(PyValueError::new_err(format!(
                "the game state: board_size {} where {} plays {}",
                state.board.size(),
                self.game.config().env_id,
                self.game.config().board_size
            )));
        }
        self.state = state;
        self.intended = intended;
        self.outcome = Outcome::of(&self.state);
        self.observe();
        Ok(())
    }

    /// A text picture of the board and the agents' stats.
    fn text(&self) -> String {
        rules::render::render(&self.state)
    }

    /// The state as one JSON text in the decoded form (each value parsed).
    fn state_json(&self) -> String {
        self.state.to_json_string()
    }

    /// `(alive, (row, col), ammo, blast_strength, can_kick)` of `seat`.
    #[allow(clippy::type_complexity)]
    fn agent(&self, seat: usize) -> PyResult<(bool, (u8, u8), u8, u8, bool)> {
        let a = &self.state.agents[self.seat(seat)?];
        Ok((
            a.alive,
            (a.position.row, a.position.col),
            a.ammo,
            a.blast_strength,
            a.can_kick,
        ))
    }

    /// Whether `seat` is alive.
    fn alive(&self, seat: usize) -> PyResult<bool> {
        Ok(self.state.agents[self.seat(seat)?].alive)
    }

    /// The board as an RGB image, `cell` pixels a side per cell: an array of shape
    /// (size·cell, size·cell, 3), uint8.
    #[pyo3(signature = (cell = 32))]
    fn rgb<'py>(&self, py: Python<'py>, cell: usize) -> PyResult<Bound<'py, PyArray3<u8>>> {
        if !(1..=256).contains(&cell) {
            return Err(PyValueError::new_err(format!(
                "cell: {cell} pixels is outside 1..=256"
            )));
        }
        let side = self.state.board.size() as usize * cell;
        let pixels = rules::render::rgb(&self.state, cell);
        let array = numpy::PyArray1::from_vec(py, pixels);
        array.reshape([side, side, 3])
    }

    /// Steps played in this game.
    #[getter]
    fn step_count(&self) -> u32 {
        self.state.step_count
    }

    /// Whether the last step ended the game.
    #[getter]
    fn done(&self) -> bool {
        self.outcome.done
    }

    /// The rewards of the last step.
    #[getter]
    fn rewards(&self) -> Vec<i8> {
        self.outcome.rewards().to_vec()
    }

    /// Agents in this game.
    #[getter]
    fn num_agents(&self) -> usize {
        self.game.num_agents()
    }

    /// Cells per side of the board.
    #[getter]
    fn board_size(&self) -> u8 {
        self.game.config().board_size
    }

    /// The reference's `GameType` value (1 FFA, 2 Team, 4 OneVsOne).
    #[getter]
    fn game_type(&self) -> u8 {
        self.game.config().rules.game_type.id()
    }

    /// The env id this game plays.
    #[getter]
    fn env_id(&self) -> String {
        self.game.config().env_id.clone()
    }

    /// Steps after which the game ends in a tie.
    #[getter]
    fn max_steps(&self) -> u32 {
        self.game.config().rules.max_steps
    }

    /// Whether agents see only the cells within `view_size` of themselves.
    #[getter]
    fn partially_observable(&self) -> bool {
        self.game.config().rules.partially_observable
    }

    /// How far agents see when partially observable.
    #[getter]
    fn view_size(&self) -> u8 {
        self.game.config().rules.view_size
    }
}

/// A radio game's action of `seat`: `[action, word, word]` (a list or tuple; the
/// reference keeps the words after the action, cut to two).
fn radio_action(
    a: &Bound<'_, PyAny>,
    seat: usize,
    config: &rules::Config,
) -> PyResult<(i64, rules::state::Message)> {
    let not = || {
        PyValueError::new_err(format!(
            "actions[{seat}]: {} is not an action id{}",
            a.repr().map_or("?".into(), |r| r.to_string()),
            if config.rules.game_type.has_radio() {
                " or [action, word, word]"
            } else {
                ""
            }
        ))
    };
    if !config.rules.game_type.has_radio() {
        return Err(not());
    }
    let parts: Vec<i64> = a.extract().map_err(|_| not())?;
    match parts[..] {
        [id, w1, w2, ..] => {
            let word = |w: i64, i: usize| {
                u8::try_from(w).map_err(|_| {
                    PyValueError::new_err(format!(
                        "actions[{seat}][{i}]: word {w} is outside 0..=255"
                    ))
                })
            };
            Ok((id, [word(w1, 1)?, word(w2, 2)?]))
        }
        _ => Err(PyValueError::new_err(format!(
            "actions[{seat}]: a radio action is [action, word, word], {} values given",
            parts.len()
        ))),
    }
}

/// The `intended_actions` of a state JSON (a JSON string of a list, or a list), if any.
fn intended_actions(value: &serde_json::Value) -> PyResult<Vec<Action>> {
    let Some(raw) = value.get("intended_actions") else {
        return Ok(Vec::new());
    };
    let parsed;
    let list = match raw {
        serde_json::Value::String(s) => {
            parsed = serde_json::from_str::<serde_json::Value>(s).map_err(|e| {
                PyValueError::new_err(format!("the game state: intended_actions: {e}"))
            })?;
            &parsed
        }
        other => other,
    };
    let bad =
        || PyValueError::new_err("the game state: intended_actions is not a list of action ids");
    list.as_array()
        .ok_or_else(bad)?
        .iter()
        .map(|a| {
            a.as_u64()
                .and_then(|a| u8::try_from(a).ok())
                .and_then(Action::from_id)
                .ok_or_else(bad)
        })
        .collect()
}
