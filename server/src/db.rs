//! The SQLite database of matches, replays and the ladder (`data_dir/pommer.db`).
//!
//! The schema is created on first start and moved forward by [`MIGRATIONS`], one step per
//! `PRAGMA user_version`. Every query runs on a blocking thread (`spawn_blocking`) behind
//! one connection, never on the async runtime's workers.

use rusqlite::{params, Connection, OptionalExtension};
use serde::Serialize;
use serde_json::Value;
use std::path::Path;
use std::sync::{Arc, Mutex};

/// The schema steps: step `i` takes a database from `user_version` `i` to `i + 1`.
pub const MIGRATIONS: &[&str] = &[
    // 1: matches and their replays.
    "CREATE TABLE matches (
        id            TEXT PRIMARY KEY,
        env           TEXT NOT NULL,
        seed          TEXT NOT NULL,
        seats         TEXT NOT NULL,
        source        TEXT NOT NULL,
        room          TEXT,
        status        TEXT NOT NULL,
        result        TEXT,
        winners       TEXT,
        rewards       TEXT,
        steps         INTEGER,
        deadline_ms   INTEGER NOT NULL,
        created_at_ms INTEGER NOT NULL,
        started_at_ms INTEGER,
        finished_at_ms INTEGER,
        timings       TEXT
    );
    CREATE INDEX matches_by_created ON matches (created_at_ms DESC);
    CREATE TABLE replays (
        match_id TEXT PRIMARY KEY REFERENCES matches (id),
        replay   TEXT NOT NULL
    );",
    // 2: the ladder: entrants with their ratings, and each ladder match's rating changes
    // (written in the transaction that records the match's result; see `crate::ladder`).
    "CREATE TABLE ladder_entrants (
        name          TEXT PRIMARY KEY,
        kind          TEXT NOT NULL,
        agent         TEXT,
        version       TEXT,
        token_hash    TEXT UNIQUE,
        rating        REAL NOT NULL,
        uncertainty   REAL NOT NULL,
        games         INTEGER NOT NULL DEFAULT 0,
        wins          INTEGER NOT NULL DEFAULT 0,
        losses        INTEGER NOT NULL DEFAULT 0,
        ties          INTEGER NOT NULL DEFAULT 0,
        created_at_ms INTEGER NOT NULL
    );
    CREATE TABLE ladder_results (
        match_id           TEXT NOT NULL REFERENCES matches (id),
        entrant            TEXT NOT NULL REFERENCES ladder_entrants (name),
        side               INTEGER NOT NULL,
        opponent           TEXT NOT NULL,
        score              REAL NOT NULL,
        rating_before      REAL NOT NULL,
        uncertainty_before REAL NOT NULL,
        rating_after       REAL NOT NULL,
        uncertainty_after  REAL NOT NULL,
        finished_at_ms     INTEGER NOT NULL,
        PRIMARY KEY (match_id, entrant)
    );
    CREATE INDEX ladder_results_by_entrant ON ladder_results (entrant, finished_at_ms DESC);",
    // 3: API keys (stored hashed, see `crate::access::keys`), and the owner of each match
    // made over HTTP and each remote ladder entrant: `key:NAME` or `ip:ADDR` for an
    // anonymous client (what its quotas count; only the name is ever shown).
    "CREATE TABLE api_keys (
        name          TEXT PRIMARY KEY,
        key_hash      TEXT NOT NULL UNIQUE,
        origin        TEXT NOT NULL,
        created_at_ms INTEGER NOT NULL,
        revoked_at_ms INTEGER
    );
    ALTER TABLE matches ADD COLUMN owner TEXT;
    ALTER TABLE ladder_entrants ADD COLUMN owner TEXT;
    CREATE INDEX ladder_entrants_by_owner ON ladder_entrants (owner);",
];

/// One match as the database holds it and `GET /matches` shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MatchRecord {
    pub id: String,
    /// The env id, e.g. `PommeTeamCompetition-v0`.
    pub env: String,
    pub seed: u64,
    /// Per seat: the hosted agent's name, or `remote` for a WebSocket player.
    pub seats: Vec<String>,
    /// How it was made: `public`, `room`, `vs`, `team` (WebSocket rooms) or `api`.
    pub source: String,
    pub room: Option<String>,
    /// `waiting` (for remote players), `running`, `finished` or `aborted` (the server
    /// stopped while it ran).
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

/// How a match ended, for [`Db::finish_match_with`].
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

