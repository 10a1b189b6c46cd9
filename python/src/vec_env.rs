//! [`VecEnv`]: many games for training, stepped together in worker threads with the GIL
//! released. Each game has learning seats (their actions come from Python, one int array
//! per step) and engine agents in the other seats, which act inside Rust. Every step
//! writes into numpy arrays the env owns, allocated once: the learners' feature rows, their
//! rewards (the environment's, or the paper's shaped reward from `features::reward`),
//! terminations, truncations, which rows were alive and, in radio games, the words each
//! learner heard. A game that ends is reset at once; its last rows are kept in
//! `final_features`.

use crate::dicts;
use crate::game::actions_of;
use crate::spec;
use agents::Agent;
use features::reward::{RewardConfig, RewardMode, Tracker};
use features::{Layout, Memory};
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyIndexError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rand::SeedableRng;
use rules::config::{RADIO_NUM_WORDS, RADIO_VOCAB_SIZE};
use rules::state::Message;
use rules::{Action, GameResult, GameRng, Move, Observation, State, MAX_AGENTS};
use std::sync::Mutex;

/// A seed for part `index` of something seeded by `seed` (splitmix64's finaliser), so
/// that games and agents draw from unrelated streams.
fn derive(seed: u64, index: u64) -> u64 {
    let mut z = seed ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// One game of the env and what plays it.
struct Slot {
    state: State,
    obs: [Observation; MAX_AGENTS],
    /// The engine agent of each seat that is not a learner.
    players: [Option<Box<dyn Agent>>; MAX_AGENTS],
    /// Per learner: what its observer remembers (memory layouts) and its reward tracker.
    memories: Vec<Memory>,
    trackers: Vec<Tracker>,
    rng: GameRng,
}

/// The rows of one game in the env's arrays (disjoint from every other game's).
struct Rows<'a> {
    features: &'a mut [f32],
    final_features: &'a mut [f32],
    rewards: &'a mut [f32],
    terminations: &'a mut [bool],
    truncations: &'a mut [bool],
    active: &'a mut [bool],
    messages: &'a mut [u8],
    result: &'a mut u8,
}

/// The settings every game of the env shares.
struct Shared {
    game: rules::Game,
    learners: Vec<usize>,
    layout: Layout,
    /// Per seat, the spec of its engine agent (None for a learner).
    seats: Vec<Option<String>>,
    policies: spec::Policies,
}

impl Shared {
    /// The engine agents of game `i` of an env seeded by `seed`.
    fn players(&mut self, seed: u64, i: usize) -> PyResult<[Option<Box<dyn Agent>>; MAX_AGENTS]> {
        let mut players: [Option<Box<dyn Agent>>; MAX_AGENTS] = Default::default();
        for (s, spec) in self.seats.iter().enumerate() {
            if let Some(spec) = spec {
                let agent_seed = derive(seed, (1 << 32) + (i * MAX_AGENTS + s) as u64);
                players[s] = Some(spec::agent(spec, agent_seed, &mut self.policies)?);
            }
        }
        Ok(players)
    }
}

impl Slot {
    /// Starts a new game: the next board, fresh memories, trackers and agents.
    fn new_game(&mut self, shared: &Shared) {
        shared.game.reset(&mut self.state, &mut self.rng);
        self.state
            .observe_all(&mut self.obs[..shared.game.num_agents()]);
        for p in self.players.iter_mut().flatten() {
            p.reset();
        }
        for (k, &seat) in shared.learners.iter().enumerate() {
            self.memories[k] = Memory::new();
            self.trackers[k].reset(&self.obs[seat]);
        }
    }

    /// Writes each learner's feature row for the current observations.
    fn featurize(&mut self, shared: &Shared, out: &mut [f32]) {
        let len = shared.layout.row_len();
        for (k, &seat) in shared.learners.iter().enumerate() {
            shared.layout.featurize_remembering(
                &self.obs[seat],
                &mut self.memories[k],
                &mut out[k * len..(k + 1) * len],
            );
        }
    }

    /// The words each learner hears in its current observation (its teammate's last
    /// ones; `[0, 0]` for silence and in games without a radio) into `out`, two a learner.
    fn heard(&self, shared: &Shared, out: &mut [u8]) {
        for (words, &seat) in out.chunks_exact_mut(RADIO_NUM_WORDS).zip(&shared.learners) {
            words.copy_from_slice(&self.obs[seat].message.unwrap_or_default());
        }
    }

