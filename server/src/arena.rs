//! Matches: seats (hosted agents or remote players), the step loop with its per-move
//! deadline, results, replays and timings — shared by the WebSocket rooms ([`crate::ws`])
//! and `POST /matches` ([`crate::http::matches`]).
//!
//! A match runs as one task. Each step it sends every connected remote seat its frame (the
//! observation of a living seat, `{"d":true}` for a dead one) through that player's
//! [`Event`] channel, computes the hosted seats' actions meanwhile, then waits for the
//! living remote seats' [`Reply`]s until the deadline; a late, missing or stale (wrong
//! turn id) action plays as Stop, and a player that disconnects plays Stop for the rest
//! of the match. Matches with no remote seat run on a blocking thread.
//!
//! While a match runs, spectators ([`crate::viewer`]) can follow it: each step's state is
//! published (as [`crate::viewer::view`] JSON) to those watching, and only when someone
//! watches. A ladder match ([`MatchSpec::ladder`]) stores its rating changes in the
//! transaction that stores its result.

use crate::config::ServerConfig;
use crate::db::{self, Finished, MatchRecord};
use crate::ladder::{self, rating::Result2, Pairing};
use crate::metrics::label;
use crate::ws::lobby::Lobby;
use crate::ws::protocol;
use crate::AppState;
use agents::battle::game_seed;
use agents::Agent;
use axum::body::Bytes;
use rules::replay::Replay;
use rules::{Action, Config, Game, Observation, MAX_AGENTS};
use serde::Serialize;
use serde_json::json;
use std::collections::HashMap;
use std::sync::atomic::{AtomicU32, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, watch};

/// The env of WebSocket rooms: the reference server is started with a mode (its `init()`
/// asks; its documented example and public server use `PommeTeamCompetition-v0`).
pub const DEFAULT_ENV: &str = "PommeTeamCompetition-v0";

/// Who plays a seat.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Seat {
    /// A hosted agent, by name (see [`crate::hosted::AgentHost`]).
    Hosted(String),
    /// A WebSocket player.
    Remote,
}

impl Seat {
    /// The agent's name, or `remote`.
    pub fn name(&self) -> &str {
        match self {
            Seat::Hosted(n) => n,
            Seat::Remote => "remote",
        }
    }
}

/// Everything that defines one match.
#[derive(Debug, Clone)]
pub struct MatchSpec {
    pub id: String,
    pub config: Config,
    pub seed: u64,
    /// How long each step waits for the remote players' actions.
    pub deadline: Duration,
    pub seats: Vec<Seat>,
    /// `public`, `room`, `vs`, `team` or `api`.
    pub source: &'static str,
    pub room: Option<String>,
    /// When it was created (ms since the epoch).
    pub created_at_ms: i64,
    /// The least time each step takes (zero: as fast as the players answer), so that
    /// people can watch.
    pub pace: Duration,
    /// The ladder's entrants, for a ladder match.
    pub ladder: Option<Pairing>,
}

impl MatchSpec {
    /// The database row of this match with `status`.
    pub fn record(&self, status: &str, started_at_ms: Option<i64>) -> MatchRecord {
        MatchRecord {
            id: self.id.clone(),
            env: self.config.env_id.clone(),
            seed: self.seed,
            seats: self.seats.iter().map(|s| s.name().to_string()).collect(),
            source: self.source.to_string(),
            room: self.room.clone(),
            status: status.to_string(),
            result: None,
            winners: None,
            rewards: None,
            steps: None,
            deadline_ms: self.deadline.as_millis() as u64,
            created_at_ms: self.created_at_ms,
            started_at_ms,
            finished_at_ms: None,
            timings: None,
        }
    }
}

