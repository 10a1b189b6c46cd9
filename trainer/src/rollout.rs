//! Playing a cycle's games: Team games with the learning team on seats 0 and 2 and one
//! opponent kind on seats 1 and 3, spread over worker threads.
//!
//! Each worker plays whole games on its own: it featurizes the learning seats'
//! observations, runs the policy and value networks on them (the sparse one-row inference
//! of [`DenseMlp`], cheap enough that no batching across games is needed, so threads never
//! wait for each other), samples actions, asks the opponents (engine registry agents, or
//! the PPO-18 policy), steps the engine and feeds the [`Tracker`]s. A game's seed comes
//! from the run's seed and the game's index in the run, so what a game plays does not
//! depend on threads or on a resume.

use crate::curriculum::PAST;
use crate::model::{folded_inputs, DenseMlp, SparseRow, NUM_ACTIONS};
use crate::nn::Scratch;
use crate::onnx::Meta;
use crate::ppo::Batch;
use crate::study::Hunt;
use agents::battle::game_seed;
use agents::{registry, Agent};
use features::reward::{Breakdown, Tracker};
use features::reward::{RewardConfig, RewardMode};
use policy::{Choice, Pick, Policy, Seat};
use rules::{Action, Config, Game, GameResult, Observation, Outcome, State};
use serde::Serialize;
use std::ops::Range;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Seats of the learning team.
pub const LEARNING_SEATS: [usize; 2] = [0, 2];
/// Steps per bin of the jitter measure.
pub const JITTER_BIN: usize = 50;
/// Seats of the opponents.
pub const OPPONENT_SEATS: [usize; 2] = [1, 3];
/// The index, beside the seats' 1–4, of the draw that picks a `past` game's policy.
const PAST_DRAW: usize = 5;

/// A policy network a seat can play: our MLP (fast sparse inference) or any ONNX file run
/// by tract, and whether it plays behind SmartSimple's action filter.
pub struct PolicyNet {
    net: Net,
    /// Its input layout, and whether definitely suicidal actions are blocked before
    /// choosing ([`agents::safety::block_suicidal`]).
    pub meta: Meta,
}

enum Net {
    /// Our MLP, and the inputs its rows leave out (those of `on_board` when the network
    /// was [folded](DenseMlp::fold_on_board), as the trainer's are; else none).
    Mlp(DenseMlp, Range<usize>),
    Tract(Policy),
}

impl PolicyNet {
    /// Our MLP.
    pub fn mlp(net: DenseMlp, meta: Meta) -> PolicyNet {
        let unread = if net.reads_on_board(meta.layout) {
            0..0
        } else {
            folded_inputs(meta.layout)
        };
        PolicyNet {
            net: Net::Mlp(net, unread),
            meta,
        }
    }

    /// The inputs this network's rows leave out: a value network recorded beside it reads
    /// the same rows, so it must not read them either.
    fn unread(&self) -> Range<usize> {
        match &self.net {
            Net::Mlp(_, unread) => unread.clone(),
            Net::Tract(_) => 0..0,
        }
    }

    /// A policy from ONNX bytes: as an MLP when it is a `Gemm`/`Relu` chain, else by tract;
    /// with the layout and action filter its metadata names.
    pub fn from_onnx(bytes: &[u8]) -> anyhow::Result<PolicyNet> {
        let (meta, mlp) = crate::onnx::import(bytes)?;
        match mlp {
            Ok(m) => Ok(PolicyNet::mlp(m, meta)),
            Err(_) => Ok(PolicyNet {
                net: Net::Tract(Policy::from_bytes("ppo-18", bytes)?),
                meta,
            }),
        }
    }

    /// Loads an ONNX file.
    pub fn load(path: &std::path::Path) -> anyhow::Result<PolicyNet> {
        let bytes = std::fs::read(path)
            .map_err(|e| anyhow::anyhow!("reading policy {}: {e}", path.display()))?;
        PolicyNet::from_onnx(&bytes)
            .map_err(|e| anyhow::anyhow!("policy {}: {e:#}", path.display()))
    }

    /// The logits of one row (`dense`), written into `out`; `sparse` is set to the same row.
    fn score(
        &self,
        dense: &[f32],
        sparse: &mut SparseRow,
        scratch: &mut Scratch,
        out: &mut [f32; NUM_ACTIONS],
    ) -> anyhow::Result<()> {
        match &self.net {
            Net::Mlp(m, unread) => {
                sparse.set_except(dense, unread.clone());
                m.forward(&sparse.index, &sparse.value, scratch, out)
            }
            Net::Tract(t) => {
                sparse.set(dense);
                t.score(dense, out)?
            }
        }
        Ok(())
    }
}