    /// One step with the learners' `moves`; rewards and flags into `rows`, and a new
    /// game (its first rows in `rows.features`) when this one ended.
    fn step(&mut self, shared: &Shared, moves: &[Move], rows: Rows<'_>) {
        let n = shared.game.num_agents();
        let mut joint = [Action::Stop; MAX_AGENTS];
        let mut messages: [Option<Message>; MAX_AGENTS] = [None; MAX_AGENTS];
        for (k, &seat) in shared.learners.iter().enumerate() {
            if self.state.agents[seat].alive {
                joint[seat] = moves[k].action;
                messages[seat] = moves[k].message;
            }
        }
        for (seat, player) in self.players[..n].iter_mut().enumerate() {
            if let Some(p) = player {
                if self.state.agents[seat].alive {
                    let play = p.play(&self.obs[seat]);
                    joint[seat] = play.action;
                    messages[seat] = play.message;
                }
            }
        }
        if shared.game.config().rules.game_type.has_radio() {
            self.state.send(&messages);
        }
        let outcome = self.state.step(&joint);
        self.state.observe_all(&mut self.obs[..n]);
        for (k, &seat) in shared.learners.iter().enumerate() {
            let mut r = self.trackers[k].step(joint[seat], &self.obs[seat]);
            if outcome.done {
                r += self.trackers[k].final_reward(outcome.rewards()[seat] as f32);
            }
            rows.rewards[k] = r;
        }
        *rows.result = GameResult::Incomplete as u8;
        if !outcome.done {
            rows.terminations.fill(false);
            rows.truncations.fill(false);
            self.featurize(shared, rows.features);
            self.mark_alive(shared, rows.active);
            self.heard(shared, rows.messages);
            return;
        }
        let won = outcome.info.result == GameResult::Win;
        let timed_out = !won && self.state.step_count >= self.state.rules.max_steps;
        rows.terminations.fill(!timed_out);
        rows.truncations.fill(timed_out);
        let first = shared.learners[0] as u8;
        *rows.result = match outcome.info.result {
            GameResult::Win if outcome.info.winners.contains(&first) => GameResult::Win,
            GameResult::Win => GameResult::Loss,
            other => other,
        } as u8;
        self.featurize(shared, rows.final_features);
        self.new_game(shared);
        self.featurize(shared, rows.features);
        self.mark_alive(shared, rows.active);
        self.heard(shared, rows.messages);
    }

    /// Which learners are alive now, so act at the next step.
    fn mark_alive(&self, shared: &Shared, active: &mut [bool]) {
        for (a, &seat) in active.iter_mut().zip(&shared.learners) {
            *a = self.state.agents[seat].alive;
        }
    }
}

/// Raw pointers to the starts of the env's arrays, for the worker threads: each game
/// writes only its own rows.
#[derive(Clone, Copy)]
struct Out {
    features: *mut f32,
    final_features: *mut f32,
    rewards: *mut f32,
    terminations: *mut bool,
    truncations: *mut bool,
    active: *mut bool,
    messages: *mut u8,
    result: *mut u8,
}

// SAFETY: `Out` is used only inside `VecEnv::step`, which holds `&mut self` (so no other
// call touches the arrays) and hands each game the disjoint rows `rows` computes.
unsafe impl Send for Out {}
unsafe impl Sync for Out {}

impl Out {
    /// The rows of game `i` of games with `learners` rows of `len` values each.
    ///
    /// # Safety
    /// `i` must be below the number of games the arrays were made for, and no two live
    /// `Rows` may be of the same `i`.
    unsafe fn rows<'a>(self, i: usize, learners: usize, len: usize) -> Rows<'a> {
        use std::slice::from_raw_parts_mut as part;
        let (row, cell) = (i * learners * len, i * learners);
        Rows {
            features: part(self.features.add(row), learners * len),
            final_features: part(self.final_features.add(row), learners * len),
            rewards: part(self.rewards.add(cell), learners),
            terminations: part(self.terminations.add(cell), learners),
            truncations: part(self.truncations.add(cell), learners),
            active: part(self.active.add(cell), learners),
            messages: part(
                self.messages.add(cell * RADIO_NUM_WORDS),
                learners * RADIO_NUM_WORDS,
            ),
            result: &mut *self.result.add(i),
        }
    }
}

/// Games stepped together: `VecEnv(num_envs, env_id, seats, features, seed, reward,
/// threads)`, with `seats` one entry per seat, `None` for a learner and an agent spec
/// (see `pommer._engine.agent_names()`, or an ONNX path) for the others.
#[pyclass(module = "pommer._engine")]
pub struct VecEnv {
    shared: Shared,
    /// In a mutex only because Python objects must be shareable between threads (the
    /// engine's agents are `Send`, not `Sync`); every use holds `&mut self`, which takes
    /// it without locking.
    slots: Mutex<Vec<Slot>>,
    pool: rayon::ThreadPool,
    features: Py<PyArray3<f32>>,
    final_features: Py<PyArray3<f32>>,
    rewards: Py<PyArray2<f32>>,
    terminations: Py<PyArray2<bool>>,
    truncations: Py<PyArray2<bool>>,
    active: Py<PyArray2<bool>>,
    messages: Py<PyArray3<u8>>,
    result: Py<PyArray1<u8>>,
    seed: u64,
}

