//! Matches: seats (hosted agents or remote players), the step loop with its per-move
//! deadline, results, replays and timings — for the WebSocket rooms ([`crate::ws`]), the
//! ladder ([`crate::ladder`]) and `POST /matches` ([`crate::http::matches`]).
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
//! watches.
//!
//! The arena knows nothing of who made a match: it tells what happened to the
//! [`Listener`] it is handed when it is made (the server's forwards to the lobby and the
//! ladder, see [`crate::app`]), which seats the matches that wait for remote players,
//! stores what goes with a result in the transaction that stores it (a ladder match's
//! rating changes) and hears when a match ends.
//!
//! A result the database refuses (a full disk, a locked file) is not dropped: it is kept
//! in memory, in order, with what the listener stores with it, and retried with back-off
//! ([`crate::faults`]) until it is written; the listener hears of the match's end once it
//! is. Its players are told the end at once. While results wait, `/healthz` says so and
//! the ladder pauses; past `--max-unwritten-results` no new match starts.

use crate::access::quota::Hold;
use crate::access::Client;
use crate::db::{self, Db, Finished, MatchRecord, Rated};
use crate::error_throttled;
use crate::faults::{Backoff, LogThrottle, Unwritten, LOG_INTERVAL, RETRY_FIRST, RETRY_MAX};
use crate::hosted::AgentHost;
use crate::metrics::{label, Metrics};
use crate::viewer::view;
use crate::ws::protocol;
use agents::battle::game_seed;
use agents::Agent;
use axum::body::Bytes;
use rules::replay::Replay;
use rules::state::Message;
use rules::{Action, Config, Game, Move, Observation, Outcome, MAX_AGENTS};
use serde::Serialize;
use serde_json::json;
use std::collections::{HashMap, HashSet};
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicUsize, Ordering};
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
    /// An agent server at this URL that the server calls (the reference's docker-agent
    /// protocol, see [`crate::http_seat`]), checked by whoever made the match.
    Http(String),
}

impl Seat {
    /// The agent's name, `remote`, or an HTTP seat's URL.
    pub fn name(&self) -> &str {
        match self {
            Seat::Hosted(n) | Seat::Http(n) => n,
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
    /// `public`, `room`, `vs`, `team`, `api` or `ladder`.
    pub source: &'static str,
    pub room: Option<String>,
    /// When it was created (ms since the epoch).
    pub created_at_ms: i64,
    /// The least time each step takes (zero: as fast as the players answer), so that
    /// people can watch.
    pub pace: Duration,
    /// Who made it, for a match made over HTTP.
    pub owner: Option<Client>,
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
            owner: self.owner.as_ref().map(Client::owner),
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
    /// To an HTTP seat, instead of frames: its living agent's observation as the
    /// reference's HTTP agents get it ([`Observation::to_json`]), to answer by `deadline`.
    Observation {
        turn_id: String,
        json: String,
        deadline: Instant,
    },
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
        /// The action, and in radio games the words sent with it.
        play: Move,
    },
    /// The player answered this turn with something that is not a move (an HTTP seat's
    /// failed or malformed answer): it plays Stop this step, without waiting out the
    /// deadline.
    Failed { seat: usize, turn_id: String },
    /// The player disconnected.
    Left { seat: usize },
}

/// A remote player seated in a match.
#[derive(Debug)]
pub struct Remote {
    pub player_id: String,
    pub events: mpsc::UnboundedSender<Event>,
}

/// Who hears what happens to the arena's matches: the arena is handed one when it is made
/// and knows nothing else of who made a match or waits for its end.
pub trait Listener: Send + Sync {
    /// A match made with [`Arena::create`] waits for its remote players: the listener
    /// seats them and starts it ([`Arena::start`]), or lets it expire.
    fn waiting(&self, match_: Waiting);

    /// Match `spec` finished as `finished`: the rating change its result is stored with
    /// (in one transaction, so both are stored or neither), if it is rated. Asked again
    /// on each try of a kept result.
    fn rated(&self, spec: &MatchSpec, finished: &Finished) -> Option<Rated>;

    /// Match `spec` ended (finished or aborted) and gave back its place; for a finished
    /// match, once its result is stored (later, for a result kept while the database
    /// refused it: [`Listener::rated`] is called again on each try until one commits).
    fn ended(&self, spec: &MatchSpec);
}

/// What an arena works with.
pub struct Handles {
    /// The hosted agents that play hosted seats.
    pub agents: Arc<AgentHost>,
    /// Where matches, results and replays are recorded.
    pub db: Db,
    /// Where matches and remote answers are counted.
    pub metrics: Arc<Metrics>,
    /// Who hears what happens to matches.
    pub listener: Arc<dyn Listener>,
    /// Most results kept while the database refuses them before new matches are refused
    /// (`--max-unwritten-results`).
    pub max_unwritten: usize,
    /// Who seats the HTTP seats.
    pub dialer: Arc<dyn Dialer>,
}

/// Seats the players the arena calls itself, at a URL ([`Seat::Http`]): the arena knows
/// nothing of how (see [`crate::http_seat`]).
pub trait Dialer: Send + Sync {
    /// The player of `seat` at `url` in a match of `config`, ready to play (or gone,
    /// telling so when the match starts) once the future resolves.
    fn dial(
        &self,
        url: &str,
        seat: usize,
        config: &Config,
    ) -> std::pin::Pin<Box<dyn std::future::Future<Output = Remote> + Send + '_>>;
}

/// One of the server's `max_matches` places; freed when dropped.
#[derive(Debug)]
pub struct Slot {
    running: Arc<AtomicUsize>,
    /// The place the match takes in its owner's quota, given back when the game ends.
    quota: Option<Hold>,
}

impl Slot {
    /// This slot, holding `quota` too until the match ends.
    pub fn with_quota(mut self, quota: Option<Hold>) -> Slot {
        self.quota = quota;
        self
    }