/// One seat playing a [`PolicyNet`]: the one decision of a policy ([`Seat`]: featurize
/// with the seat's memory, score, filter, pick), with this network's buffers.
pub struct NetSeat {
    seat: Seat,
    dense: Vec<f32>,
    sparse: SparseRow,
    scratch: Scratch,
}

impl NetSeat {
    /// A seat of `net`, picking by `pick`, its samples drawn from `seed`.
    pub fn new(net: &PolicyNet, pick: Pick, seed: u64) -> NetSeat {
        NetSeat {
            seat: Seat::new(net.meta, pick, seed),
            dense: vec![0.0; net.meta.layout.row_len()],
            sparse: SparseRow::default(),
            scratch: Scratch::default(),
        }
    }

    /// The seat's decision for `obs`, the next observation of its game.
    pub fn decide(&mut self, net: &PolicyNet, obs: &Observation) -> anyhow::Result<Choice> {
        let (sparse, scratch) = (&mut self.sparse, &mut self.scratch);
        self.seat.decide(obs, &mut self.dense, |row, out| {
            net.score(row, sparse, scratch, out)
        })
    }

    /// The row of the last decision.
    pub fn row(&self) -> &SparseRow {
        &self.sparse
    }

    /// The value of the last decision's row under `value`.
    pub fn value(&mut self, value: &DenseMlp) -> f32 {
        let mut v = [0.0f32];
        value.forward(
            &self.sparse.index,
            &self.sparse.value,
            &mut self.scratch,
            &mut v,
        );
        v[0]
    }
}

/// A seat played by a policy network, as an engine [`Agent`] (an opponent). A decision
/// that fails (a tract inference error, NaN logits) plays Stop rather than ending the run.
pub struct NetAgent {
    net: Arc<PolicyNet>,
    seat: NetSeat,
}

impl NetAgent {
    /// An agent playing `net`, picking by `pick`, its samples drawn from `seed`.
    pub fn new(net: Arc<PolicyNet>, pick: Pick, seed: u64) -> NetAgent {
        NetAgent {
            seat: NetSeat::new(&net, pick, seed),
            net,
        }
    }
}

impl Agent for NetAgent {
    fn act(&mut self, obs: &Observation) -> Action {
        self.seat
            .decide(&self.net, obs)
            .map_or(Action::Stop, |c| c.action)
    }
}

/// The networks and settings of a cycle.
#[derive(Clone)]
pub struct Players {
    /// The learning team's policy.
    pub policy: Arc<PolicyNet>,
    /// The value network (recorded with each sample when training).
    pub value: Option<Arc<DenseMlp>>,
    /// The PPO-18 opponent, when a game names `ppo18`.
    pub ppo18: Option<Arc<PolicyNet>>,
    /// The run's own earlier policies (its checkpoints, oldest first), when a game names
    /// [`PAST`]: each such game plays one of them on both seats, chosen by the game's seed.
    pub past: Vec<Arc<PolicyNet>>,
    /// How the learning team picks its actions (sampled in training).
    pub pick: Pick,
    /// How PPO-18 picks its actions.
    pub ppo18_pick: Pick,
    /// The learning team's starting stats (the paper's ablation A2), when not the default.
    pub learner_start: Option<rules::StartStats>,
}

/// One game to play.
#[derive(Clone, Debug)]
pub struct GameSpec {
    /// Index of the game in the run (its seed derives from it).
    pub index: u64,
    pub opponent: String,
}

/// How one game went for the learning team (means over its two seats where per seat).
#[derive(Clone, Debug, Default, Serialize)]
pub struct GameSummary {
    pub index: u64,
    pub opponent: String,
    /// `win`, `loss` or `tie` for the learning team.
    pub result: &'static str,
    pub length: u32,
    pub env_reward: f32,
    /// Everything the seats were paid (Eq. 1).
    pub total_reward: f32,
    /// `T`.
    pub intermediate_reward: f32,
    /// `K`.
    pub kill_reward: f32,
    pub explore_reward: f32,
    pub powerup_reward: f32,
    pub wood_reward: f32,
    /// Opponents killed by a learning seat's own bomb (both seats together).
    pub kills: u32,
    /// Learning seats alive at the end (0-2).
    pub survivors: u32,
    /// Per 50-step bin: (steps that were jitter, steps), both learning seats together
    /// (see [`is_jitter`]); filled only when jitter is tracked.
    #[serde(skip)]
    pub jitter_bins: Vec<[u32; 2]>,
    /// The hunt, when studied.
    #[serde(skip)]
    pub hunt: Option<Hunt>,
}

