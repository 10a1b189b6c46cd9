//! The server's storage: matches, replays, the ladder's entrants and results, API keys,
//! and what replicas share. One interface ([`Db`]) with two backends chosen by
//! `--database URL`:
//!
//! - [`sqlite`] (`sqlite://PATH`, the default `sqlite://DATA_DIR/pommer.db`): one file, one
//!   server process, nothing to install.
//! - [`postgres`] (`postgres://USER@HOST/DB`): one database shared by several server
//!   processes (replicas) behind a load balancer; see `docs/deploy.md`.
//!
//! Each backend keeps its own versioned migrations, applied at start; a database with a
//! newer schema than the server's is refused. All SQL of the server lives in the two
//! backends; the rest of the server sees the records of this module.

pub mod postgres;
pub mod sqlite;
#[cfg(test)]
mod suite;

use serde::Serialize;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Where the database is (`--database`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Location {
    /// A SQLite file.
    Sqlite(PathBuf),
    /// A PostgreSQL connection string (`postgres://...` or `host=... dbname=...`).
    Postgres(String),
}

impl std::str::FromStr for Location {
    type Err = String;

    fn from_str(s: &str) -> Result<Location, String> {
        if let Some(path) = s.strip_prefix("sqlite://") {
            if path.is_empty() {
                return Err("sqlite://PATH: the path is empty".into());
            }
            Ok(Location::Sqlite(PathBuf::from(path)))
        } else if s.starts_with("postgres://") || s.starts_with("postgresql://") {
            Ok(Location::Postgres(s.to_string()))
        } else {
            Err(format!(
                "'{}': expected sqlite://PATH or postgres://USER@HOST/DB",
                s.chars().take(80).collect::<String>()
            ))
        }
    }
}

impl std::fmt::Display for Location {
    /// The location without a password, for logs.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Location::Sqlite(p) => write!(f, "sqlite://{}", p.display()),
            Location::Postgres(url) => {
                // postgres://USER:PASSWORD@HOST/DB: keep everything but the password.
                let shown = match (url.find("://"), url.rfind('@')) {
                    (Some(s), Some(at)) if at > s => {
                        let user = &url[s + 3..at];
                        match user.split_once(':') {
                            Some((u, _)) => format!("{}{u}:***{}", &url[..s + 3], &url[at..]),
                            None => url.clone(),
                        }
                    }
                    _ => url.clone(),
                };
                f.write_str(&shown)
            }
        }
    }
}

/// One match as the database holds it and `GET /matches` shows it.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct MatchRecord {
    pub id: String,
    /// The env id, e.g. `PommeTeamCompetition-v0`.
    pub env: String,
    pub seed: u64,
    /// Per seat: the hosted agent's name, or `remote` for a WebSocket player.
    pub seats: Vec<String>,
    /// How it was made: `public`, `room`, `vs`, `team` (WebSocket rooms), `api` or
    /// `ladder`.
    pub source: String,
    pub room: Option<String>,
    /// `waiting` (for remote players), `running`, `finished`, `expired` (never filled) or
    /// `aborted` (its server stopped while it ran).
    pub status: String,
    /// `Win` or `Tie` once finished.
    pub result: Option<String>,
    pub winners: Option<Vec<u8>>,
    pub rewards: Option<Vec<i8>>,
    pub steps: Option<u32>,
    pub deadline_ms: u64,
    pub created_at_ms: i64,
    pub started_at_ms: Option<i64>,
    pub finished_at_ms: Option<i64>,
    /// Wall time, step rate, per-step waits for remote players, per-seat answer counts.
    pub timings: Option<Value>,
    /// Who made it (a match made over HTTP): `key:NAME` or `ip:ADDR` as stored, shown by
    /// name only (see [`display_owner`]).
    #[serde(serialize_with = "owner_name")]
    pub owner: Option<String>,
}

/// A stored owner (`key:NAME`, `ip:ADDR`, `admin`; see [`crate::access::Client::owner`])
/// as answers show it: a key's name, `anonymous` (never the address) or `admin`.
pub fn display_owner(owner: &str) -> &str {
    match owner.split_once(':') {
        Some(("key", name)) => name,
        Some(("ip", _)) => "anonymous",
        _ => owner,
    }
}