    /// Gives the owner's quota place back (the server's place stays held): done before
    /// the result is stored, so that whoever reads the match as finished may make another.
    fn release_quota(&mut self) {
        self.quota = None;
    }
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

/// The matches of one server.
pub struct Arena {
    max_matches: usize,
    running: Arc<AtomicUsize>,
    /// Each running match's step and state for spectators.
    live: Mutex<HashMap<String, Arc<Live>>>,
    agents: Arc<AgentHost>,
    db: Db,
    metrics: Arc<Metrics>,
    listener: Arc<dyn Listener>,
    dialer: Arc<dyn Dialer>,
    /// Finished matches whose results the database refused, oldest first.
    unwritten: Unwritten<Kept>,
    /// Held while kept results are written, so that one writer tries them at a time.
    writing: tokio::sync::Mutex<()>,
    /// Set when the server drains: no match starts any more.
    draining: AtomicBool,
    /// `true` once the drain's grace is over: the matches still running stop, `aborted`.
    stop: watch::Sender<bool>,
    /// Matches stopped by `stop`.
    cut_short: AtomicUsize,
}

/// What [`Arena::drain`] did with the matches running when it began.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Drained {
    /// Ended within the grace (their results stored as usual).
    pub finished: usize,
    /// Still running when the grace was over: recorded `aborted`, their players told the
    /// match ended.
    pub aborted: usize,
}

/// A finished match whose result waits to be written.
#[derive(Clone)]
struct Kept {
    spec: Arc<MatchSpec>,
    finished: Finished,
}

/// One line per interval for each error that can repeat per match.
static RECORD_FAILED: LogThrottle = LogThrottle::new(LOG_INTERVAL);
static STORE_FAILED: LogThrottle = LogThrottle::new(LOG_INTERVAL);
static ABORTED: LogThrottle = LogThrottle::new(LOG_INTERVAL);

impl Arena {
    /// An arena of at most `max_matches` running matches.
    pub fn new(max_matches: usize, handles: Handles) -> Arena {
        Arena {
            max_matches,
            running: Arc::new(AtomicUsize::new(0)),
            live: Mutex::new(HashMap::new()),
            agents: handles.agents,
            db: handles.db,
            metrics: handles.metrics,
            listener: handles.listener,
            dialer: handles.dialer,
            unwritten: Unwritten::new(handles.max_unwritten),
            writing: tokio::sync::Mutex::new(()),
            draining: AtomicBool::new(false),
            stop: watch::Sender::new(false),
            cut_short: AtomicUsize::new(0),
        }
    }

    /// The ids of the matches whose results wait to be written, oldest first.
    pub fn unwritten_ids(&self) -> Vec<String> {
        self.unwritten.ids()
    }

    /// What is wrong now, if anything (for `/healthz` and the ladder): results that wait
    /// to be written, and the last reason.
    pub fn fault(&self) -> Option<String> {
        let n = self.unwritten.len();
        (n > 0).then(|| {
            format!(
                "{n} match results not yet written: {}",
                self.unwritten.last_error()
            )
        })
    }

    /// Why no new match may start now: as many results wait to be written as
    /// `--max-unwritten-results` allows.
    pub fn refusal(&self) -> Option<String> {
        self.unwritten.is_full().then(|| {
            format!(
                "no new matches: {} (the most --max-unwritten-results keeps)",
                self.fault().unwrap_or_default()
            )
        })
    }

    /// Matches running now.
    pub fn running(&self) -> usize {
        self.running.load(Ordering::Acquire)
    }

    /// Whether matches may start at all: not while the server drains, nor while the kept
    /// results are at their cap.
    fn accepting(&self) -> bool {
        !self.draining.load(Ordering::Acquire) && !self.unwritten.is_full()
    }

    /// Whether another match may start now.
    pub fn has_room(&self) -> bool {
        self.accepting() && self.running() < self.max_matches
    }