/// Where the time of a cycle went (seconds, summed over threads).
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Timing {
    /// Featurizing and running the learning team's networks, sampling.
    pub inference: f64,
    /// The opponents' `act`.
    pub opponents: f64,
    /// Engine steps and observations, reward tracking.
    pub engine: f64,
    /// Wall-clock seconds of the cycle.
    pub wall: f64,
    pub steps: u64,
}

impl Timing {
    fn add(&mut self, o: &Timing) {
        self.inference += o.inference;
        self.opponents += o.opponents;
        self.engine += o.engine;
        self.steps += o.steps;
    }
}

/// What a [`play`] call keeps besides the games' summaries.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PlayOptions {
    /// Keep the learning seats' samples (what a training cycle learns from).
    pub record: bool,
    /// Measure jitter (ablation A3) into [`GameSummary::jitter_bins`].
    pub jitter: bool,
    /// Study the hunt ([`Hunt`]) into [`GameSummary::hunt`].
    pub study: bool,
}

impl PlayOptions {
    /// A training cycle: samples recorded, no jitter.
    pub const TRAINING: PlayOptions = PlayOptions {
        record: true,
        jitter: false,
        study: false,
    };
    /// An evaluation: jitter and the hunt measured, no samples.
    pub const EVALUATION: PlayOptions = PlayOptions {
        record: false,
        jitter: true,
        study: true,
    };
}

/// The opponents of one game on [`OPPONENT_SEATS`], with their observations.
struct Opponents {
    agents: Vec<Box<dyn Agent>>,
    obs: [Observation; 2],
}

impl Opponents {
    /// `spec`'s opponent on both seats, each seeded from the game's `seed` and its seat:
    /// an engine registry agent, the PPO-18 network, or one of the run's past policies.
    fn new(spec: &GameSpec, players: &Players, seed: u64, board_size: u8) -> anyhow::Result<Self> {
        let net = match spec.opponent.as_str() {
            "ppo18" => Some(
                players
                    .ppo18
                    .clone()
                    .ok_or_else(|| anyhow::anyhow!("a game against ppo18 but no PPO-18 policy"))?,
            ),
            PAST => {
                let n = players.past.len() as u64;
                anyhow::ensure!(n > 0, "a game against {PAST} but no past policy yet");
                // One draw per game, apart from the seats' own seeds.
                let k = game_seed(seed, PAST_DRAW) % n;
                Some(players.past[k as usize].clone())
            }
            _ => None,
        };
        // A network opponent samples as the learning team does (PPO-18's pick for both).
        let pick = players.ppo18_pick;
        let agents = OPPONENT_SEATS
            .iter()
            .map(|&seat| -> anyhow::Result<Box<dyn Agent>> {
                let s = game_seed(seed, seat + 1);
                match &net {
                    Some(net) => Ok(Box::new(NetAgent::new(net.clone(), pick, s))),
                    None => registry::create(&spec.opponent, s).map_err(|e| anyhow::anyhow!("{e}")),
                }
            })
            .collect::<anyhow::Result<_>>()?;
        Ok(Opponents {
            agents,
            obs: [
                Observation::empty(board_size),
                Observation::empty(board_size),
            ],
        })
    }

    /// Each living opponent's action for this step, into `actions`.
    fn act(&mut self, state: &State, actions: &mut [Action; 4]) {
        for (k, &seat) in OPPONENT_SEATS.iter().enumerate() {
            if state.agents[seat].alive {
                state.observe_into(seat, &mut self.obs[k]);
                actions[seat] = self.agents[k].act(&self.obs[k]);
            }
        }
    }
}

/// The learning team in one game: each seat's policy seat, reward tracker and latest
/// observation, and what is kept of it (samples when recording, cells when measuring
/// jitter). Index `k` is seat `LEARNING_SEATS[k]`.
struct LearningTeam {
    seats: [NetSeat; 2],
    trackers: [Tracker; 2],
    obs: [Observation; 2],
    /// One trajectory per seat.
    trajectories: [Batch; 2],
    positions: [Vec<(u8, u8)>; 2],
    /// Whether each step of the seat was jitter ([`is_jitter`]).
    jitter: [Vec<bool>; 2],
    options: PlayOptions,
}