impl VecEnv {
    fn out(&self, py: Python<'_>) -> Out {
        Out {
            features: self.features.bind(py).data(),
            final_features: self.final_features.bind(py).data(),
            rewards: self.rewards.bind(py).data(),
            terminations: self.terminations.bind(py).data(),
            truncations: self.truncations.bind(py).data(),
            active: self.active.bind(py).data(),
            messages: self.messages.bind(py).data(),
            result: self.result.bind(py).data(),
        }
    }
}

/// The reward config a `reward` argument names.
fn reward_config(name: &str) -> PyResult<RewardConfig> {
    let mode = match name {
        "env" => RewardMode::Env,
        "shaped" => RewardMode::Shaped,
        other => {
            return Err(PyValueError::new_err(format!(
                "reward: '{other}' is neither 'env' (the game's +1/-1 at its end) nor 'shaped' (the paper's Eq. 1)"
            )))
        }
    };
    Ok(RewardConfig {
        mode,
        ..RewardConfig::default()
    })
}

#[pymethods]
impl VecEnv {
    #[new]
    #[pyo3(signature = (num_envs, env_id, seats, features = "egocentric", seed = 0, reward = "env", threads = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        num_envs: usize,
        env_id: &str,
        seats: Vec<Option<String>>,
        features: &str,
        seed: u64,
        reward: &str,
        threads: Option<usize>,
    ) -> PyResult<VecEnv> {
        if !(1..=1 << 16).contains(&num_envs) {
            return Err(PyValueError::new_err(format!(
                "num_envs: {num_envs} is outside 1..=65536"
            )));
        }
        let game = rules::Game::new(spec::config(env_id)?).map_err(PyValueError::new_err)?;
        let n = game.num_agents();
        if seats.len() != n {
            return Err(PyValueError::new_err(format!(
                "seats: {} given, {env_id} has {n}",
                seats.len()
            )));
        }
        let learners: Vec<usize> = (0..n).filter(|&s| seats[s].is_none()).collect();
        if learners.is_empty() {
            return Err(PyValueError::new_err(
                "seats: no learning seat (None) among them",
            ));
        }
        let layout = spec::layout(features)?;
        let cfg = reward_config(reward)?;
        let threads =
            threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.clamp(1, 256))
            .build()
            .map_err(|e| PyValueError::new_err(format!("threads: {e}")))?;
        let size = game.config().board_size;
        let rules = game.config().rules;
        let mut shared = Shared {
            game,
            learners,
            layout,
            seats,
            policies: spec::Policies::new(),
        };
        let learners = shared.learners.clone();
        let mut slots = Vec::with_capacity(num_envs);
        for i in 0..num_envs {
            slots.push(Slot {
                state: State::blank(rules, size),
                obs: std::array::from_fn(|_| Observation::empty(size)),
                players: shared.players(seed, i)?,
                memories: vec![Memory::new(); learners.len()],
                trackers: vec![Tracker::new(&cfg); learners.len()],
                rng: GameRng::seed_from_u64(derive(seed, i as u64)),
            });
        }
        let (l, len) = (learners.len(), shared.layout.row_len());
        let env = VecEnv {
            features: PyArray3::zeros(py, [num_envs, l, len], false).unbind(),
            final_features: PyArray3::zeros(py, [num_envs, l, len], false).unbind(),
            rewards: PyArray2::zeros(py, [num_envs, l], false).unbind(),
            terminations: PyArray2::zeros(py, [num_envs, l], false).unbind(),
            truncations: PyArray2::zeros(py, [num_envs, l], false).unbind(),
            active: PyArray2::zeros(py, [num_envs, l], false).unbind(),
            messages: PyArray3::zeros(py, [num_envs, l, RADIO_NUM_WORDS], false).unbind(),
            result: PyArray1::zeros(py, [num_envs], false).unbind(),
            shared,
            slots: Mutex::new(slots),
            pool,
            seed,
        };
        Ok(env)
    }

    /// Starts every game anew, from `seed` when given (else the env's seed again), and
    /// returns the features array, of shape (num_envs, learners, row length):
    /// overwritten by each step.
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
    ) -> PyResult<Bound<'py, PyArray3<f32>>> {
        if let Some(seed) = seed {
            self.seed = seed;
        }
        // The agents anew too, so that a reset from a seed replays the same games.
        for (i, slot) in lock(&mut self.slots).iter_mut().enumerate() {
            slot.players = self.shared.players(self.seed, i)?;
        }
        let out = self.out(py);
        let (l, len) = (self.shared.learners.len(), self.shared.layout.row_len());
        let seed = self.seed;
        let (shared, slots) = (&self.shared, lock(&mut self.slots));
        py.detach(|| {
            self.pool.install(|| {
                use rayon::prelude::*;
                slots.par_iter_mut().enumerate().for_each(|(i, slot)| {
                    slot.rng = GameRng::seed_from_u64(derive(seed, i as u64));
                    slot.new_game(shared);
                    // SAFETY: one `Rows` per game index, below the games the arrays hold.
                    let rows = unsafe { out.rows(i, l, len) };
                    rows.active.fill(true);
                    *rows.result = GameResult::Incomplete as u8;
                    slot.featurize(shared, rows.features);
                    slot.heard(shared, rows.messages);
                });
            })
        });
        Ok(self.features.bind(py).clone())
    }

    /// Steps every game with `actions`, an int array of shape (num_envs, learners) of
    /// action ids, or in radio games also (num_envs, learners, 3) of `[action, word,
    /// word]` (the learner's words go to its teammate; the first shape is silence):
    /// returns `(features, rewards, terminations, truncations)`, the env's own arrays
    /// (overwritten by the next step). A game that ended is started anew at once: its
    /// rows in `features` are the new game's, its last ones are in `final_features`.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<(
        Bound<'py, PyArray3<f32>>,
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray2<bool>>,
        Bound<'py, PyArray2<bool>>,
    )> {
        let actions = self.read_actions(actions)?;
        let out = self.out(py);
        let (l, len) = (self.shared.learners.len(), self.shared.layout.row_len());
        let (shared, slots) = (&self.shared, lock(&mut self.slots));
        py.detach(|| {
            self.pool.install(|| {
                use rayon::prelude::*;
                slots.par_iter_mut().enumerate().for_each(|(i, slot)| {
                    // SAFETY: one `Rows` per game index, below the games the arrays hold.
                    let rows = unsafe { out.rows(i, l, len) };
                    slot.step(shared, &actions[i * l..(i + 1) * l], rows);
                });
            })
        });
        Ok((
            self.features.bind(py).clone(),
            self.rewards.bind(py).clone(),
            self.terminations.bind(py).clone(),
            self.truncations.bind(py).clone(),
        ))
    }

    /// The learners' rows of each game's last step before a reset (valid where that
    /// step's `terminations` or `truncations` is set).
    #[getter]
    fn final_features<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f32>> {
        self.final_features.bind(py).clone()
    }

    /// Which learners are alive in the current rows, so have their actions played at the
    /// next step (a dead learner's rows go on until its game ends, when it is paid its
    /// final reward).
    #[getter]
    fn active<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<bool>> {
        self.active.bind(py).clone()
    }

    /// The words each learner heard in the current rows: uint8 of shape (num_envs,
    /// learners, 2), its teammate's last two words (`[0, 0]` for silence, and always in
    /// games without a radio).
    #[getter]
    fn messages<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<u8>> {
        self.messages.bind(py).clone()
    }

    /// Per game, the reference's `Result` id of the game that ended at the last step from
    /// the first learner's side (0 win, 1 loss, 2 tie), or 3 where none ended.
    #[getter]
    fn result<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u8>> {
        self.result.bind(py).clone()
    }

    /// The reference's observation dict of `seat` in game `game` now (a learner's or an
    /// engine agent's: what a hosted teammate sees, its `message` included), for
    /// inspection; built on each call.
    fn observation<'py>(
        &mut self,
        py: Python<'py>,
        game: usize,
        seat: usize,
    ) -> PyResult<Bound<'py, PyDict>> {
        let n = self.shared.game.num_agents();
        let slots = lock(&mut self.slots);
        let games = slots.len();
        let slot = slots.get(game).ok_or_else(|| {
            PyIndexError::new_err(format!("game {game}: this env has {games} games"))
        })?;
        let obs = slot.obs[..n].get(seat).ok_or_else(|| {
            PyIndexError::new_err(format!("seat {seat}: this game has {n} agents"))
        })?;
        dicts::observation(py, obs, &dicts::alive_list(py, obs)?)
    }

    /// The learning seats.
    #[getter]
    fn learners(&self) -> Vec<usize> {
        self.shared.learners.clone()
    }

    /// Games in the env.
    #[getter]
    fn num_envs(&mut self) -> usize {
        lock(&mut self.slots).len()
    }

    /// Values per feature row.
    #[getter]
    fn row_len(&self) -> usize {
        self.shared.layout.row_len()
    }

    /// Worker threads.
    #[getter]
    fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }
}