    /// Takes a place for a match, unless `max_matches` are running.
    pub fn try_reserve(&self) -> Option<Slot> {
        if !self.accepting() {
            return None;
        }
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
                        quota: None,
                        running: self.running.clone(),
                    })
                }
                Err(now) => cur = now,
            }
        }
    }

    fn lock_live(&self) -> std::sync::MutexGuard<'_, HashMap<String, Arc<Live>>> {
        self.live.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The step a running match is at.
    pub fn live_step(&self, id: &str) -> Option<u32> {
        self.lock_live()
            .get(id)
            .map(|s| s.step.load(Ordering::Relaxed))
    }

    /// The record as JSON, with the current step of a running match. A match's live entry
    /// outlives its `finished` record by a moment, so only a running record shows a step.
    pub fn with_live_step(&self, m: MatchRecord) -> serde_json::Value {
        let step = (m.status == "running")
            .then(|| self.live_step(&m.id))
            .flatten();
        let mut v = serde_json::to_value(m).expect("plain fields");
        if let Some(step) = step {
            v["step"] = json!(step);
        }
        v
    }

    /// Follows running match `id`: the receiver of its states (the current one is
    /// published within a step); closed when the match ends.
    pub fn watch(&self, id: &str) -> Option<watch::Receiver<View>> {
        self.lock_live().get(id).map(|l| l.view.subscribe())
    }

    /// The ids of the matches running now.
    pub fn live_ids(&self) -> Vec<String> {
        self.lock_live().keys().cloned().collect()
    }

    /// Starts `spec` with `remotes[seat]` for its remote seats, holding `slot` until it
    /// ends.
    pub fn start(self: &Arc<Self>, spec: MatchSpec, remotes: Vec<Option<Remote>>, slot: Slot) {
        let live = Arc::new(Live {
            step: AtomicU32::new(0),
            view: watch::Sender::new(None),
        });
        self.lock_live().insert(spec.id.clone(), live.clone());
        self.metrics
            .inc("matches_started_total", label("source", spec.source));
        self.metrics.gauge_add("matches_running", String::new(), 1);
        let arena = self.clone();
        let spec = Arc::new(spec);
        let http = spec.seats.iter().any(|s| matches!(s, Seat::Http(_)));
        if remotes.iter().all(Option::is_none) && !http {
            let handle = tokio::runtime::Handle::current();
            tokio::task::spawn_blocking(move || {
                handle.block_on(arena.run(spec, remotes, live, slot))
            });
        } else {
            tokio::spawn(arena.run(spec, remotes, live, slot));
        }
    }

    /// Creates a match of hosted agents and remote seats (names checked by the caller).
    /// With no remote seat it starts at once (`running`); otherwise it waits (`waiting`)
    /// for its remote players, handed to the listener ([`Listener::waiting`]) with one
    /// join token per remote seat. The caller should not cancel it halfway (the row would
    /// be written and the match never wait): [`crate::http::matches`] runs it in a task.
    pub async fn create(self: &Arc<Self>, m: NewMatch) -> Result<Created, CreateError> {
        if let Some(why) = self.refusal() {
            return Err(CreateError::Unwritten(why));
        }
        let mut id = new_match_id();
        while self.db.has_match(&id).await.map_err(CreateError::Db)? {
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
            owner: Some(m.owner),
        };
        if remote {
            let record = spec.record("waiting", None);
            self.db
                .upsert_match(record.clone())
                .await
                .map_err(CreateError::Db)?;
            let tokens: Vec<(usize, String)> = spec
                .seats
                .iter()
                .enumerate()
                .filter(|(_, s)| **s == Seat::Remote)
                .map(|(seat, _)| (seat, new_join_token()))
                .collect();
            self.listener.waiting(Waiting {
                spec,
                tokens: tokens.clone(),
                quota: m.quota,
            });
            Ok(Created { record, tokens })
        } else {
            let slot = self
                .try_reserve()
                .ok_or_else(|| CreateError::Full(self.running()))?
                .with_quota(m.quota);
            let record = spec.record("running", Some(db::now_ms()));
            self.db
                .upsert_match(record.clone())
                .await
                .map_err(CreateError::Db)?;
            let n = spec.seats.len();
            self.start(spec, (0..n).map(|_| None).collect(), slot);
            Ok(Created {
                record,
                tokens: Vec::new(),
            })
        }
    }

    /// Drains the arena: no match starts from now on; the running ones may finish for
    /// `grace`, then those still running stop and are recorded `aborted` (waiting at most
    /// a few seconds more for their records).
    pub async fn drain(&self, grace: Duration) -> Drained {
        self.draining.store(true, Ordering::Release);
        let at_start = self.running();
        let until = Instant::now() + grace;
        while self.running() > 0 && Instant::now() < until {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        if self.running() > 0 {
            self.stop.send_replace(true);
            let until = Instant::now() + Duration::from_secs(5);
            while self.running() > 0 && Instant::now() < until {
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
        }
        let aborted = self.cut_short.load(Ordering::Acquire);
        Drained {
            finished: at_start.saturating_sub(aborted),
            aborted,
        }
    }

    /// Resolves when the drain's grace is over (never, unless the server drains).
    fn stopped(&self) -> impl std::future::Future<Output = ()> + 'static {
        let mut stop = self.stop.subscribe();
        async move {
            if stop.wait_for(|s| *s).await.is_err() {
                std::future::pending::<()>().await;
            }
        }
    }

    /// A match from its start to its stored end.
    async fn run(
        self: Arc<Self>,
        spec: Arc<MatchSpec>,
        remotes: Vec<Option<Remote>>,
        live: Arc<Live>,
        mut slot: Slot,
    ) {
        let id = &spec.id;
        let row_refused = match self
            .db
            .upsert_match(spec.record("running", Some(db::now_ms())))
            .await
        {
            Ok(()) => None,
            Err(e) => {
                error_throttled!(RECORD_FAILED, match_id = %id, "cannot record the match: {e:#}");
                Some(format!("{e:#}"))
            }
        };
        let played = play(&self, &spec, remotes, &live).await;
        slot.release_quota();
        self.metrics.gauge_add("matches_running", String::new(), -1);
        let stored = match played {
            Ok((finished, seats)) => self.finished(&spec, finished, &seats, row_refused).await,
            Err((e, seats)) => {
                self.aborted(id, &e, seats).await;
                true
            }
        };
        // Spectators see the end once the result is stored (or kept).
        self.lock_live().remove(id);
        drop(live);
        drop(slot);
        // A kept result's listener hears of the end when it is written.
        if stored {
            self.listener.ended(&spec);
        }
    }

    /// Stores a finished match (with what the listener stores with it) and then tells its
    /// players, so that they can ask for the replay when they hear of the end. A result the
    /// database refuses, one whose match row it refused at the start (`row_refused`, the
    /// error), or one that would overtake results waiting to be written, is kept and
    /// retried; whether it was stored now.
    async fn finished(
        self: &Arc<Self>,
        spec: &Arc<MatchSpec>,
        finished: Finished,
        seats: &Seats,
        row_refused: Option<String>,
    ) -> bool {
        self.metrics
            .inc("matches_finished_total", label("result", &finished.result));
        let rewards = finished.rewards.clone();
        let kept = Kept {
            spec: spec.clone(),
            finished,
        };
        let stored = if row_refused.is_some() {
            self.keep(kept, row_refused);
            false
        } else if self.unwritten.is_empty() {
            match self.write_result(kept.clone()).await {
                Ok(()) => true,
                Err(e) => {
                    self.keep(kept, Some(format!("{e:#}")));
                    false
                }
            }
        } else {
            self.keep(kept, None);
            false
        };
        for (seat, r) in seats.iter().enumerate() {
            if let Some(r) = r.as_ref().filter(|r| r.connected) {
                let _ = r.events.send(Event::End {
                    reward: rewards[seat],
                    seat,
                });
            }
        }
        stored
    }

    /// Writes a finished match's result with the rating change the listener gives it, in
    /// one transaction.
    async fn write_result(&self, kept: Kept) -> anyhow::Result<()> {
        let rated = self.listener.rated(&kept.spec, &kept.finished);
        self.db
            .finish_match(&kept.spec.id, kept.finished, rated)
            .await
    }

    /// Keeps a result the database refused (with `error`, if it was tried) and starts the
    /// task that retries, unless one runs.
    fn keep(self: &Arc<Self>, kept: Kept, error: Option<String>) {
        let id = kept.spec.id.clone();
        if let Some(e) = &error {
            self.metrics
                .inc("result_write_failures_total", String::new());
            error_throttled!(STORE_FAILED, match_id = %id,
                "cannot store the result (kept in memory, retried): {e}");
        }
        self.metrics
            .gauge_add("match_results_unwritten", String::new(), 1);
        if self.unwritten.keep(id, kept, error) {
            tokio::spawn(self.clone().retry_unwritten());
        }
    }

    /// Tries the kept results with back-off until none is left.
    async fn retry_unwritten(self: Arc<Self>) {
        let mut backoff = Backoff::new(RETRY_FIRST, RETRY_MAX);
        let mut written = 0;
        loop {
            tokio::time::sleep(backoff.next_wait()).await;
            let (n, _) = self.write_kept().await;
            if n > 0 {
                written += n;
                backoff.reset();
            }
            if self.unwritten.stop_if_empty() {
                tracing::info!("{written} kept match results written");
                return;
            }
        }
    }

    /// Writes the kept results, oldest first, until one fails: how many it wrote, and the
    /// error that stopped it.
    async fn write_kept(&self) -> (usize, Option<String>) {
        let _writing = self.writing.lock().await;
        let mut written = 0;
        while let Some((id, kept)) = self.unwritten.front() {
            let spec = kept.spec.clone();
            // Its first row may have been refused too: the result needs one to land in.
            let row = spec.record("running", Some(spec.created_at_ms));
            let r = match self.db.ensure_match(row).await {
                Ok(()) => self.write_result(kept).await,
                Err(e) => Err(e),
            };
            match r {
                Ok(()) => {
                    self.unwritten.written(&id);
                    self.metrics
                        .gauge_add("match_results_unwritten", String::new(), -1);
                    self.listener.ended(&spec);
                    written += 1;
                }
                Err(e) => {
                    let e = format!("{e:#}");
                    self.metrics
                        .inc("result_write_failures_total", String::new());
                    error_throttled!(STORE_FAILED, match_id = %id, waiting = self.unwritten.len(),
                        "cannot store the result (kept in memory, retried): {e}");
                    self.unwritten.failed(e.clone());
                    return (written, Some(e));
                }
            }
        }
        (written, None)
    }

    /// At shutdown: a last try of the kept results; how many are still unwritten (those
    /// are lost, and logged).
    pub async fn write_unwritten_now(&self) -> usize {
        if self.unwritten.is_empty() {
            return 0;
        }
        let (written, error) = self.write_kept().await;
        let left = self.unwritten.len();
        if left > 0 {
            tracing::error!(
                written,
                "{left} match results could not be written and are lost: {}",
                error.unwrap_or_default()
            );
        } else {
            tracing::info!("{written} kept match results written at shutdown");
        }
        left
    }

    /// Records a match that could not be played and tells its players it ended.
    async fn aborted(&self, id: &str, why: &str, seats: Seats) {
        error_throttled!(ABORTED, match_id = %id, "match aborted: {why}");
        self.metrics.inc("matches_aborted_total", String::new());
        if let Err(e) = self.db.set_status(id, "aborted").await {
            // Left `running`; the next start marks it aborted.
            error_throttled!(RECORD_FAILED, match_id = %id, "cannot record the match: {e:#}");
        }
        for (seat, r) in seats.into_iter().enumerate() {
            if let Some(r) = r {
                let _ = r.events.send(Event::End { reward: 0, seat });
            }
        }
    }
}