impl LearningTeam {
    /// The team at the start of the game in `state`, its seats seeded from the game's `seed`.
    fn new(
        state: &State,
        seed: u64,
        players: &Players,
        reward: &RewardConfig,
        options: PlayOptions,
    ) -> LearningTeam {
        let obs = LEARNING_SEATS.map(|seat| state.observation(seat));
        let trackers = [0, 1].map(|k| {
            let mut t = Tracker::new(reward);
            t.reset(&obs[k]);
            t
        });
        LearningTeam {
            seats: LEARNING_SEATS.map(|seat| {
                NetSeat::new(&players.policy, players.pick, game_seed(seed, 100 + seat))
            }),
            trackers,
            obs,
            trajectories: Default::default(),
            positions: Default::default(),
            jitter: Default::default(),
            options,
        }
    }

    /// Each living seat's action for this step, into `actions`; recorded, with the value
    /// network's estimate, when recording.
    fn decide(
        &mut self,
        state: &State,
        players: &Players,
        actions: &mut [Action; 4],
    ) -> anyhow::Result<()> {
        for (k, &seat) in LEARNING_SEATS.iter().enumerate() {
            if !state.agents[seat].alive {
                continue;
            }
            let choice = self.seats[k].decide(&players.policy, &self.obs[k])?;
            actions[seat] = choice.action;
            if self.options.record {
                let value = players
                    .value
                    .as_ref()
                    .map_or(0.0, |v| self.seats[k].value(v));
                self.trajectories[k].push_step(self.seats[k].row(), &choice, value);
            }
        }
        Ok(())
    }

    /// After a step: each seat alive before it observes the result, is paid the step's
    /// intermediate reward and, while alive and when measuring jitter, records its cell.
    /// Returns the intermediate reward both seats earned.
    fn observe(&mut self, state: &State, was_alive: [bool; 2], actions: &[Action; 4]) -> f32 {
        let mut earned = 0.0;
        for (k, &seat) in LEARNING_SEATS.iter().enumerate() {
            if !was_alive[k] {
                continue;
            }
            state.observe_into(seat, &mut self.obs[k]);
            let t = self.trackers[k].step(actions[seat], &self.obs[k]);
            earned += t;
            if self.options.record {
                if let Some(r) = self.trajectories[k].rewards.last_mut() {
                    *r += t;
                }
            }
            if self.options.jitter && state.agents[seat].alive {
                let p = state.agents[seat].position;
                self.positions[k].push((p.row, p.col));
                self.jitter[k].push(is_jitter(&self.positions[k]));
            }
        }
        earned
    }

    /// The game's summary once it is over, and, when recording, both trajectories (seat
    /// 0's, then seat 2's), each seat's final reward paid on its last step.
    fn finish(
        mut self,
        spec: &GameSpec,
        state: &State,
        outcome: &Outcome,
        reward: &RewardConfig,
    ) -> (GameSummary, Option<Batch>) {
        let mut summary = GameSummary {
            index: spec.index,
            opponent: spec.opponent.clone(),
            length: state.step_count,
            result: team_result(outcome),
            ..Default::default()
        };
        let mut total = 0.0;
        for (k, &seat) in LEARNING_SEATS.iter().enumerate() {
            let env_reward = outcome.rewards()[seat] as f32;
            let fin = self.trackers[k].final_reward(env_reward);
            let earned = self.trackers[k].breakdown();
            let paid_along_the_way = match reward.mode {
                RewardMode::Shaped => earned.intermediate(),
                RewardMode::Env => 0.0,
            };
            total += paid_along_the_way + fin;
            summary.add_seat(env_reward, &earned, state.agents[seat].alive);
            if let Some(r) = self.trajectories[k].rewards.last_mut() {
                *r += fin;
            }
        }
        summary.total_reward = total / 2.0;
        if self.options.jitter {
            summary.jitter_bins = jitter_bins(&self.jitter);
        }
        let batch = self.options.record.then(|| {
            let mut out = Batch::default();
            for t in &mut self.trajectories {
                t.end_trajectory();
                out.append(t);
            }
            out
        });
        (summary, batch)
    }
}