/// The database: one connection, used from blocking threads (`None` once closed).
#[derive(Clone)]
pub struct Db {
    conn: Arc<Mutex<Option<Connection>>>,
}

/// Milliseconds since the Unix epoch.
pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0)
}

/// Brings `conn` to the newest schema; returns the version it had.
pub fn migrate(conn: &mut Connection) -> anyhow::Result<usize> {
    let version: i64 = conn.pragma_query_value(None, "user_version", |r| r.get(0))?;
    let version = usize::try_from(version).unwrap_or(usize::MAX);
    if version > MIGRATIONS.len() {
        anyhow::bail!(
            "the database has schema version {version}, newer than this server's {}",
            MIGRATIONS.len()
        );
    }
    for (i, sql) in MIGRATIONS.iter().enumerate().skip(version) {
        let tx = conn.transaction()?;
        tx.execute_batch(sql)?;
        tx.pragma_update(None, "user_version", (i + 1) as i64)?;
        tx.commit()?;
    }
    Ok(version)
}

const COLUMNS: &str = "id, env, seed, seats, source, room, status, result, winners, rewards, \
     steps, deadline_ms, created_at_ms, started_at_ms, finished_at_ms, timings, owner";

fn json_col<T: serde::de::DeserializeOwned>(s: Option<String>) -> Option<T> {
    s.and_then(|s| serde_json::from_str(&s).ok())
}

fn record(row: &rusqlite::Row<'_>) -> rusqlite::Result<MatchRecord> {
    let seed: String = row.get(2)?;
    let seats: String = row.get(3)?;
    Ok(MatchRecord {
        id: row.get(0)?,
        env: row.get(1)?,
        seed: seed.parse().unwrap_or(0),
        seats: serde_json::from_str(&seats).unwrap_or_default(),
        source: row.get(4)?,
        room: row.get(5)?,
        status: row.get(6)?,
        result: row.get(7)?,
        winners: json_col(row.get(8)?),
        rewards: json_col(row.get(9)?),
        steps: row.get(10)?,
        deadline_ms: row.get::<_, i64>(11)? as u64,
        created_at_ms: row.get(12)?,
        started_at_ms: row.get(13)?,
        finished_at_ms: row.get(14)?,
        timings: json_col(row.get(15)?),
        owner: row.get(16)?,
    })
}

/// Opens (creating with its schema) the database at `path` for a tool beside a server
/// that may be running on it (`server keys`, `server backup`): it waits for the server's
/// writes, and leaves the server's matches as they are. [`Db::open`] starts from it.
pub fn open_beside_server(path: &Path) -> anyhow::Result<Connection> {
    let mut conn = Connection::open(path)?;
    conn.busy_timeout(std::time::Duration::from_secs(5))?;
    conn.pragma_update(None, "journal_mode", "WAL")?;
    conn.pragma_update(None, "foreign_keys", "ON")?;
    migrate(&mut conn)?;
    Ok(conn)
}

/// Inserts match `m`; `on_conflict` says what to do when a row with its id exists.
fn insert_match(c: &Connection, m: &MatchRecord, on_conflict: &str) -> rusqlite::Result<()> {
    c.execute(
        &format!(
            "INSERT INTO matches ({COLUMNS}) VALUES \
             (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, ?17)
             ON CONFLICT (id) {on_conflict}"
        ),
        params![
            m.id,
            m.env,
            m.seed.to_string(),
            serde_json::to_string(&m.seats).expect("names"),
            m.source,
            m.room,
            m.status,
            m.result,
            m.winners
                .as_ref()
                .map(|w| serde_json::to_string(w).expect("ints")),
            m.rewards
                .as_ref()
                .map(|r| serde_json::to_string(r).expect("ints")),
            m.steps,
            m.deadline_ms as i64,
            m.created_at_ms,
            m.started_at_ms,
            m.finished_at_ms,
            m.timings.as_ref().map(|t| t.to_string()),
            m.owner,
        ],
    )
    .map(drop)
}

/// Writes a consistent copy of the database of `c` to `to`, which must not exist: SQLite's
/// `VACUUM INTO` reads one snapshot (writers go on meanwhile) and writes it compacted.
pub fn backup(c: &Connection, to: &Path) -> anyhow::Result<()> {
    if to.exists() {
        anyhow::bail!("{} exists: a backup is written to a new file", to.display());
    }
    let path = to
        .to_str()
        .ok_or_else(|| anyhow::anyhow!("{}: the path is not UTF-8", to.display()))?;
    c.execute("VACUUM INTO ?1", [path])?;
    Ok(())
}