/// Serializes a stored owner by its name only ([`display_owner`]).
pub fn owner_name<S: serde::Serializer>(owner: &Option<String>, s: S) -> Result<S::Ok, S::Error> {
    match owner {
        Some(o) => s.serialize_some(display_owner(o)),
        None => s.serialize_none(),
    }
}

/// How a match ended, for [`Db::finish_match`].
#[derive(Debug, Clone)]
pub struct Finished {
    pub result: String,
    pub winners: Vec<u8>,
    pub rewards: Vec<i8>,
    pub steps: u32,
    pub finished_at_ms: i64,
    pub timings: Value,
    /// The `rules::replay::Replay` as JSON.
    pub replay_json: String,
}

/// A rating and its uncertainty, as an entrant's row keeps them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Standing {
    pub rating: f64,
    pub uncertainty: f64,
}

/// A ladder match's rating change, written with its result ([`Db::finish_match`]): the
/// backend reads both entrants' standings inside the transaction (locking their rows) and
/// writes what `rate` makes of them, so that matches finishing at once on any replica each
/// start from the latest ratings.
#[derive(Debug, Clone)]
pub struct Rated {
    /// Side 0's entrant (seats 0 and 2) and side 1's (seats 1 and 3).
    pub sides: [String; 2],
    /// Side 0's score: 1 (won), 0 (lost) or 0.5 (tie).
    pub score0: f64,
    /// The standings after the match from those before and side 0's score.
    pub rate: fn([Standing; 2], f64) -> [Standing; 2],
}

impl Rated {
    /// Side `side`'s score.
    pub fn score(&self, side: usize) -> f64 {
        if side == 0 {
            self.score0
        } else {
            1.0 - self.score0
        }
    }

    /// Side `side`'s (wins, losses, ties) added by this match.
    pub fn counts(&self, side: usize) -> (i64, i64, i64) {
        match outcome_name(self.score(side)) {
            "win" => (1, 0, 0),
            "loss" => (0, 1, 0),
            _ => (0, 0, 1),
        }
    }
}

/// A hosted agent's entrant.
pub const HOSTED: &str = "hosted";
/// An entrant that plays over WebSocket with its token.
pub const REMOTE: &str = "remote";
/// An entrant played by agent servers this server calls (see [`crate::http_seat`]).
pub const HTTP: &str = "http";

/// One ladder entrant as `GET /ladder` lists it.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Entrant {
    pub name: String,
    /// `hosted`, `remote` or `http`.
    pub kind: String,
    /// The hosted agent it plays (`None` for a remote entrant); for an `http` entrant, the
    /// URLs of its two seats' agent servers, space-separated.
    pub agent: Option<String>,
    pub version: Option<String>,
    pub rating: f64,
    pub uncertainty: f64,
    /// The conservative score, `rating - 3 uncertainty`.
    pub score: f64,
    pub games: u32,
    pub wins: u32,
    pub losses: u32,
    pub ties: u32,
    pub created_at_ms: i64,
    /// Who registered it (a remote entrant), shown by name only.
    #[serde(serialize_with = "owner_name")]
    pub owner: Option<String>,
}

impl Entrant {
    /// Its standing.
    pub fn standing(&self) -> Standing {
        Standing {
            rating: self.rating,
            uncertainty: self.uncertainty,
        }
    }
}

/// A new hosted entrant: its name, agent and version.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NewHosted {
    pub name: String,
    pub agent: String,
    pub version: String,
}

/// What kind of entrant a new row is, with its token's hash or what plays it.
#[derive(Debug, Clone, Copy)]
pub struct NewEntrant<'a> {
    pub kind: &'static str,
    pub token_hash: Option<&'a str>,
    pub agent: Option<&'a str>,
}

/// What [`Db::add_remote`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Added {
    Added,
    /// The name is taken.
    Taken,
    /// The owner has its limit of entrants.
    OverLimit,
}