/// What a match tells one remote player's connection.
#[derive(Debug)]
pub enum Event {
    /// The match starts; actions for `seat` go to `replies`.
    Start {
        match_id: String,
        seat: usize,
        replies: mpsc::UnboundedSender<Reply>,
    },
    /// A gzip-compressed observation (or dead) frame.
    Frame(Bytes),
    /// The match is over.
    End { reward: i8, seat: usize },
    /// The match this player waited for was dropped before it started: nobody filled its
    /// other remote seats in time.
    Expired { match_id: String },
}

/// What a remote player's connection tells its match.
#[derive(Debug, Clone)]
pub enum Reply {
    Act {
        seat: usize,
        turn_id: String,
        action: Action,
    },
    /// The player disconnected.
    Left { seat: usize },
}

/// A remote player seated in a match.
#[derive(Debug)]
pub struct Remote {
    pub player_id: String,
    pub events: mpsc::UnboundedSender<Event>,
}

/// One of the server's `max_matches` places; freed when dropped.
#[derive(Debug)]
pub struct Slot {
    running: Arc<AtomicUsize>,
}

impl Drop for Slot {
    fn drop(&mut self) {
        self.running.fetch_sub(1, Ordering::AcqRel);
    }
}

/// What spectators of a running match see: the latest state's view JSON (`None` until
/// someone watches).
pub type View = Option<Arc<String>>;

/// A running match as others see it.
pub struct Live {
    pub step: AtomicU32,
    pub view: watch::Sender<View>,
}

/// The matches of one server and the WebSocket lobby that fills their seats.
pub struct Arena {
    max_matches: usize,
    running: Arc<AtomicUsize>,
    /// Each running match's step and state for spectators.
    live: Mutex<HashMap<String, Arc<Live>>>,
    /// Players waiting in rooms, and matches waiting for remote players.
    pub lobby: Lobby,
}

impl Arena {
    /// An arena with the limits of `config`.
    pub fn new(config: &ServerConfig) -> Arena {
        Arena {
            max_matches: config.max_matches,
            running: Arc::new(AtomicUsize::new(0)),
            live: Mutex::new(HashMap::new()),
            lobby: Lobby::new(config),
        }
    }

    /// Matches running now.
    pub fn running(&self) -> usize {
        self.running.load(Ordering::Acquire)
    }

    /// Whether another match may start now.
    pub fn has_room(&self) -> bool {
        self.running() < self.max_matches
    }

    /// Takes a place for a match, unless `max_matches` are running.
    pub fn try_reserve(&self) -> Option<Slot> {
        let mut cur = self.running.load(Ordering::Acquire);
        loop {
            if cur >= self.max_matches {
                return None;
            }
            match self.running.compare_exchange_weak(
                cur,
                cur + 1,
                Ordering::AcqRel,
                Ordering::Acquire,
            ) {
                Ok(_) => {
                    return Some(Slot {
                        running: self.running.clone(),
                    })
                }
                Err(now) => cur = now,
            }
        }
    }

    /// The step a running match is at.
    pub fn live_step(&self, id: &str) -> Option<u32> {
        self.live
            .lock()
            .expect("live lock")
            .get(id)
            .map(|s| s.step.load(Ordering::Relaxed))
    }

    /// Follows running match `id`: the receiver of its states (the current one is
    /// published within a step); closed when the match ends.
    pub fn watch(&self, id: &str) -> Option<watch::Receiver<View>> {
        self.live
            .lock()
            .expect("live lock")
            .get(id)
            .map(|l| l.view.subscribe())
    }

    /// The ids of the matches running now.
    pub fn live_ids(&self) -> Vec<String> {
        self.live
            .lock()
            .expect("live lock")
            .keys()
            .cloned()
            .collect()
    }
}

/// A new match id: ten characters of a UUID v4, as the reference's match ids.
pub fn new_match_id() -> String {
    uuid::Uuid::new_v4().to_string()[..10].to_string()
}

/// A turn id: five hex digits, as the reference's, different from `prev`.
fn new_turn_id(prev: &str) -> String {
    loop {
        let t = format!("{:05x}", rand::random::<u32>() & 0xF_FFFF);
        if t != prev {
            return t;
        }
    }
}