impl Db {
    /// Opens (creating with its schema) the database at `path`. Matches that were waiting
    /// for their players when the server last stopped are marked `expired` (they never
    /// started, and the retention purge deletes them in time), those running `aborted`.
    pub fn open(path: &Path) -> anyhow::Result<Db> {
        let conn = open_beside_server(path)?;
        conn.pragma_update(None, "synchronous", "NORMAL")?;
        conn.execute(
            "UPDATE matches SET status = 'expired' WHERE status = 'waiting'",
            [],
        )?;
        conn.execute(
            "UPDATE matches SET status = 'aborted' WHERE status = 'running'",
            [],
        )?;
        Ok(Db {
            conn: Arc::new(Mutex::new(Some(conn))),
        })
    }

    /// Runs `f` with the connection on a blocking thread.
    pub async fn with<T: Send + 'static>(
        &self,
        f: impl FnOnce(&mut Connection) -> rusqlite::Result<T> + Send + 'static,
    ) -> anyhow::Result<T> {
        let conn = self.conn.clone();
        let out = tokio::task::spawn_blocking(move || {
            let mut c = conn.lock().unwrap_or_else(|e| e.into_inner());
            c.as_mut().map(f)
        })
        .await?;
        Ok(out.ok_or_else(|| anyhow::anyhow!("the database is closed: the server is stopping"))??)
    }

    /// Closes the database (calls made afterwards fail): the write-ahead log is written
    /// into the database file and truncated, then the connection is closed.
    pub async fn close(&self) -> anyhow::Result<()> {
        let conn = self.conn.clone();
        tokio::task::spawn_blocking(move || {
            let mut c = conn.lock().unwrap_or_else(|e| e.into_inner());
            let Some(open) = c.take() else {
                return Ok(());
            };
            // Its one row: whether another connection kept it from finishing (`server
            // keys` may be writing); then SQLite checkpoints what is left on its next open.
            let busy: i64 = open.query_row("PRAGMA wal_checkpoint(TRUNCATE)", [], |r| r.get(0))?;
            if busy != 0 {
                tracing::warn!("the WAL checkpoint was not complete: another connection is busy");
            }
            open.close().map_err(|(_, e)| anyhow::Error::from(e))
        })
        .await?
    }

    /// Writes a new match, or updates its status, seats and start time when it exists
    /// (a waiting match that starts).
    pub async fn upsert_match(&self, m: MatchRecord) -> anyhow::Result<()> {
        self.with(move |c| {
            insert_match(
                c,
                &m,
                "DO UPDATE SET status = excluded.status, seats = excluded.seats,
                    started_at_ms = excluded.started_at_ms",
            )
        })
        .await
    }

    /// Records how match `id` ended and stores its replay, and what `also` writes, in one
    /// transaction: all are written or none (the ladder's rating changes go with their
    /// match's result).
    pub async fn finish_match_with(
        &self,
        id: &str,
        f: Finished,
        also: impl FnOnce(&rusqlite::Transaction<'_>, &Finished) -> rusqlite::Result<()>
            + Send
            + 'static,
    ) -> anyhow::Result<()> {
        let id = id.to_string();
        self.with(move |c| {
            let tx = c.transaction()?;
            tx.execute(
                "UPDATE matches SET status = 'finished', result = ?2, winners = ?3,
                    rewards = ?4, steps = ?5, finished_at_ms = ?6, timings = ?7
                 WHERE id = ?1",
                params![
                    id,
                    f.result,
                    serde_json::to_string(&f.winners).expect("ints"),
                    serde_json::to_string(&f.rewards).expect("ints"),
                    f.steps,
                    f.finished_at_ms,
                    f.timings.to_string(),
                ],
            )?;
            tx.execute(
                "INSERT OR REPLACE INTO replays (match_id, replay) VALUES (?1, ?2)",
                params![id, f.replay_json],
            )?;
            also(&tx, &f)?;
            tx.commit()
        })
        .await
    }

    /// Sets the status of match `id` (e.g. `aborted`).
    pub async fn set_status(&self, id: &str, status: &str) -> anyhow::Result<()> {
        let (id, status) = (id.to_string(), status.to_string());
        self.with(move |c| {
            c.execute(
                "UPDATE matches SET status = ?2 WHERE id = ?1",
                params![id, status],
            )
            .map(drop)
        })
        .await
    }

    /// Up to `limit` matches after skipping `offset`, most recently created first.
    pub async fn list_matches(
        &self,
        limit: usize,
        offset: usize,
    ) -> anyhow::Result<Vec<MatchRecord>> {
        self.with(move |c| {
            let mut st = c.prepare_cached(&format!(
                "SELECT {COLUMNS} FROM matches ORDER BY created_at_ms DESC, rowid DESC
                 LIMIT ?1 OFFSET ?2"
            ))?;
            let rows = st.query_map(params![limit as i64, offset as i64], record)?;
            rows.collect()
        })
        .await
    }

    /// Match `id`, if there is one.
    pub async fn get_match(&self, id: &str) -> anyhow::Result<Option<MatchRecord>> {
        let id = id.to_string();
        self.with(move |c| {
            c.query_row(
                &format!("SELECT {COLUMNS} FROM matches WHERE id = ?1"),
                params![id],
                record,
            )
            .optional()
        })
        .await
    }

    /// Whether a match `id` exists.
    pub async fn has_match(&self, id: &str) -> anyhow::Result<bool> {
        let id = id.to_string();
        self.with(move |c| {
            c.query_row("SELECT 1 FROM matches WHERE id = ?1", params![id], |_| {
                Ok(())
            })
            .optional()
            .map(|o| o.is_some())
        })
        .await
    }

    /// Writes match `m` unless a row with its id exists (a result kept while the database
    /// refused writes may belong to a match whose first row was refused too).
    pub async fn ensure_match(&self, m: MatchRecord) -> anyhow::Result<()> {
        self.with(move |c| insert_match(c, &m, "DO NOTHING")).await
    }

    /// Deletes the rows of the matches that expired (never filled, never played) and were
    /// created before `before_ms`; how many. Nothing else is deleted: finished and aborted
    /// matches stay, and so does any row a replay or a ladder result refers to.
    pub async fn purge_expired(&self, before_ms: i64) -> anyhow::Result<usize> {
        self.with(move |c| {
            c.execute(
                "DELETE FROM matches WHERE status = 'expired' AND created_at_ms < ?1
                    AND NOT EXISTS (SELECT 1 FROM replays WHERE match_id = matches.id)
                    AND NOT EXISTS (SELECT 1 FROM ladder_results WHERE match_id = matches.id)",
                params![before_ms],
            )
        })
        .await
    }

    /// Caps the database file at about `bytes` (SQLite's `max_page_count`; `None` lifts
    /// the cap): a write that would grow the file past it fails with `SQLITE_FULL`
    /// ("database or disk is full"), exactly as on a full disk. This is how operators
    /// bound the file (`--db-max-mb`) and how tests make writes fail: a cap of 0 holds the
    /// file at the pages it has now. The cap in bytes it set (never below the file's size).
    pub async fn set_max_bytes(&self, bytes: Option<u64>) -> anyhow::Result<u64> {
        self.with(move |c| {
            let page: i64 = c.pragma_query_value(None, "page_size", |r| r.get(0))?;
            let page = page.max(1) as u64;
            // SQLite raises this to the file's pages and lowers it to its own largest
            // count; 0 would only ask for the cap.
            let pages = bytes.map_or(u64::from(u32::MAX), |b| (b / page).max(1));
            let set: i64 =
                c.pragma_update_and_check(None, "max_page_count", pages as i64, |r| r.get(0))?;
            Ok(set.max(0) as u64 * page)
        })
        .await
    }

    /// The replay JSON of match `id`, once it has finished.
    pub async fn get_replay(&self, id: &str) -> anyhow::Result<Option<String>> {
        let id = id.to_string();
        self.with(move |c| {
            c.query_row(
                "SELECT replay FROM replays WHERE match_id = ?1",
                params![id],
                |r| r.get(0),
            )
            .optional()
        })
        .await
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(id: &str, created: i64) -> MatchRecord {
        MatchRecord {
            id: id.into(),
            env: "PommeTeamCompetition-v0".into(),
            seed: u64::MAX,
            seats: vec!["simple".into(), "remote".into()],
            source: "api".into(),
            room: None,
            status: "running".into(),
            result: None,
            winners: None,
            rewards: None,
            steps: None,
            deadline_ms: 100,
            created_at_ms: created,
            started_at_ms: Some(created),
            finished_at_ms: None,
            timings: None,
            owner: Some("ip:10.0.0.1".into()),
        }
    }

    #[tokio::test]
    async fn matches_and_replays_survive_a_reopen_and_running_ones_become_aborted() {
        let dir = std::env::temp_dir().join(format!("pommer-db-{}", uuid::Uuid::new_v4()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("pommer.db");
        {
            let db = Db::open(&path).unwrap();
            db.upsert_match(sample("a", 1)).await.unwrap();
            db.upsert_match(sample("b", 2)).await.unwrap();
            db.finish_match_with(
                "a",
                Finished {
                    result: "Win".into(),
                    winners: vec![0, 2],
                    rewards: vec![1, -1, 1, -1],
                    steps: 10,
                    finished_at_ms: 3,
                    timings: serde_json::json!({"wall_ms": 1.5}),
                    replay_json: "{\"x\":1}".into(),
                },
                |_, _| Ok(()),
            )
            .await
            .unwrap();
            let list = db.list_matches(10, 0).await.unwrap();
            assert_eq!(
                list.iter().map(|m| m.id.as_str()).collect::<Vec<_>>(),
                ["b", "a"]
            );
            assert_eq!(list[1].seed, u64::MAX);
            assert_eq!(list[1].rewards, Some(vec![1, -1, 1, -1]));
        }
        let db = Db::open(&path).unwrap();
        let a = db.get_match("a").await.unwrap().unwrap();
        assert_eq!(a.status, "finished");
        assert_eq!(a.winners, Some(vec![0, 2]));
        // The owner is stored whole and shown by name only.
        assert_eq!(a.owner.as_deref(), Some("ip:10.0.0.1"));
        let shown = serde_json::to_value(&a).unwrap();
        assert_eq!(shown["owner"], "anonymous");
        assert_eq!(db.get_match("b").await.unwrap().unwrap().status, "aborted");
        assert_eq!(
            db.get_replay("a").await.unwrap().as_deref(),
            Some("{\"x\":1}")
        );
        assert_eq!(db.get_replay("b").await.unwrap(), None);
        let mut conn = Connection::open(&path).unwrap();
        assert_eq!(migrate(&mut conn).unwrap(), MIGRATIONS.len());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[tokio::test]
    async fn waiting_ones_expire_on_reopen_old_expired_ones_go_and_a_size_cap_fails_writes() {
        let dir = std::env::temp_dir().join(format!("pommer-db-{}", uuid::Uuid::new_v4()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("pommer.db");
        let with_status = |id: &str, created: i64, status: &str| MatchRecord {
            status: status.into(),
            ..sample(id, created)
        };
        {
            let db = Db::open(&path).unwrap();
            db.upsert_match(with_status("waiting", 1, "waiting"))
                .await
                .unwrap();
            db.upsert_match(sample("running", 2)).await.unwrap();
            db.upsert_match(with_status("old", 3, "expired"))
                .await
                .unwrap();
            db.upsert_match(with_status("new", 100, "expired"))
                .await
                .unwrap();
        }
        let db = Db::open(&path).unwrap();
        let status = |m: Option<MatchRecord>| m.map(|m| m.status);
        assert_eq!(
            status(db.get_match("waiting").await.unwrap()).as_deref(),
            Some("expired")
        );
        assert_eq!(
            status(db.get_match("running").await.unwrap()).as_deref(),
            Some("aborted")
        );
        assert_eq!(db.purge_expired(50).await.unwrap(), 2, "waiting and old");
        let left: Vec<String> = db
            .list_matches(10, 0)
            .await
            .unwrap()
            .into_iter()
            .map(|m| m.id)
            .collect();
        assert_eq!(left, ["new", "running"]);

        let cap = db.set_max_bytes(Some(0)).await.unwrap();
        assert!(cap > 0, "never below the file's size");
        let finished = Finished {
            result: "Tie".into(),
            winners: vec![],
            rewards: vec![0; 4],
            steps: 800,
            finished_at_ms: 200,
            timings: serde_json::json!({}),
            replay_json: "x".repeat(1 << 20),
        };
        let refused = db
            .finish_match_with("running", finished.clone(), |_, _| Ok(()))
            .await
            .unwrap_err();
        assert!(format!("{refused:#}").contains("full"), "{refused:#}");
        assert_eq!(
            status(db.get_match("running").await.unwrap()).as_deref(),
            Some("aborted"),
            "nothing of it was written"
        );
        assert!(db.set_max_bytes(None).await.unwrap() > cap << 10);
        db.finish_match_with("running", finished, |_, _| Ok(()))
            .await
            .unwrap();
        assert_eq!(
            status(db.get_match("running").await.unwrap()).as_deref(),
            Some("finished")
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