/// Runs `f`, which blocks for a while, telling a multi-threaded runtime so (its other
/// tasks move to other workers); on a single-threaded one (some tests) it just runs.
fn in_place<T>(f: impl FnOnce() -> T) -> T {
    match tokio::runtime::Handle::try_current().map(|h| h.runtime_flavor()) {
        Ok(tokio::runtime::RuntimeFlavor::MultiThread) => tokio::task::block_in_place(f),
        _ => f(),
    }
}

/// A new match id: ten characters of a UUID v4, as the reference's match ids.
pub fn new_match_id() -> String {
    uuid::Uuid::new_v4().to_string()[..10].to_string()
}

/// A turn id: five hex digits, as the reference's, drawn at random and not one of `used`
/// (the match's earlier ids), so that an answer names one turn of its match only. Past
/// half of the ids (a match of over 500,000 steps) only the last one is avoided.
fn new_turn_id(used: &mut HashSet<u32>, prev: &str) -> String {
    const IDS: u32 = 1 << 20;
    if used.len() as u32 >= IDS / 2 {
        used.clear();
    }
    loop {
        let id = rand::random::<u32>() & (IDS - 1);
        let t = format!("{id:05x}");
        if t != prev && used.insert(id) {
            return t;
        }
    }
}

/// Answer counts of one remote seat.
#[derive(Debug, Default, Clone, Serialize)]
struct RemoteStats {
    on_time: u32,
    /// Steps that went without an answer in time (late or none).
    missing: u32,
    /// Answers in time that were not a move (an HTTP seat's failed or malformed answer),
    /// played as Stop.
    failed: u32,
    /// Answers with another step's turn id (late ones, mostly).
    stale: u32,
    /// Further answers for a step already answered (the last one counts).
    repeated: u32,
    mean_reply_ms: f64,
    /// The median and 99th percentile of the on-time answers' times.
    p50_reply_ms: f64,
    p99_reply_ms: f64,
    /// The step at which the player disconnected.
    left_at_step: Option<u32>,
}