/// `win`, `loss` or `tie` for the learning team.
fn team_result(outcome: &Outcome) -> &'static str {
    match outcome.info.result {
        GameResult::Win if outcome.info.winners.contains(&(LEARNING_SEATS[0] as u8)) => "win",
        GameResult::Win => "loss",
        _ => "tie",
    }
}

impl GameSummary {
    /// Adds one learning seat's share of the means over the two seats (and its counts).
    fn add_seat(&mut self, env_reward: f32, earned: &Breakdown, alive: bool) {
        self.env_reward += env_reward / 2.0;
        self.intermediate_reward += earned.intermediate() / 2.0;
        self.kill_reward += earned.kill_reward / 2.0;
        self.explore_reward += earned.explore / 2.0;
        self.powerup_reward += earned.powerup / 2.0;
        self.wood_reward += earned.wood / 2.0;
        self.kills += earned.kills;
        self.survivors += alive as u32;
    }
}

/// Per [`JITTER_BIN`]-step bin: (steps that were jitter, steps) over both seats' flags.
fn jitter_bins(flags: &[Vec<bool>; 2]) -> Vec<[u32; 2]> {
    let mut bins: Vec<[u32; 2]> = Vec::new();
    for seat in flags {
        for (i, &f) in seat.iter().enumerate() {
            let bin = i / JITTER_BIN;
            if bins.len() <= bin {
                bins.resize(bin + 1, [0, 0]);
            }
            bins[bin][0] += f as u32;
            bins[bin][1] += 1;
        }
    }
    bins
}

/// Plays one game. With [`PlayOptions::record`], returns the learning seats' samples (one
/// trajectory per seat, seat 0's then seat 2's).
fn play_game(
    game: &Game,
    spec: &GameSpec,
    run_seed: u64,
    players: &Players,
    reward: &RewardConfig,
    options: PlayOptions,
    timing: &mut Timing,
) -> anyhow::Result<(GameSummary, Option<Batch>)> {
    let reward = &reward.against(&spec.opponent);
    let seed = game_seed(run_seed, spec.index as usize);
    let mut state = game.new_initial_state(seed);
    let mut opponents = Opponents::new(spec, players, seed, state.board.size())?;
    let mut team = LearningTeam::new(&state, seed, players, reward, options);
    let mut hunt = options
        .study
        .then(|| Hunt::new(LEARNING_SEATS, OPPONENT_SEATS));
    loop {
        let mut actions = [Action::Stop; 4];
        let t0 = Instant::now();
        team.decide(&state, players, &mut actions)?;
        let t1 = Instant::now();
        opponents.act(&state, &mut actions);
        let t2 = Instant::now();
        let was_alive = LEARNING_SEATS.map(|s| state.agents[s].alive);
        let outcome = state.step(&actions);
        let earned = team.observe(&state, was_alive, &actions);
        if let Some(h) = &mut hunt {
            h.observe(&state, earned);
        }
        timing.steps += 1;
        timing.inference += (t1 - t0).as_secs_f64();
        timing.opponents += (t2 - t1).as_secs_f64();
        timing.engine += t2.elapsed().as_secs_f64();
        if outcome.done {
            let (mut summary, batch) = team.finish(spec, &state, &outcome, reward);
            summary.hunt = hunt;
            return Ok((summary, batch));
        }
    }
}

/// Jitter (the paper's ablation A3) at the last step of `path`: the agent alternated
/// between two cells over its last 4 steps (A B A B), or has stood on one cell for more
/// than 40 steps.
pub fn is_jitter(path: &[(u8, u8)]) -> bool {
    let n = path.len();
    if n >= 4 {
        let (a, b, c, d) = (path[n - 4], path[n - 3], path[n - 2], path[n - 1]);
        if a == c && b == d && a != b {
            return true;
        }
    }
    // More than 40 steps on one cell: 42 positions in a row the same.
    if n > 41 {
        let last = path[n - 1];
        if path[n - 42..].iter().all(|&p| p == last) {
            return true;
        }
    }
    false
}