/// Starts `spec` with `remotes[seat]` for its remote seats, holding `slot` until it ends.
pub fn start(state: &Arc<AppState>, spec: MatchSpec, remotes: Vec<Option<Remote>>, slot: Slot) {
    let step = Arc::new(Live {
        step: AtomicU32::new(0),
        view: watch::Sender::new(None),
    });
    state
        .arena
        .live
        .lock()
        .expect("live lock")
        .insert(spec.id.clone(), step.clone());
    state
        .metrics
        .inc("matches_started_total", label("source", spec.source));
    state.metrics.gauge_add("matches_running", String::new(), 1);
    let state = state.clone();
    if remotes.iter().all(Option::is_none) {
        let handle = tokio::runtime::Handle::current();
        tokio::task::spawn_blocking(move || handle.block_on(run(state, spec, remotes, step, slot)));
    } else {
        tokio::spawn(run(state, spec, remotes, step, slot));
    }
}

/// Answer counts of one remote seat.
#[derive(Debug, Default, Clone, Serialize)]
struct RemoteStats {
    on_time: u32,
    /// Steps that went without an answer in time (late or none).
    missing: u32,
    /// Answers with another step's turn id (late ones, mostly).
    stale: u32,
    /// Further answers for a step already answered (the last one counts).
    repeated: u32,
    mean_reply_ms: f64,
    /// The step at which the player disconnected.
    left_at_step: Option<u32>,
}

struct RemoteSeat {
    events: mpsc::UnboundedSender<Event>,
    connected: bool,
    stats: RemoteStats,
    reply_ms_sum: f64,
}

impl RemoteSeat {
    fn leave(&mut self, step: u32) {
        if self.connected {
            self.connected = false;
            self.stats.left_at_step = Some(step);
        }
    }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1000.0
}

fn round3(x: f64) -> f64 {
    (x * 1000.0).round() / 1000.0
}

async fn run(
    state: Arc<AppState>,
    spec: MatchSpec,
    remotes: Vec<Option<Remote>>,
    live_step: Arc<Live>,
    slot: Slot,
) {
    let id = spec.id.clone();
    if let Err(e) = state
        .db
        .upsert_match(spec.record("running", Some(db::now_ms())))
        .await
    {
        tracing::error!(match_id = %id, "cannot record the match: {e:#}");
    }
    let outcome = play(&state, &spec, remotes, &live_step).await;
    state
        .metrics
        .gauge_add("matches_running", String::new(), -1);
    match outcome {
        Ok((finished, remotes)) => {
            state
                .metrics
                .inc("matches_finished_total", label("result", &finished.result));
            let rewards = finished.rewards.clone();
            // Stored before players hear of the end, so that they can ask for the replay;
            // a ladder match's rating changes in the same transaction.
            let stored = match spec.ladder.clone() {
                None => state.db.finish_match(&id, finished).await,
                Some(pairing) => {
                    let result = ladder_result(&finished.winners);
                    let (mid, at) = (id.clone(), finished.finished_at_ms);
                    state
                        .db
                        .finish_match_with(&id, finished, move |tx| {
                            ladder::store::record(tx, &mid, &pairing.sides, result, at)
                        })
                        .await
                }
            };
            if let Err(e) = stored {
                tracing::error!(match_id = %id, "cannot store the result: {e:#}");
            }
            for (seat, r) in remotes.iter().enumerate() {
                if let Some(r) = r.as_ref().filter(|r| r.connected) {
                    let _ = r.events.send(Event::End {
                        reward: rewards[seat],
                        seat,
                    });
                }
            }
        }
        Err((e, remotes)) => {
            tracing::error!(match_id = %id, "match aborted: {e}");
            state.metrics.inc("matches_aborted_total", String::new());
            let _ = state.db.set_status(&id, "aborted").await;
            for (seat, r) in remotes.into_iter().enumerate() {
                if let Some(r) = r {
                    let _ = r.events.send(Event::End { reward: 0, seat });
                }
            }
        }
    }
    // Spectators see the end once the result is stored.
    state.arena.live.lock().expect("live lock").remove(&id);
    drop(live_step);
    drop(slot);
    if spec.ladder.is_some() {
        state.ladder.match_ended();
    }
}