struct RemoteSeat {
    events: mpsc::UnboundedSender<Event>,
    connected: bool,
    stats: RemoteStats,
    /// How long each on-time answer took, from the step's start.
    reply_ms: Vec<f64>,
}

impl RemoteSeat {
    fn leave(&mut self, step: u32) {
        if self.connected {
            self.connected = false;
            self.stats.left_at_step = Some(step);
        }
    }
}

/// The remote seats of a match by seat (`None` for a hosted one).
type Seats = Vec<Option<RemoteSeat>>;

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

/// Plays the match to its end: its result, replay and timings, and its remote seats (for
/// telling them the end, also when it could not be played).
async fn play(
    arena: &Arena,
    spec: &MatchSpec,
    remotes: Vec<Option<Remote>>,
    live: &Live,
) -> Result<(Finished, Seats), (String, Seats)> {
    let remotes = seat_http(arena, spec, remotes).await;
    let started = Instant::now();
    let seats: Seats = remotes
        .into_iter()
        .map(|r| {
            r.map(|r| RemoteSeat {
                events: r.events,
                connected: true,
                stats: RemoteStats::default(),
                reply_ms: Vec::new(),
            })
        })
        .collect();
    let mut table = Table::new(arena, spec, live, seats)?;
    let replies = table.announce_start();
    // The drain's grace over, the match stops between two steps (at an await: a match of
    // hosted agents at full speed has none and runs to its end, in moments).
    let outcome = {
        let stopped = arena.stopped();
        tokio::select! {
            outcome = table.play_out(replies) => Some(outcome),
            () = stopped => None,
        }
    };
    let Some(outcome) = outcome else {
        arena.cut_short.fetch_add(1, Ordering::AcqRel);
        let why = "the server stopped before the match ended".to_string();
        return Err((why, table.seats));
    };
    Ok(table.finish(&outcome, started.elapsed()))
}

/// What the seats play in one step: Stop and silence unless they say otherwise.
#[derive(Default)]
struct Plays {
    actions: [Action; MAX_AGENTS],
    /// The words sent with each action, for radio games.
    messages: [Option<Message>; MAX_AGENTS],
}

/// `remotes` with the match's HTTP seats seated, all at once (each waits for its agent
/// server's first answer).
async fn seat_http(
    arena: &Arena,
    spec: &MatchSpec,
    mut remotes: Vec<Option<Remote>>,
) -> Vec<Option<Remote>> {
    let dials = spec
        .seats
        .iter()
        .enumerate()
        .filter_map(|(seat, s)| match s {
            Seat::Http(url) => {
                Some(async move { (seat, arena.dialer.dial(url, seat, &spec.config).await) })
            }
            _ => None,
        });
    for (seat, remote) in futures_util::future::join_all(dials).await {
        if let Some(slot) = remotes.get_mut(seat) {
            *slot = Some(remote);
        }
    }
    remotes
}