/// Plays `specs` over `threads` workers. Returns the summaries (in `specs` order), the
/// samples of all learning seats (games in `specs` order, seat 0 before seat 2) when
/// [`PlayOptions::record`], and the timing.
pub fn play(
    specs: &[GameSpec],
    run_seed: u64,
    players: &Players,
    reward: &RewardConfig,
    threads: usize,
    options: PlayOptions,
) -> anyhow::Result<(Vec<GameSummary>, Batch, Timing)> {
    let mut config = Config::team();
    if let Some(start) = players.learner_start {
        for seat in LEARNING_SEATS {
            config.start[seat] = start;
        }
    }
    let game = Game::new(config).map_err(|e| anyhow::anyhow!(e))?;
    // The values are computed on the policy's rows.
    if let Some(value) = &players.value {
        let unread = players.policy.unread();
        if !unread.is_empty() && value.reads_on_board(players.policy.meta.layout) {
            anyhow::bail!("the value network reads the on_board plane the policy's rows leave out");
        }
    }
    let start = Instant::now();
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<(usize, GameSummary, Option<Batch>)>> =
        Mutex::new(Vec::with_capacity(specs.len()));
    let timing = Mutex::new(Timing::default());
    let error: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1).min(specs.len().max(1)) {
            scope.spawn(|| {
                let mut local = Timing::default();
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= specs.len() {
                        break;
                    }
                    match play_game(
                        &game, &specs[i], run_seed, players, reward, options, &mut local,
                    ) {
                        Ok((s, b)) => results.lock().expect("no poisoned lock").push((i, s, b)),
                        Err(e) => {
                            *error.lock().expect("no poisoned lock") = Some(e);
                            next.store(specs.len(), Ordering::Relaxed);
                        }
                    }
                }
                timing.lock().expect("no poisoned lock").add(&local);
            });
        }
    });
    if let Some(e) = error.into_inner().expect("threads done") {
        return Err(e);
    }
    let mut results = results.into_inner().expect("threads done");
    results.sort_by_key(|r| r.0);
    let mut batch = Batch::default();
    let mut summaries = Vec::with_capacity(results.len());
    for (_, s, b) in results {
        if let Some(b) = b {
            batch.append(&b);
        }
        summaries.push(s);
    }
    let mut timing = timing.into_inner().expect("threads done");
    timing.wall = start.elapsed().as_secs_f64();
    Ok((summaries, batch, timing))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::tests::random_net;

    fn players(seed: u64) -> Players {
        let layout = features::Layout::Egocentric;
        let p = random_net(&[layout.row_len(), 32, NUM_ACTIONS], seed);
        let v = random_net(&[layout.row_len(), 16, 1], seed + 1);
        let meta = Meta {
            layout,
            action_filter: false,
        };
        Players {
            policy: Arc::new(PolicyNet::mlp(p.clone(), meta)),
            value: Some(Arc::new(v)),
            ppo18: Some(Arc::new(PolicyNet::mlp(p.clone(), meta))),
            past: vec![
                Arc::new(PolicyNet::mlp(p, meta)),
                Arc::new(PolicyNet::mlp(
                    random_net(&[layout.row_len(), 32, NUM_ACTIONS], seed + 2),
                    meta,
                )),
            ],
            pick: Pick::Sample,
            ppo18_pick: Pick::Sample,
            learner_start: None,
        }
    }

    #[test]
    fn a_folded_learner_records_rows_without_on_board_and_an_unfolded_value_is_refused() {
        let mut p = players(4);
        let layout = p.policy.meta.layout;
        let mut policy = random_net(&[layout.row_len(), 32, NUM_ACTIONS], 4);
        let mut value = random_net(&[layout.row_len(), 16, 1], 5);
        policy.fold_on_board(layout);
        p.policy = Arc::new(PolicyNet::mlp(policy, p.policy.meta));
        assert_eq!(p.policy.unread(), folded_inputs(layout));
        let specs = [GameSpec {
            index: 3,
            opponent: "smart_simple".into(),
        }];
        let r = RewardConfig::default();
        let err = play(&specs, 7, &p, &r, 1, PlayOptions::TRAINING)
            .err()
            .expect("a value network that reads on_board is refused");
        assert!(err.to_string().contains("on_board"), "{err}");
        value.fold_on_board(layout);
        p.value = Some(Arc::new(value));
        let (_, batch, _) = play(&specs, 7, &p, &r, 1, PlayOptions::TRAINING).unwrap();
        assert!(batch.len() > 20);
        let on_board = folded_inputs(layout);
        let mut cells = 0;
        for i in 0..batch.len() {
            let (index, _) = batch.rows.row(i);
            assert!(index.iter().all(|&k| !on_board.contains(&(k as usize))));
            // The cell planes are still there: one per cell of the board in view.
            cells += index
                .iter()
                .filter(|&&k| (k as usize) < layout.plane_inputs(12).start)
                .count();
        }
        assert!(
            cells >= 25 * batch.len(),
            "{cells} cell values in {} rows",
            batch.len()
        );
    }

    #[test]
    fn games_are_the_same_whatever_the_threads_and_samples_line_up() {
        let specs: Vec<GameSpec> = [
            "static",
            "smart_simple",
            "smart_simple_nobomb",
            "ppo18",
            PAST,
        ]
        .iter()
        .enumerate()
        .map(|(i, o)| GameSpec {
            index: i as u64 + 10,
            opponent: o.to_string(),
        })
        .collect();
        let p = players(4);
        let r = RewardConfig::default();
        let (s1, b1, t1) = play(&specs, 7, &p, &r, 1, PlayOptions::TRAINING).unwrap();
        let (s2, b2, _) = play(&specs, 7, &p, &r, 3, PlayOptions::TRAINING).unwrap();
        assert_eq!(s1.len(), 5);
        for (a, b) in s1.iter().zip(&s2) {
            assert_eq!((a.index, a.length, a.result), (b.index, b.length, b.result));
            assert_eq!(a.total_reward, b.total_reward);
        }
        assert_eq!(b1.actions, b2.actions);
        assert_eq!(b1.rewards, b2.rewards);
        assert_eq!(b1.ends.len(), 10, "two trajectories per game");
        assert_eq!(*b1.ends.last().unwrap(), b1.len());
        assert_eq!(b1.rows.len(), b1.len());
        assert!(t1.steps > 0);
        // The rewards paid add up to each game's total (both seats).
        let total: f32 = b1.rewards.iter().sum();
        let expected: f32 = s1.iter().map(|s| 2.0 * s.total_reward).sum();
        assert!((total - expected).abs() < 1e-3, "{total} vs {expected}");
        // Unknown opponents are an error, not a panic.
        let bad = [GameSpec {
            index: 0,
            opponent: "nobody".into(),
        }];
        assert!(play(&bad, 7, &p, &r, 1, PlayOptions::TRAINING).is_err());
    }

    #[test]
    fn a_past_game_plays_one_of_the_runs_past_policies_chosen_by_its_seed() {
        let p = players(4);
        let r = RewardConfig::default();
        let specs: Vec<GameSpec> = (0..12)
            .map(|i| GameSpec {
                index: i,
                opponent: PAST.into(),
            })
            .collect();
        let (past, _, _) = play(&specs, 7, &p, &r, 2, PlayOptions::TRAINING).unwrap();
        // Each game is the game against one pool member alone (in PPO-18's seat here),
        // and both members are drawn over the twelve games.
        let as_ppo18: Vec<GameSpec> = specs
            .iter()
            .map(|s| GameSpec {
                opponent: "ppo18".into(),
                ..s.clone()
            })
            .collect();
        let alone: Vec<Vec<GameSummary>> = p
            .past
            .iter()
            .map(|member| {
                let players = Players {
                    ppo18: Some(member.clone()),
                    ..p.clone()
                };
                play(&as_ppo18, 7, &players, &r, 2, PlayOptions::TRAINING)
                    .unwrap()
                    .0
            })
            .collect();
        let key = |g: &GameSummary| (g.length, g.result, g.total_reward.to_bits());
        let mut drawn = [0; 2];
        for (i, game) in past.iter().enumerate() {
            let k = (0..2)
                .find(|&k| key(&alone[k][i]) == key(game))
                .unwrap_or_else(|| panic!("game {i} is neither past policy's"));
            drawn[k] += 1;
        }
        assert!(drawn.iter().all(|&n| n > 0), "both drawn: {drawn:?}");
        // No past policy yet: an error naming it, not a panic.
        let none = Players {
            past: Vec::new(),
            ..p.clone()
        };
        let Err(e) = play(&specs[..1], 7, &none, &r, 1, PlayOptions::TRAINING) else {
            panic!("a past game with no past policy was played");
        };
        assert!(format!("{e:#}").contains("no past policy"), "{e:#}");
    }

    #[test]
    fn jitter_is_alternation_or_standing_still() {
        assert!(!is_jitter(&[(1, 1), (1, 2), (1, 3), (1, 4)]));
        assert!(is_jitter(&[(1, 1), (1, 2), (1, 1), (1, 2)]));
        assert!(!is_jitter(&[(1, 1); 41]));
        assert!(is_jitter(&[(1, 1); 42]));
    }
}