/// A Team match's result for the ladder: side 0 (seats 0 and 2) or side 1 won, or a tie.
fn ladder_result(winners: &[u8]) -> Result2 {
    match winners.first() {
        Some(w) if w % 2 == 0 => Result2::Side0,
        Some(_) => Result2::Side1,
        None => Result2::Tie,
    }
}

type Seats = Vec<Option<RemoteSeat>>;

/// Plays the match to its end: its result, replay and timings.
async fn play(
    state: &AppState,
    spec: &MatchSpec,
    remotes: Vec<Option<Remote>>,
    live: &Live,
) -> Result<(Finished, Seats), (String, Seats)> {
    let started = Instant::now();
    let (tx, mut rx) = mpsc::unbounded_channel::<Reply>();
    let mut seats: Seats = remotes
        .into_iter()
        .map(|r| {
            r.map(|r| RemoteSeat {
                events: r.events,
                connected: true,
                stats: RemoteStats::default(),
                reply_ms_sum: 0.0,
            })
        })
        .collect();
    let game = match Game::new(spec.config.clone()) {
        Ok(g) => g,
        Err(e) => return Err((e, seats)),
    };
    let n = game.num_agents();
    if spec.seats.len() != n || seats.len() != n {
        let e = format!("{} seats for a {n}-seat game", spec.seats.len());
        return Err((e, seats));
    }
    let mut hosted: Vec<Option<Box<dyn Agent>>> = Vec::with_capacity(n);
    for (seat, s) in spec.seats.iter().enumerate() {
        hosted.push(match s {
            Seat::Hosted(name) => match state.agents.create(name, game_seed(spec.seed, seat + 1)) {
                Ok(mut a) => {
                    a.reset();
                    Some(a)
                }
                Err(e) => return Err((e, seats)),
            },
            Seat::Remote => None,
        });
    }
    let mut gs = game.new_initial_state(spec.seed);
    let names: Vec<String> = spec.seats.iter().map(|s| s.name().to_string()).collect();
    let mut replay = Replay::new(game.config(), &gs, names);
    let publish = |gs: &rules::State| {
        if live.view.receiver_count() > 0 {
            live.view
                .send_replace(Some(Arc::new(crate::viewer::view::state(gs))));
        }
    };
    publish(&gs);

    for (seat, r) in seats.iter_mut().enumerate() {
        if let Some(r) = r {
            let start = Event::Start {
                match_id: spec.id.clone(),
                seat,
                replies: tx.clone(),
            };
            if r.events.send(start).is_err() {
                r.leave(0);
            }
        }
    }
    // Only the players' connections hold senders now: when all are gone, waits end.
    drop(tx);

    let dead = Bytes::from(protocol::dead_frame());
    let mut gzip = protocol::Gzip::default();
    let mut obs = Observation::empty(gs.board.size());
    let mut waits: Vec<f64> = Vec::new();
    // Per step with remote players: time to build and hand over their frames.
    let mut send_ms = 0.0f64;
    let mut act_ms = vec![0.0f64; n];
    let mut turn = String::new();
    let has_remote = seats.iter().any(Option::is_some);
    let outcome = loop {
        turn = new_turn_id(&turn);
        let sent = Instant::now();
        let paced = (!spec.pace.is_zero()).then(|| sent + spec.pace);
        let mut pending = 0u8;
        let mut actions = [Action::Stop; MAX_AGENTS];
        for (seat, r) in seats.iter_mut().enumerate() {
            let Some(r) = r.as_mut().filter(|r| r.connected) else {
                continue;
            };
            let alive = gs.agents[seat].alive;
            let frame = if alive {
                gs.observe_into(seat, &mut obs);
                Bytes::from(gzip.obs_frame(&obs, &turn))
            } else {
                dead.clone()
            };
            if r.events.send(Event::Frame(frame)).is_err() {
                r.leave(gs.step_count);
            } else if alive {
                pending |= 1 << seat;
            }
        }
        if pending != 0 {
            send_ms += ms(sent.elapsed());
        }
        for (seat, agent) in hosted.iter_mut().enumerate() {
            if let Some(agent) = agent {
                if gs.agents[seat].alive {
                    let t = Instant::now();
                    gs.observe_into(seat, &mut obs);
                    actions[seat] = agent.act(&obs);
                    act_ms[seat] += ms(t.elapsed());
                }
            }
        }
        if pending != 0 {
            let deadline = tokio::time::sleep_until((sent + spec.deadline).into());
            tokio::pin!(deadline);
            while pending != 0 {
                tokio::select! {
                    biased;
                    reply = rx.recv() => match reply {
                        Some(Reply::Act { seat, turn_id, action }) => {
                            let Some(r) = seats.get_mut(seat).and_then(Option::as_mut) else {
                                continue;
                            };
                            if turn_id != turn || !gs.agents[seat].alive {
                                r.stats.stale += 1;
                                state.metrics.inc("remote_actions_total", label("outcome", "stale"));
                                continue;
                            }
                            actions[seat] = action;
                            if pending & (1 << seat) != 0 {
                                pending &= !(1 << seat);
                                r.stats.on_time += 1;
                                r.reply_ms_sum += ms(sent.elapsed());
                            } else {
                                r.stats.repeated += 1;
                            }
                        }
                        Some(Reply::Left { seat }) => {
                            if let Some(r) = seats.get_mut(seat).and_then(Option::as_mut) {
                                r.leave(gs.step_count);
                                actions[seat] = Action::Stop;
                            }
                            pending &= !(1u8 << seat.min(7));
                        }
                        None => break,
                    },
                    _ = &mut deadline => break,
                }
            }
            for (seat, r) in seats.iter_mut().enumerate() {
                if pending & (1 << seat) != 0 {
                    if let Some(r) = r {
                        r.stats.missing += 1;
                    }
                    state
                        .metrics
                        .inc("remote_actions_total", label("outcome", "missing"));
                }
            }
            let waited = sent.elapsed();
            waits.push(ms(waited));
            state
                .metrics
                .observe("match_step_wait_seconds", String::new(), waited);
        } else if has_remote && gs.step_count % 16 == 15 {
            // Nothing awaited this step (every remote seat dead or gone): let others run.
            tokio::task::yield_now().await;
        }
        let outcome = gs.step(&actions);
        replay.push(&actions[..n]);
        live.step.store(gs.step_count, Ordering::Relaxed);
        publish(&gs);
        if let Some(until) = paced.filter(|_| !outcome.done) {
            tokio::time::sleep_until(until.into()).await;
        }
        if outcome.done {
            replay.finish(&outcome);
            break outcome;
        }
    };

    let wall = started.elapsed();
    let steps = gs.step_count;
    let mut sorted = waits.clone();
    sorted.sort_by(f64::total_cmp);
    let mean_wait = if waits.is_empty() {
        0.0
    } else {
        waits.iter().sum::<f64>() / waits.len() as f64
    };
    let seat_timings: Vec<serde_json::Value> = (0..n)
        .map(|seat| match (&spec.seats[seat], &mut seats[seat]) {
            (Seat::Remote, Some(r)) => {
                let answered = r.stats.on_time.max(1) as f64;
                r.stats.mean_reply_ms = round3(r.reply_ms_sum / answered);
                let mut v = serde_json::to_value(&r.stats).expect("plain fields");
                v["seat"] = json!(seat);
                v["kind"] = json!("remote");
                v
            }
            (s, _) => json!({
                "seat": seat,
                "kind": "hosted",
                "agent": s.name(),
                "mean_act_ms": round3(act_ms[seat] / steps.max(1) as f64),
            }),
        })
        .collect();
    let timings = json!({
        "wall_ms": round3(ms(wall)),
        "steps_per_s": round3(steps as f64 / wall.as_secs_f64().max(1e-9)),
        "deadline_ms": spec.deadline.as_millis() as u64,
        "remote_wait_ms": {
            "steps": waits.len(),
            "frames_mean": round3(send_ms / waits.len().max(1) as f64),
            "mean": round3(mean_wait),
            "p50": round3(percentile(&sorted, 0.5)),
            "p99": round3(percentile(&sorted, 0.99)),
            "max": round3(sorted.last().copied().unwrap_or(0.0)),
        },
        "seats": seat_timings,
    });
    let replay_json = serde_json::to_string(&replay).expect("a replay serializes");
    let finished = Finished {
        result: outcome.info.result.name().to_string(),
        winners: outcome.info.winners.to_vec(),
        rewards: outcome.rewards().to_vec(),
        steps,
        finished_at_ms: db::now_ms(),
        timings,
        replay_json,
    };
    Ok((finished, seats))
}