/// Where a match's time went, for its timings.
struct Clock {
    /// Per step with remote players: how long their answers took to come (or the deadline).
    waits: Vec<f64>,
    /// Summed over the steps with remote players: time to build and hand over their frames.
    send_ms: f64,
    /// Per seat: time its hosted agent took to act, summed over the steps.
    act_ms: Vec<f64>,
}

/// A match being played: its state, its seats, what they did so far.
struct Table<'a> {
    arena: &'a Arena,
    spec: &'a MatchSpec,
    live: &'a Live,
    /// Seats in the game.
    n: usize,
    state: rules::State,
    replay: Replay,
    seats: Seats,
    hosted: Vec<Option<Box<dyn Agent>>>,
    /// Whether a hosted seat is a planner (`search`), whose moves take milliseconds.
    plans: bool,
    /// Reused for every observation.
    obs: Observation,
    gzip: protocol::Gzip,
    dead_frame: Bytes,
    /// The current step's turn id, and the ids of the match's turns so far.
    turn: String,
    turns: HashSet<u32>,
    clock: Clock,
}

impl<'a> Table<'a> {
    /// The match's game at its first state, with its hosted agents made; the error (with
    /// the seats back) when the spec does not make a game.
    fn new(
        arena: &'a Arena,
        spec: &'a MatchSpec,
        live: &'a Live,
        seats: Seats,
    ) -> Result<Table<'a>, (String, Seats)> {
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
                Seat::Hosted(name) => {
                    match arena.agents.create(name, game_seed(spec.seed, seat + 1)) {
                        Ok(mut a) => {
                            a.reset();
                            Some(a)
                        }
                        Err(e) => return Err((e, seats)),
                    }
                }
                Seat::Remote | Seat::Http(_) => None,
            });
        }
        let state = game.new_initial_state(spec.seed);
        let names: Vec<String> = spec.seats.iter().map(|s| s.name().to_string()).collect();
        let table = Table {
            arena,
            spec,
            live,
            n,
            replay: Replay::new(game.config(), &state, names),
            obs: Observation::empty(state.board.size()),
            state,
            seats,
            hosted,
            plans: spec
                .seats
                .iter()
                .any(|s| matches!(s, Seat::Hosted(n) if crate::hosted::is_planner(n))),
            gzip: protocol::Gzip::default(),
            dead_frame: Bytes::from(protocol::dead_frame()),
            turn: String::new(),
            turns: HashSet::new(),
            clock: Clock {
                waits: Vec::new(),
                send_ms: 0.0,
                act_ms: vec![0.0; n],
            },
        };
        table.publish();
        Ok(table)
    }

    /// Publishes the current state to spectators, if any watch.
    fn publish(&self) {
        if self.live.view.receiver_count() > 0 {
            let json = view::state(&self.state);
            self.live.view.send_replace(Some(Arc::new(json)));
        }
    }

    /// Tells each remote player the match starts; their replies come on the receiver,
    /// which closes when every player is gone.
    fn announce_start(&mut self) -> mpsc::UnboundedReceiver<Reply> {
        let (tx, rx) = mpsc::unbounded_channel::<Reply>();
        for (seat, r) in self.seats.iter_mut().enumerate() {
            if let Some(r) = r {
                let start = Event::Start {
                    match_id: self.spec.id.clone(),
                    seat,
                    replies: tx.clone(),
                };
                if r.events.send(start).is_err() {
                    r.leave(0);
                }
            }
        }
        rx
    }

    /// Plays steps until the game is done; its last outcome.
    async fn play_out(&mut self, mut replies: mpsc::UnboundedReceiver<Reply>) -> Outcome {
        let has_remote = self.seats.iter().any(Option::is_some);
        loop {
            self.turn = new_turn_id(&mut self.turns, &self.turn);
            let sent = Instant::now();
            let paced = (!self.spec.pace.is_zero()).then(|| sent + self.spec.pace);
            let mut plays = Plays::default();
            let pending = self.send_frames(sent);
            if pending != 0 {
                self.clock.send_ms += ms(sent.elapsed());
            }
            if self.plans {
                // Planners think for milliseconds: off the async worker, so that the
                // other tasks on it move to another meanwhile.
                in_place(|| self.hosted_actions(&mut plays));
            } else {
                self.hosted_actions(&mut plays);
            }
            if pending != 0 {
                self.await_replies(&mut replies, pending, sent, &mut plays)
                    .await;
            } else if has_remote && self.state.step_count % 16 == 15 {
                // Nothing awaited this step (every remote seat dead or gone): let others run.
                tokio::task::yield_now().await;
            }
            let radio = self.spec.config.rules.game_type.has_radio();
            if radio {
                self.state.send(&plays.messages);
            }
            let outcome = self.state.step(&plays.actions);
            let messages = radio.then_some(&plays.messages[..self.n]);
            self.replay.push(&plays.actions[..self.n], messages);
            self.live
                .step
                .store(self.state.step_count, Ordering::Relaxed);
            self.publish();
            if let Some(until) = paced.filter(|_| !outcome.done) {
                tokio::time::sleep_until(until.into()).await;
            }
            if outcome.done {
                self.replay.finish(&outcome);
                return outcome;
            }
        }
    }

    /// Sends each connected remote seat its frame of this step (begun at `sent`; an HTTP
    /// seat its observation, while its agent lives); the living seats that were sent one,
    /// whose answers are awaited (bit `seat`).
    fn send_frames(&mut self, sent: Instant) -> u8 {
        let mut pending = 0u8;
        for (seat, r) in self.seats.iter_mut().enumerate() {
            let Some(r) = r.as_mut().filter(|r| r.connected) else {
                continue;
            };
            let alive = self.state.agents[seat].alive;
            let http = matches!(self.spec.seats[seat], Seat::Http(_));
            if http && !alive {
                continue;
            }
            let event = if http {
                self.state.observe_into(seat, &mut self.obs);
                Event::Observation {
                    turn_id: self.turn.clone(),
                    json: self.obs.to_json(),
                    deadline: sent + self.spec.deadline,
                }
            } else if alive {
                self.state.observe_into(seat, &mut self.obs);
                Event::Frame(Bytes::from(self.gzip.obs_frame(&self.obs, &self.turn)))
            } else {
                Event::Frame(self.dead_frame.clone())
            };
            if r.events.send(event).is_err() {
                r.leave(self.state.step_count);
            } else if alive {
                pending |= 1 << seat;
            }
        }
        pending
    }

    /// The living hosted seats' actions (and words) of this step.
    fn hosted_actions(&mut self, plays: &mut Plays) {
        for (seat, agent) in self.hosted.iter_mut().enumerate() {
            if let Some(agent) = agent {
                if self.state.agents[seat].alive {
                    let t = Instant::now();
                    self.state.observe_into(seat, &mut self.obs);
                    let play = agent.play(&self.obs);
                    plays.actions[seat] = play.action;
                    plays.messages[seat] = play.message;
                    self.clock.act_ms[seat] += ms(t.elapsed());
                }
            }
        }
    }

    /// Takes the remote seats' answers to this step's frames (sent at `sent`) until each
    /// `pending` seat answered or the deadline passed; counts those that did not answer.
    async fn await_replies(
        &mut self,
        replies: &mut mpsc::UnboundedReceiver<Reply>,
        mut pending: u8,
        sent: Instant,
        plays: &mut Plays,
    ) {
        let deadline = tokio::time::sleep_until((sent + self.spec.deadline).into());
        tokio::pin!(deadline);
        while pending != 0 {
            tokio::select! {
                biased;
                reply = replies.recv() => match reply {
                    Some(reply) => self.take_reply(reply, &mut pending, sent, plays),
                    None => break,
                },
                _ = &mut deadline => break,
            }
        }
        for (seat, r) in self.seats.iter_mut().enumerate() {
            if pending & (1 << seat) != 0 {
                if let Some(r) = r {
                    r.stats.missing += 1;
                }
                self.arena
                    .metrics
                    .inc("remote_actions_total", label("outcome", "missing"));
            }
        }
        let waited = sent.elapsed();
        self.clock.waits.push(ms(waited));
        self.arena
            .metrics
            .observe("match_step_wait_seconds", String::new(), waited);
    }

    /// One remote answer: an action of this turn counts (the last one, if repeated); a
    /// stale one is counted and dropped; a player that left plays Stop from now on.
    fn take_reply(&mut self, reply: Reply, pending: &mut u8, sent: Instant, plays: &mut Plays) {
        match reply {
            Reply::Act {
                seat,
                turn_id,
                play,
            } => {
                let Some(r) = self.seats.get_mut(seat).and_then(Option::as_mut) else {
                    return;
                };
                if turn_id != self.turn || !self.state.agents[seat].alive {
                    r.stats.stale += 1;
                    self.arena
                        .metrics
                        .inc("remote_actions_total", label("outcome", "stale"));
                    return;
                }
                plays.actions[seat] = play.action;
                plays.messages[seat] = play.message;
                if *pending & (1 << seat) != 0 {
                    *pending &= !(1 << seat);
                    r.stats.on_time += 1;
                    r.reply_ms.push(ms(sent.elapsed()));
                } else {
                    r.stats.repeated += 1;
                }
            }
            Reply::Failed { seat, turn_id } => {
                let Some(r) = self.seats.get_mut(seat).and_then(Option::as_mut) else {
                    return;
                };
                if turn_id == self.turn && *pending & (1 << seat) != 0 {
                    *pending &= !(1 << seat);
                    r.stats.failed += 1;
                    plays.actions[seat] = Action::Stop;
                    plays.messages[seat] = None;
                    self.arena
                        .metrics
                        .inc("remote_actions_total", label("outcome", "failed"));
                }
            }
            Reply::Left { seat } => {
                if let Some(r) = self.seats.get_mut(seat).and_then(Option::as_mut) {
                    r.leave(self.state.step_count);
                    plays.actions[seat] = Action::Stop;
                    plays.messages[seat] = None;
                }
                *pending &= !(1u8 << seat.min(7));
            }
        }
    }

    /// The finished match as the database stores it (taking `wall`), and its remote seats.
    fn finish(mut self, outcome: &Outcome, wall: Duration) -> (Finished, Seats) {
        let timings = self.timings(wall);
        let replay_json = serde_json::to_string(&self.replay).expect("a replay serializes");
        let finished = Finished {
            result: outcome.info.result.name().to_string(),
            winners: outcome.info.winners.to_vec(),
            rewards: outcome.rewards().to_vec(),
            steps: self.state.step_count,
            finished_at_ms: db::now_ms(),
            timings,
            replay_json,
        };
        (finished, self.seats)
    }

    /// The match's timings: wall time, step rate, the waits for remote players, and per
    /// seat its answer counts (remote) or its mean time to act (hosted).
    fn timings(&mut self, wall: Duration) -> serde_json::Value {
        let steps = self.state.step_count;
        let waits = &self.clock.waits;
        let mut sorted = waits.clone();
        sorted.sort_by(f64::total_cmp);
        let mean_wait = if waits.is_empty() {
            0.0
        } else {
            waits.iter().sum::<f64>() / waits.len() as f64
        };
        let seat_timings: Vec<serde_json::Value> = (0..self.n)
            .map(
                |seat| match (&self.spec.seats[seat], &mut self.seats[seat]) {
                    (s @ (Seat::Remote | Seat::Http(_)), Some(r)) => {
                        let answered = r.stats.on_time.max(1) as f64;
                        r.stats.mean_reply_ms = round3(r.reply_ms.iter().sum::<f64>() / answered);
                        r.reply_ms.sort_by(f64::total_cmp);
                        r.stats.p50_reply_ms = round3(percentile(&r.reply_ms, 0.5));
                        r.stats.p99_reply_ms = round3(percentile(&r.reply_ms, 0.99));
                        let mut v = serde_json::to_value(&r.stats).expect("plain fields");
                        v["seat"] = json!(seat);
                        if let Seat::Http(url) = s {
                            v["kind"] = json!("http");
                            v["url"] = json!(url);
                        } else {
                            v["kind"] = json!("remote");
                        }
                        v
                    }
                    (s, _) => json!({
                        "seat": seat,
                        "kind": "hosted",
                        "agent": s.name(),
                        "mean_act_ms": round3(self.clock.act_ms[seat] / steps.max(1) as f64),
                    }),
                },
            )
            .collect();
        json!({
            "wall_ms": round3(ms(wall)),
            "steps_per_s": round3(steps as f64 / wall.as_secs_f64().max(1e-9)),
            "deadline_ms": self.spec.deadline.as_millis() as u64,
            "remote_wait_ms": {
                "steps": waits.len(),
                "frames_mean": round3(self.clock.send_ms / waits.len().max(1) as f64),
                "mean": round3(mean_wait),
                "p50": round3(percentile(&sorted, 0.5)),
                "p99": round3(percentile(&sorted, 0.99)),
                "max": round3(sorted.last().copied().unwrap_or(0.0)),
            },
            "seats": seat_timings,
        })
    }
}