impl VecEnv {
    /// `actions` as the engine's moves, checked: an integer array of shape (num_envs,
    /// learners) of action ids 0-5 (silence), or in radio games (num_envs, learners, 3)
    /// of `[action, word, word]` with words 0-7.
    fn read_actions(&mut self, actions: &Bound<'_, PyAny>) -> PyResult<Vec<Move>> {
        let (e, l) = (lock(&mut self.slots).len(), self.shared.learners.len());
        let radio = self.shared.game.config().rules.game_type.has_radio();
        let needed = if radio {
            format!("({e}, {l}) (action ids) or ({e}, {l}, 3) ([action, word, word])")
        } else {
            format!("({e}, {l})")
        };
        let (raw, width): (Vec<i64>, usize) = if let Ok(a) = actions.cast::<PyArray2<i64>>() {
            check_shape(a.shape(), &[e, l], &needed)?;
            (a.readonly().as_array().iter().copied().collect(), 1)
        } else if let Ok(a) = actions.cast::<PyArray2<i32>>() {
            check_shape(a.shape(), &[e, l], &needed)?;
            (
                a.readonly().as_array().iter().map(|&v| v as i64).collect(),
                1,
            )
        } else if let Ok(a) = actions.cast::<PyArray3<i64>>() {
            check_words_shape(a.shape(), e, l, radio, &needed)?;
            (a.readonly().as_array().iter().copied().collect(), 3)
        } else if let Ok(a) = actions.cast::<PyArray3<i32>>() {
            check_words_shape(a.shape(), e, l, radio, &needed)?;
            (
                a.readonly().as_array().iter().map(|&v| v as i64).collect(),
                3,
            )
        } else {
            return Err(PyValueError::new_err(format!(
                "actions: an int64 or int32 numpy array of shape {needed} is needed"
            )));
        };
        let mut out = Vec::with_capacity(e * l);
        for (i, game) in raw.chunks(l * width).enumerate() {
            let mut ids = [0; MAX_AGENTS];
            for (id, &raw) in ids.iter_mut().zip(game.iter().step_by(width)) {
                *id = raw;
            }
            let a = actions_of(&ids[..l], l).map_err(|err| {
                Python::attach(|py| PyValueError::new_err(format!("game {i}: {}", err.value(py))))
            })?;
            for (k, &action) in a[..l].iter().enumerate() {
                let message = if width == 1 {
                    None
                } else {
                    let word = |j: usize| word_of(game[k * width + j], i, k, j);
                    Some([word(1)?, word(2)?])
                };
                out.push(Move { action, message });
            }
        }
        Ok(out)
    }
}