/// One ladder match of one entrant.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Played {
    pub match_id: String,
    /// 0: seats 0 and 2; 1: seats 1 and 3.
    pub side: u8,
    pub opponent: String,
    /// `win`, `loss` or `tie`.
    pub outcome: String,
    pub rating_before: f64,
    pub uncertainty_before: f64,
    pub rating_after: f64,
    pub uncertainty_after: f64,
    pub steps: Option<u32>,
    pub finished_at_ms: i64,
    /// `GET` this for the replay.
    pub replay: String,
}

/// One recent ladder match, for the leaderboard.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct RecentMatch {
    pub match_id: String,
    /// The entrants of side 0 and side 1.
    pub sides: [String; 2],
    /// `side0`, `side1` or `tie`.
    pub result: String,
    pub steps: Option<u32>,
    pub finished_at_ms: i64,
}

/// `win`, `loss` or `tie` for a side's score.
pub fn outcome_name(score: f64) -> &'static str {
    if score == 1.0 {
        "win"
    } else if score == 0.0 {
        "loss"
    } else {
        "tie"
    }
}

/// A recent match's result from side 0's score: `side0`, `side1` or `tie`.
pub fn recent_result(score0: f64) -> &'static str {
    match outcome_name(score0) {
        "win" => "side0",
        "loss" => "side1",
        _ => "tie",
    }
}

/// The leaderboard, read in one transaction.
#[derive(Debug, Clone, PartialEq)]
pub struct Leaderboard {
    /// Best conservative score first.
    pub entrants: Vec<Entrant>,
    /// Most recent first.
    pub recent: Vec<RecentMatch>,
    /// Ladder matches recorded.
    pub matches: u64,
}

/// One ladder result row, for the consistency check.
#[derive(Debug, Clone, PartialEq)]
pub struct ResultRow {
    pub match_id: String,
    pub entrant: String,
    pub side: u8,
    pub opponent: String,
    pub score: f64,
    pub before: Standing,
    pub after: Standing,
}

/// Everything the ladder's consistency check reads, from one snapshot of the database.
#[derive(Debug, Clone, PartialEq)]
pub struct LadderSnapshot {
    pub entrants: Vec<Entrant>,
    /// Every result, in the order they were written.
    pub results: Vec<ResultRow>,
    /// Every match of source `ladder` with its status.
    pub ladder_matches: Vec<(String, String)>,
}

/// An API key as listings show it (never the key itself, nor its hash).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, utoipa::ToSchema)]
pub struct KeyInfo {
    pub name: String,
    pub origin: String,
    pub created_at_ms: i64,
    pub revoked_at_ms: Option<i64>,
    /// What it may do besides playing (see [`crate::access::keys::PERMISSIONS`]).
    pub permissions: Vec<String>,
}

/// Permissions as stored, comma-separated, as a list.
fn permission_list(stored: &str) -> Vec<String> {
    stored
        .split(',')
        .filter(|p| !p.is_empty())
        .map(str::to_string)
        .collect()
}

/// A policy as the database keeps it for every replica: its name (`NAME` of `ppo:NAME`),
/// version and ONNX bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StoredPolicy {
    pub name: String,
    pub version: String,
    pub onnx: Vec<u8>,
}

/// How long a replica may go without its heartbeat before the others take it for dead:
/// its waiting and running matches are marked `expired` and `aborted`, and what it held
/// (ladder bookings, quota places, `/act` sessions) is freed.
pub const REPLICA_TIMEOUT_MS: i64 = 15_000;
/// How often each replica writes its heartbeat.
pub const HEARTBEAT_MS: u64 = 3_000;

/// Milliseconds since the Unix epoch.
pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0)
}

/// The database of one server process: a backend and the name of the replica it is.
#[derive(Clone)]
pub struct Db {
    backend: Backend,
    replica: Arc<str>,
    /// Nanoseconds spent in database calls, summed over calls in flight at once.
    busy_ns: Arc<std::sync::atomic::AtomicU64>,
}