/// A match asked for over HTTP.
#[derive(Debug)]
pub struct NewMatch {
    pub config: Config,
    pub seats: Vec<Seat>,
    pub seed: u64,
    pub deadline: Duration,
    /// The least time per step (see [`MatchSpec::pace`]).
    pub pace: Duration,
    /// Who asks for it.
    pub owner: Client,
    /// Its place in the owner's quota (waiting or running matches), held while it waits
    /// or runs.
    pub quota: Option<Hold>,
}

/// A match made over HTTP waiting for its remote players (see [`Listener::waiting`]).
#[derive(Debug)]
pub struct Waiting {
    pub spec: MatchSpec,
    /// Per remote seat, the token that joins it (room `match:<id>:<token>`).
    pub tokens: Vec<(usize, String)>,
    /// Its place in the owner's quota of waiting matches.
    pub quota: Option<Hold>,
}

/// A match made with [`Arena::create`].
#[derive(Debug)]
pub struct Created {
    pub record: MatchRecord,
    /// Per remote seat, its join token: told only to the match's maker.
    pub tokens: Vec<(usize, String)>,
}

/// A join token: 128 random bits in hex.
fn new_join_token() -> String {
    crate::access::keys::hex(&rand::random::<[u8; 16]>())
}

/// Why a match could not be created.
#[derive(Debug, thiserror::Error)]
pub enum CreateError {
    #[error("full: {0} matches are running (max_matches)")]
    Full(usize),
    #[error("database: {0:#}")]
    Db(anyhow::Error),
    /// Results wait to be written (see [`Arena::refusal`]).
    #[error("{0}")]
    Unwritten(String),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn turn_ids_are_five_hex_digits_and_none_repeats_within_a_match() {
        // 20,000 turns of one match: random 20-bit ids would repeat within about 1,300
        // (the birthday bound), and a client's answer would then name two turns.
        let mut used = HashSet::new();
        let mut prev = String::new();
        let mut seen = HashSet::new();
        for _ in 0..20_000 {
            let t = new_turn_id(&mut used, &prev);
            assert!(
                t.len() == 5 && t.bytes().all(|b| b.is_ascii_hexdigit()),
                "{t}"
            );
            assert!(seen.insert(t.clone()), "{t} repeated");
            prev = t;
        }
    }
}