/// Word `j` of learner `k`'s action in game `i`, checked to be in the vocabulary.
fn word_of(w: i64, i: usize, k: usize, j: usize) -> PyResult<u8> {
    u8::try_from(w)
        .ok()
        .filter(|&w| w < RADIO_VOCAB_SIZE)
        .ok_or_else(|| {
            PyValueError::new_err(format!(
                "game {i}: actions[{k}][{j}]: word {w} is outside 0..={}",
                RADIO_VOCAB_SIZE - 1
            ))
        })
}

/// The slots, without locking (`&mut` proves no one else holds them).
fn lock(slots: &mut Mutex<Vec<Slot>>) -> &mut Vec<Slot> {
    slots.get_mut().unwrap_or_else(|e| e.into_inner())
}

/// Refuses an actions array whose shape is not `want`, saying what is `needed`.
fn check_shape(shape: &[usize], want: &[usize], needed: &str) -> PyResult<()> {
    if shape != want {
        let given: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
        return Err(PyValueError::new_err(format!(
            "actions: shape ({}), this env needs {needed}",
            given.join(", ")
        )));
    }
    Ok(())
}

/// [`check_shape`] for an array with words, which only radio games take.
fn check_words_shape(
    shape: &[usize],
    e: usize,
    l: usize,
    radio: bool,
    needed: &str,
) -> PyResult<()> {
    if !radio {
        let given: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
        return Err(PyValueError::new_err(format!(
            "actions: shape ({}): words are sent only in radio games, this env needs {needed}",
            given.join(", ")
        )));
    }
    check_shape(shape, &[e, l, 1 + RADIO_NUM_WORDS], needed)
}