/// A match asked for over HTTP.
#[derive(Debug, Clone)]
pub struct NewMatch {
    pub config: Config,
    pub seats: Vec<Seat>,
    pub seed: u64,
    pub deadline: Duration,
    /// The least time per step (see [`MatchSpec::pace`]).
    pub pace: Duration,
}

/// Why a match could not be created.
#[derive(Debug, thiserror::Error)]
pub enum CreateError {
    #[error("full: {0} matches are running (max_matches)")]
    Full(usize),
    #[error("database: {0:#}")]
    Db(anyhow::Error),
}

/// Creates a match of hosted agents and remote seats (names checked by the caller). With
/// no remote seat it starts at once (`running`); otherwise it waits (`waiting`) for
/// WebSocket players joining room `match:<id>`, and starts when the last one joins.
pub async fn create(state: &Arc<AppState>, m: NewMatch) -> Result<MatchRecord, CreateError> {
    let mut id = new_match_id();
    while state.db.has_match(&id).await.map_err(CreateError::Db)? {
        id = new_match_id();
    }
    let remote = m.seats.contains(&Seat::Remote);
    let spec = MatchSpec {
        room: remote.then(|| format!("match:{id}")),
        id,
        config: m.config,
        seed: m.seed,
        deadline: m.deadline,
        seats: m.seats,
        source: "api",
        created_at_ms: db::now_ms(),
        pace: m.pace,
        ladder: None,
    };
    if remote {
        let record = spec.record("waiting", None);
        state
            .db
            .upsert_match(record.clone())
            .await
            .map_err(CreateError::Db)?;
        state.arena.lobby.add_pending(spec);
        let (state, id) = (state.clone(), record.id.clone());
        let timeout = Duration::from_secs(state.config.join_timeout_s);
        tokio::spawn(async move {
            tokio::time::sleep(timeout).await;
            if let Some(spec) = state.arena.lobby.expire_pending(&id) {
                tracing::info!(match_id = %id, "no players joined in time: expired");
                if let Err(e) = state.db.upsert_match(spec.record("expired", None)).await {
                    tracing::error!(match_id = %id, "recording the expiry: {e:#}");
                }
            }
        });
        Ok(record)
    } else {
        let slot = state
            .arena
            .try_reserve()
            .ok_or_else(|| CreateError::Full(state.arena.running()))?;
        let record = spec.record("running", Some(db::now_ms()));
        state
            .db
            .upsert_match(record.clone())
            .await
            .map_err(CreateError::Db)?;
        let n = spec.seats.len();
        start(state, spec, (0..n).map(|_| None).collect(), slot);
        Ok(record)
    }
}