#[derive(Clone)]
enum Backend {
    Sqlite(sqlite::Sqlite),
    Postgres(postgres::Postgres),
}

/// Calls the method of whichever backend `db` has (both have the same methods), adding
/// the time the call took to [`Db::busy`].
macro_rules! each {
    ($db:expr, $b:ident => $call:expr) => {{
        let started = std::time::Instant::now();
        let out = match &$db.backend {
            Backend::Sqlite($b) => $call,
            Backend::Postgres($b) => $call,
        };
        $db.busy_ns.fetch_add(
            started.elapsed().as_nanos() as u64,
            std::sync::atomic::Ordering::Relaxed,
        );
        out
    }};
}

impl Db {
    /// Opens (creating with its schema) the database at `at` for the server process
    /// `replica`. What this replica left waiting or running when it last stopped is marked
    /// `expired` or `aborted` (with SQLite, all of it: one process owns the file), and
    /// what it held is freed.
    pub async fn open(at: &Location, replica: &str) -> anyhow::Result<Db> {
        let db = Db::open_beside_server(at).await?;
        let db = Db {
            replica: replica.into(),
            ..db
        };
        db.reap(true).await?;
        Ok(db)
    }

    /// Opens the database at `at` for a tool beside servers that may be running on it
    /// (`server keys`, `server backup`, the ladder's check): it changes nothing of theirs.
    pub async fn open_beside_server(at: &Location) -> anyhow::Result<Db> {
        let backend = match at {
            Location::Sqlite(path) => {
                if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                    std::fs::create_dir_all(dir)?;
                }
                Backend::Sqlite(sqlite::Sqlite::open(path).await?)
            }
            Location::Postgres(url) => Backend::Postgres(postgres::Postgres::open(url).await?),
        };
        Ok(Db {
            backend,
            replica: "tool".into(),
            busy_ns: Arc::default(),
        })
    }

    /// The time spent in database calls so far (calls in flight at once each count).
    pub fn busy(&self) -> std::time::Duration {
        std::time::Duration::from_nanos(self.busy_ns.load(std::sync::atomic::Ordering::Relaxed))
    }

    /// Whether several server processes may share this database (PostgreSQL): then
    /// `/act` sessions are claimed in it, and policies uploaded to one replica reach all.
    pub fn replicated(&self) -> bool {
        matches!(self.backend, Backend::Postgres(_))
    }

    /// This server process's replica name (`--replica`).
    pub fn replica(&self) -> &str {
        &self.replica
    }

    /// Writes this replica's heartbeat, then frees what replicas that stopped beating
    /// left (`own`: also what this replica's previous run left, at start).
    pub async fn reap(&self, own: bool) -> anyhow::Result<()> {
        let me = self.replica.clone();
        each!(self, b => b.reap(&me, own, now_ms()).await)
    }

    /// Closes the database (calls made afterwards fail); this replica's heartbeat is
    /// dropped, so the others take it for gone at once.
    pub async fn close(&self) -> anyhow::Result<()> {
        let me = self.replica.clone();
        each!(self, b => b.close(&me).await)
    }

    /// Writes a new match (run by this replica), or updates its status, seats and start
    /// time when it exists (a waiting match that starts).
    pub async fn upsert_match(&self, m: MatchRecord) -> anyhow::Result<()> {
        let me = self.replica.clone();
        each!(self, b => b.upsert_match(m, &me).await)
    }

    /// Writes match `m` unless a row with its id exists (a result kept while the database
    /// refused writes may belong to a match whose first row was refused too).
    pub async fn ensure_match(&self, m: MatchRecord) -> anyhow::Result<()> {
        let me = self.replica.clone();
        each!(self, b => b.ensure_match(m, &me).await)
    }

    /// Records how match `id` ended and stores its replay and, for a ladder match, its
    /// rating changes (freeing its entrants' bookings), in one transaction: all are
    /// written or none.
    pub async fn finish_match(
        &self,
        id: &str,
        f: Finished,
        rated: Option<Rated>,
    ) -> anyhow::Result<()> {
        each!(self, b => b.finish_match(id, f, rated).await)
    }

    /// Sets the status of match `id` (e.g. `aborted`) and frees its ladder bookings.
    pub async fn set_status(&self, id: &str, status: &str) -> anyhow::Result<()> {
        each!(self, b => b.set_status(id, status).await)
    }

    /// Up to `limit` matches after skipping `offset`, most recently created first.
    pub async fn list_matches(
        &self,
        limit: usize,
        offset: usize,
    ) -> anyhow::Result<Vec<MatchRecord>> {
        each!(self, b => b.list_matches(limit, offset).await)
    }

    /// Match `id`, if there is one.
    pub async fn get_match(&self, id: &str) -> anyhow::Result<Option<MatchRecord>> {
        each!(self, b => b.get_match(id).await)
    }

    /// Whether a match `id` exists.
    pub async fn has_match(&self, id: &str) -> anyhow::Result<bool> {
        Ok(self.get_match(id).await?.is_some())
    }

    /// The replay JSON of match `id`, once it has finished.
    pub async fn get_replay(&self, id: &str) -> anyhow::Result<Option<String>> {
        each!(self, b => b.get_replay(id).await)
    }

    /// Deletes the rows of the matches that expired (never filled, never played) and were
    /// created before `before_ms`; how many. Nothing else is deleted: finished and aborted
    /// matches stay, and so does any row a replay or a ladder result refers to.
    pub async fn purge_expired(&self, before_ms: i64) -> anyhow::Result<usize> {
        each!(self, b => b.purge_expired(before_ms).await)
    }

    /// Caps the database at about `bytes` (`--db-max-mb`; `None` lifts the cap): see
    /// [`sqlite::Sqlite::set_max_bytes`]. SQLite only: a PostgreSQL server's size is its
    /// operator's to bound.
    pub async fn set_max_bytes(&self, bytes: Option<u64>) -> anyhow::Result<u64> {
        match &self.backend {
            Backend::Sqlite(b) => b.set_max_bytes(bytes).await,
            Backend::Postgres(_) => anyhow::bail!(
                "--db-max-mb caps a SQLite file; bound a PostgreSQL database on its server"
            ),
        }
    }

    /// Writes a consistent copy of the database to the new file `to`: SQLite only
    /// (PostgreSQL has `pg_dump`).
    pub async fn backup(&self, to: &Path) -> anyhow::Result<()> {
        match &self.backend {
            Backend::Sqlite(b) => b.backup(to).await,
            Backend::Postgres(_) => anyhow::bail!(
                "server backup copies a SQLite file; back up PostgreSQL with pg_dump (docs/deploy.md)"
            ),
        }
    }

    // ---- The ladder.

    /// Every entrant, best conservative score first.
    pub async fn entrants(&self) -> anyhow::Result<Vec<Entrant>> {
        each!(self, b => b.entrants().await)
    }

    /// Entrant `name` and its last `limit` ladder matches, most recent first.
    pub async fn entrant(
        &self,
        name: &str,
        limit: usize,
    ) -> anyhow::Result<Option<(Entrant, Vec<Played>)>> {
        each!(self, b => b.entrant(name, limit).await)
    }

    /// The leaderboard with the last `recent` matches.
    pub async fn leaderboard(&self, recent: usize) -> anyhow::Result<Leaderboard> {
        each!(self, b => b.leaderboard(recent).await)
    }

    /// Adds the hosted entrants of `new` that do not exist yet, at standing `initial`.
    pub async fn ensure_hosted(
        &self,
        new: Vec<NewHosted>,
        initial: Standing,
    ) -> anyhow::Result<()> {
        each!(self, b => b.ensure_hosted(new, initial, now_ms()).await)
    }

    /// Adds remote entrant `name` of `owner` at standing `initial` with the hash of its
    /// token, unless the name is taken or `owner` already has `limit` entrants (counted
    /// on every replica).
    pub async fn add_remote(
        &self,
        name: &str,
        token_hash: &str,
        owner: &str,
        limit: usize,
        initial: Standing,
    ) -> anyhow::Result<Added> {
        let what = NewEntrant {
            kind: REMOTE,
            token_hash: Some(token_hash),
            agent: None,
        };
        each!(self, b => b.add_entrant(name, what, owner, limit, initial, now_ms()).await)
    }

    /// Adds HTTP entrant `name`, played by the agent servers at `urls` (its two seats'
    /// URLs, space-separated, kept as its `agent`), on the same terms as
    /// [`Db::add_remote`].
    pub async fn add_http(
        &self,
        name: &str,
        urls: &str,
        owner: &str,
        limit: usize,
        initial: Standing,
    ) -> anyhow::Result<Added> {
        let what = NewEntrant {
            kind: HTTP,
            token_hash: None,
            agent: Some(urls),
        };
        each!(self, b => b.add_entrant(name, what, owner, limit, initial, now_ms()).await)
    }

    /// The remote entrants' (token hash, name).
    pub async fn token_hashes(&self) -> anyhow::Result<Vec<(String, String)>> {
        each!(self, b => b.token_hashes().await)
    }

    /// Books entrants `names` for ladder match `match_id` on this replica: all of them,
    /// or none when any is booked already (by any replica); whether it did. A booking is
    /// freed when the match's result is written, its status set, or its replica found dead.
    pub async fn book(&self, match_id: &str, names: &[String; 2]) -> anyhow::Result<bool> {
        let me = self.replica.clone();
        each!(self, b => b.book(match_id, names, &me, now_ms()).await)
    }

    /// The entrants booked for a match now, on any replica.
    pub async fn booked(&self) -> anyhow::Result<Vec<String>> {
        each!(self, b => b.booked().await)
    }

    /// The ladder's rows, read in one snapshot, for [`crate::ladder::check`].
    pub async fn ladder_snapshot(&self) -> anyhow::Result<LadderSnapshot> {
        each!(self, b => b.ladder_snapshot().await)
    }

    // ---- What replicas share beyond the rows above (PostgreSQL only: with SQLite one
    // process owns the file, and these are no-ops).

    /// Claims `/act` session `key` (`OWNER\nID`) for this replica: `None` when this
    /// replica holds it now (new, its own, or left by a dead replica), else the live
    /// replica that holds it.
    pub async fn claim_session(&self, key: &str) -> anyhow::Result<Option<String>> {
        let me = self.replica.clone();
        match &self.backend {
            Backend::Sqlite(_) => Ok(None),
            Backend::Postgres(b) => b.claim_session(key, &me, now_ms()).await,
        }
    }

    /// Drops this replica's session claims but those of `live` (the sessions it holds) and
    /// those made in the last [`HEARTBEAT_MS`]: a session being opened now was claimed
    /// before it is alive, maybe after `live` was read.
    pub async fn keep_sessions(&self, live: Vec<String>) -> anyhow::Result<()> {
        let before_ms = now_ms() - HEARTBEAT_MS as i64;
        match &self.backend {
            Backend::Sqlite(_) => Ok(()),
            Backend::Postgres(b) => b.keep_sessions(&self.replica, live, before_ms).await,
        }
    }

    /// Takes one place of quota `resource` for `owner` across all replicas, unless it holds
    /// `limit` already: the place's id, or `None` when full. With SQLite `Some(0)`: the
    /// server's own count is the whole count.
    pub async fn hold(
        &self,
        owner: &str,
        resource: &str,
        limit: usize,
    ) -> anyhow::Result<Option<i64>> {
        match &self.backend {
            Backend::Sqlite(_) => Ok(Some(0)),
            Backend::Postgres(b) => {
                b.hold(owner, resource, limit, &self.replica, now_ms())
                    .await
            }
        }
    }

    /// Moves place `id` to quota `resource` (a waiting match that starts running).
    pub async fn move_hold(&self, id: i64, resource: &str) -> anyhow::Result<()> {
        match &self.backend {
            Backend::Sqlite(_) => Ok(()),
            Backend::Postgres(b) => b.move_hold(id, resource).await,
        }
    }

    /// Gives place `id` back.
    pub async fn release_hold(&self, id: i64) -> anyhow::Result<()> {
        match &self.backend {
            Backend::Sqlite(_) => Ok(()),
            Backend::Postgres(b) => b.release_hold(id).await,
        }
    }

    /// Stores policy `name` at `version` for every replica and tells them (PostgreSQL's
    /// `NOTIFY`); with SQLite nothing (the policies directory is the store).
    pub async fn put_policy(&self, p: StoredPolicy) -> anyhow::Result<()> {
        match &self.backend {
            Backend::Sqlite(_) => Ok(()),
            Backend::Postgres(b) => b.put_policy(p, now_ms()).await,
        }
    }

    /// The stored policies' (name, version).
    pub async fn policy_versions(&self) -> anyhow::Result<Vec<(String, String)>> {
        match &self.backend {
            Backend::Sqlite(_) => Ok(Vec::new()),
            Backend::Postgres(b) => b.policy_versions().await,
        }
    }

    /// Stored policy `name`.
    pub async fn policy(&self, name: &str) -> anyhow::Result<Option<StoredPolicy>> {
        match &self.backend {
            Backend::Sqlite(_) => Ok(None),
            Backend::Postgres(b) => b.policy(name).await,
        }
    }

    /// A channel that yields each time a replica stores a policy (PostgreSQL's `LISTEN`,
    /// reconnecting by itself); `None` with SQLite.
    pub async fn policy_changes(&self) -> anyhow::Result<Option<tokio::sync::mpsc::Receiver<()>>> {
        match &self.backend {
            Backend::Sqlite(_) => Ok(None),
            Backend::Postgres(b) => b.policy_changes().await.map(Some),
        }
    }

    // ---- API keys.

    /// Adds key `name` with hash `key_hash`; `false` if the name is taken.
    pub async fn insert_key(
        &self,
        name: &str,
        key_hash: &str,
        origin: &str,
    ) -> anyhow::Result<bool> {
        each!(self, b => b.insert_key(name, key_hash, origin, now_ms()).await)
    }

    /// Revokes key `name`; `false` if there is no unrevoked key of that name.
    pub async fn revoke_key(&self, name: &str) -> anyhow::Result<bool> {
        each!(self, b => b.revoke_key(name, now_ms()).await)
    }

    /// Every key, by name.
    pub async fn list_keys(&self) -> anyhow::Result<Vec<KeyInfo>> {
        each!(self, b => b.list_keys().await)
    }

    /// The name of the unrevoked key whose hash is `key_hash`.
    pub async fn key_name(&self, key_hash: &str) -> anyhow::Result<Option<String>> {
        each!(self, b => b.key_name(key_hash).await)
    }

    /// Gives unrevoked key `name` exactly `permissions`; `false` if there is no such key.
    pub async fn set_key_permissions(
        &self,
        name: &str,
        permissions: &[String],
    ) -> anyhow::Result<bool> {
        let stored = permissions.join(",");
        each!(self, b => b.set_key_permissions(name, &stored).await)
    }

    /// The permissions of unrevoked key `name` (none for an unknown or revoked key): read
    /// from the table each time, so a change counts at once on every replica.
    pub async fn key_permissions(&self, name: &str) -> anyhow::Result<Vec<String>> {
        let stored = each!(self, b => b.key_permissions(name).await)?;
        Ok(permission_list(&stored))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn locations_parse_and_hide_passwords() {
        assert_eq!(
            "sqlite://./data/pommer.db".parse(),
            Ok(Location::Sqlite("./data/pommer.db".into()))
        );
        let pg: Location = "postgres://u:secret@h:5432/db".parse().unwrap();
        assert_eq!(pg.to_string(), "postgres://u:***@h:5432/db");
        assert!("postgresql://u@h/db".parse::<Location>().is_ok());
        let bad = "mysql://x".parse::<Location>().unwrap_err();
        assert!(bad.contains("sqlite://PATH"), "{bad}");
        assert!("sqlite://".parse::<Location>().is_err());
    }
}
