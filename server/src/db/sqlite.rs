//! The SQLite backend of [`crate::db`]: one file, one server process. Every query runs on
//! a blocking thread (`spawn_blocking`) behind one connection, never on the async
//! runtime's workers. The schema is moved forward by [`MIGRATIONS`], one step per
//! `PRAGMA user_version`.

use super::{
    Added, Entrant, Finished, KeyInfo, LadderSnapshot, Leaderboard, MatchRecord, NewEntrant,
    NewHosted, Played, Rated, RecentMatch, ResultRow, Standing, HOSTED,
};
use rusqlite::{params, Connection, OptionalExtension, TransactionBehavior};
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
    // (written in the transaction that records the match's result).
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
    // 4: which replica runs each match, and the ladder match each entrant is booked for
    // (the same columns as the PostgreSQL backend's, where several replicas share them).
    "ALTER TABLE matches ADD COLUMN replica TEXT;
    ALTER TABLE ladder_entrants ADD COLUMN booked_match TEXT;
    ALTER TABLE ladder_entrants ADD COLUMN booked_by TEXT;",
    // 5: what each API key may do besides playing (comma-separated permissions, e.g.
    // `http_seats`: name HTTP seats, see `crate::http_seat`).
    "ALTER TABLE api_keys ADD COLUMN permissions TEXT NOT NULL DEFAULT '';",
];

/// Brings `conn` to the newest schema; returns the version it had. The version is read
/// inside a write transaction, so that two processes opening a new file at once (a server
/// and `server check-ladder`, say) cannot both run the same migration.
pub fn migrate(conn: &mut Connection) -> anyhow::Result<usize> {
    let tx = conn.transaction_with_behavior(TransactionBehavior::Immediate)?;
    let version: i64 = tx.pragma_query_value(None, "user_version", |r| r.get(0))?;
    let version = usize::try_from(version).unwrap_or(usize::MAX);
    if version > MIGRATIONS.len() {
        anyhow::bail!(
            "the database has schema version {version}, newer than this server's {}",
            MIGRATIONS.len()
        );
    }
    for sql in &MIGRATIONS[version..] {
        tx.execute_batch(sql)?;
    }
    tx.pragma_update(None, "user_version", MIGRATIONS.len() as i64)?;
    tx.commit()?;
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

const ENTRANT_COLUMNS: &str = "name, kind, agent, version, rating, uncertainty, games, wins, \
     losses, ties, created_at_ms, owner";

fn entrant(row: &rusqlite::Row<'_>) -> rusqlite::Result<Entrant> {
    let (rating, uncertainty): (f64, f64) = (row.get(4)?, row.get(5)?);
    Ok(Entrant {
        name: row.get(0)?,
        kind: row.get(1)?,
        agent: row.get(2)?,
        version: row.get(3)?,
        rating,
        uncertainty,
        score: rating - 3.0 * uncertainty,
        games: row.get(6)?,
        wins: row.get(7)?,
        losses: row.get(8)?,
        ties: row.get(9)?,
        created_at_ms: row.get(10)?,
        owner: row.get(11)?,
    })
}

fn entrants(c: &Connection) -> rusqlite::Result<Vec<Entrant>> {
    let mut st = c.prepare_cached(&format!(
        "SELECT {ENTRANT_COLUMNS} FROM ladder_entrants
         ORDER BY rating - 3 * uncertainty DESC, name"
    ))?;
    let rows = st.query_map([], entrant)?;
    rows.collect()
}

fn get_entrant(c: &Connection, name: &str) -> rusqlite::Result<Option<Entrant>> {
    c.query_row(
        &format!("SELECT {ENTRANT_COLUMNS} FROM ladder_entrants WHERE name = ?1"),
        params![name],
        entrant,
    )
    .optional()
}

/// Inserts match `m` run by `replica`; `on_conflict` says what to do when its id exists.
fn insert_match(
    c: &Connection,
    m: &MatchRecord,
    replica: &str,
    on_conflict: &str,
) -> rusqlite::Result<()> {
    c.execute(
        &format!(
            "INSERT INTO matches ({COLUMNS}, replica) VALUES \
             (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, ?17, ?18)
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
            replica,
        ],
    )
    .map(drop)
}

/// Writes `rated`'s rating changes, counts and result rows for match `id` in `tx`, from
/// the standings read in it.
fn record_rating(
    tx: &rusqlite::Transaction<'_>,
    id: &str,
    rated: &Rated,
    at_ms: i64,
) -> rusqlite::Result<()> {
    let standing = |name: &str| {
        get_entrant(tx, name)?
            .map(|e| e.standing())
            .ok_or(rusqlite::Error::QueryReturnedNoRows)
    };
    let before = [standing(&rated.sides[0])?, standing(&rated.sides[1])?];
    let after = (rated.rate)(before, rated.score0);
    for side in 0..2 {
        let (w, l, t) = rated.counts(side);
        tx.execute(
            "UPDATE ladder_entrants SET rating = ?2, uncertainty = ?3, games = games + 1,
                wins = wins + ?4, losses = losses + ?5, ties = ties + ?6
             WHERE name = ?1",
            params![
                rated.sides[side],
                after[side].rating,
                after[side].uncertainty,
                w,
                l,
                t
            ],
        )?;
        tx.execute(
            "INSERT INTO ladder_results (match_id, entrant, side, opponent, score,
                rating_before, uncertainty_before, rating_after, uncertainty_after,
                finished_at_ms)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)",
            params![
                id,
                rated.sides[side],
                side as i64,
                rated.sides[1 - side],
                rated.score(side),
                before[side].rating,
                before[side].uncertainty,
                after[side].rating,
                after[side].uncertainty,
                at_ms,
            ],
        )?;
    }
    Ok(())
}

fn unbook(c: &Connection, match_id: &str) -> rusqlite::Result<()> {
    c.execute(
        "UPDATE ladder_entrants SET booked_match = NULL, booked_by = NULL
         WHERE booked_match = ?1",
        params![match_id],
    )
    .map(drop)
}

fn recent(c: &Connection, limit: usize) -> rusqlite::Result<Vec<RecentMatch>> {
    let mut st = c.prepare_cached(
        "SELECT r.match_id, r.entrant, r.opponent, r.score, m.steps, r.finished_at_ms
         FROM ladder_results r JOIN matches m ON m.id = r.match_id
         WHERE r.side = 0 ORDER BY r.rowid DESC LIMIT ?1",
    )?;
    let rows = st.query_map(params![limit as i64], |r| {
        Ok(RecentMatch {
            match_id: r.get(0)?,
            sides: [r.get(1)?, r.get(2)?],
            result: super::recent_result(r.get(3)?).to_string(),
            steps: r.get(4)?,
            finished_at_ms: r.get(5)?,
        })
    })?;
    rows.collect()
}

fn history(c: &Connection, name: &str, limit: usize) -> rusqlite::Result<Vec<Played>> {
    let mut st = c.prepare_cached(
        "SELECT r.match_id, r.side, r.opponent, r.score, r.rating_before,
                r.uncertainty_before, r.rating_after, r.uncertainty_after, m.steps,
                r.finished_at_ms
         FROM ladder_results r JOIN matches m ON m.id = r.match_id
         WHERE r.entrant = ?1 ORDER BY r.rowid DESC LIMIT ?2",
    )?;
    let rows = st.query_map(params![name, limit as i64], |r| {
        let id: String = r.get(0)?;
        Ok(Played {
            replay: format!("/replays/{id}"),
            match_id: id,
            side: r.get(1)?,
            opponent: r.get(2)?,
            outcome: super::outcome_name(r.get(3)?).to_string(),
            rating_before: r.get(4)?,
            uncertainty_before: r.get(5)?,
            rating_after: r.get(6)?,
            uncertainty_after: r.get(7)?,
            steps: r.get(8)?,
            finished_at_ms: r.get(9)?,
        })
    })?;
    rows.collect()
}

fn match_count(c: &Connection) -> rusqlite::Result<u64> {
    c.query_row(
        "SELECT COUNT(*) FROM ladder_results WHERE side = 0",
        [],
        |r| r.get::<_, i64>(0).map(|n| n as u64),
    )
}

/// How long [`Sqlite::open`] tries again while another process holds the new file's lock.
const OPEN_BUSY_FOR: std::time::Duration = std::time::Duration::from_secs(5);

/// A connection to the file at `path`, in WAL mode, its schema brought up to date.
fn open_connection(path: &Path) -> anyhow::Result<Connection> {
    let mut conn = Connection::open(path)?;
    conn.busy_timeout(std::time::Duration::from_secs(5))?;
    conn.pragma_update(None, "journal_mode", "WAL")?;
    conn.pragma_update(None, "foreign_keys", "ON")?;
    conn.pragma_update(None, "synchronous", "NORMAL")?;
    migrate(&mut conn)?;
    Ok(conn)
}

/// Whether `e` is SQLite's "busy" or "locked".
fn is_busy(e: &anyhow::Error) -> bool {
    matches!(
        e.downcast_ref::<rusqlite::Error>()
            .and_then(rusqlite::Error::sqlite_error_code),
        Some(rusqlite::ErrorCode::DatabaseBusy | rusqlite::ErrorCode::DatabaseLocked)
    )
}

/// The SQLite database: one connection, used from blocking threads (`None` once closed).
#[derive(Clone)]
pub struct Sqlite {
    conn: Arc<Mutex<Option<Connection>>>,
}

impl Sqlite {
    /// Opens (creating with its schema) the file at `path`: it waits for other
    /// connections' writes (`server keys` beside a running server).
    pub async fn open(path: &Path) -> anyhow::Result<Sqlite> {
        let path = path.to_path_buf();
        let conn = tokio::task::spawn_blocking(move || -> anyhow::Result<Connection> {
            // Switching a new file to WAL takes an exclusive lock, and SQLite answers
            // "database is locked" at once, without its busy handler, while another
            // process opening the same new file holds it: try again for a while.
            let deadline = std::time::Instant::now() + OPEN_BUSY_FOR;
            loop {
                match open_connection(&path) {
                    Err(e) if is_busy(&e) && std::time::Instant::now() < deadline => {
                        std::thread::sleep(std::time::Duration::from_millis(20));
                    }
                    other => return other,
                }
            }
        })
        .await??;
        Ok(Sqlite {
            conn: Arc::new(Mutex::new(Some(conn))),
        })
    }

    /// Runs `f` with the connection on a blocking thread.
    async fn with<T: Send + 'static>(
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

    /// At a server's start (`own`), marks what was waiting `expired` and what was running
    /// `aborted`, and frees every booking: one process owns the file, so all of it was
    /// this server's. Nothing to do later: there are no other replicas.
    pub async fn reap(&self, _replica: &str, own: bool, _now_ms: i64) -> anyhow::Result<()> {
        if !own {
            return Ok(());
        }
        self.with(|c| {
            c.execute_batch(
                "UPDATE matches SET status = 'expired' WHERE status = 'waiting';
                 UPDATE matches SET status = 'aborted' WHERE status = 'running';
                 UPDATE ladder_entrants SET booked_match = NULL, booked_by = NULL
                    WHERE booked_match IS NOT NULL;",
            )
        })
        .await
    }

    /// Closes the database: the write-ahead log is written into the file and truncated,
    /// then the connection is closed.
    pub async fn close(&self, _replica: &str) -> anyhow::Result<()> {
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

    pub async fn upsert_match(&self, m: MatchRecord, replica: &str) -> anyhow::Result<()> {
        let replica = replica.to_string();
        self.with(move |c| {
            insert_match(
                c,
                &m,
                &replica,
                "DO UPDATE SET status = excluded.status, seats = excluded.seats,
                    started_at_ms = excluded.started_at_ms, replica = excluded.replica",
            )
        })
        .await
    }

    pub async fn ensure_match(&self, m: MatchRecord, replica: &str) -> anyhow::Result<()> {
        let replica = replica.to_string();
        self.with(move |c| insert_match(c, &m, &replica, "DO NOTHING"))
            .await
    }

    pub async fn finish_match(
        &self,
        id: &str,
        f: Finished,
        rated: Option<Rated>,
    ) -> anyhow::Result<()> {
        let id = id.to_string();
        self.with(move |c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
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
            if let Some(rated) = &rated {
                record_rating(&tx, &id, rated, f.finished_at_ms)?;
            }
            unbook(&tx, &id)?;
            tx.commit()
        })
        .await
    }

    pub async fn set_status(&self, id: &str, status: &str) -> anyhow::Result<()> {
        let (id, status) = (id.to_string(), status.to_string());
        self.with(move |c| {
            let tx = c.transaction()?;
            tx.execute(
                "UPDATE matches SET status = ?2 WHERE id = ?1",
                params![id, status],
            )?;
            unbook(&tx, &id)?;
            tx.commit()
        })
        .await
    }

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

    /// Caps the file at about `bytes` (SQLite's `max_page_count`; `None` lifts the cap): a
    /// write that would grow the file past it fails with `SQLITE_FULL` ("database or disk
    /// is full"), exactly as on a full disk. This is how operators bound the file
    /// (`--db-max-mb`) and how tests make writes fail: a cap of 0 holds the file at the
    /// pages it has now. The cap in bytes it set (never below the file's size).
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

    /// Writes a consistent copy to `to`, which must not exist: `VACUUM INTO` reads one
    /// snapshot (writers go on meanwhile) and writes it compacted.
    pub async fn backup(&self, to: &Path) -> anyhow::Result<()> {
        if to.exists() {
            anyhow::bail!("{} exists: a backup is written to a new file", to.display());
        }
        let path = to
            .to_str()
            .ok_or_else(|| anyhow::anyhow!("{}: the path is not UTF-8", to.display()))?
            .to_string();
        self.with(move |c| c.execute("VACUUM INTO ?1", [path]).map(drop))
            .await
    }

    pub async fn entrants(&self) -> anyhow::Result<Vec<Entrant>> {
        self.with(|c| entrants(c)).await
    }

    pub async fn entrant(
        &self,
        name: &str,
        limit: usize,
    ) -> anyhow::Result<Option<(Entrant, Vec<Played>)>> {
        let name = name.to_string();
        self.with(move |c| {
            let tx = c.transaction()?;
            let Some(e) = get_entrant(&tx, &name)? else {
                return Ok(None);
            };
            Ok(Some((e, history(&tx, &name, limit)?)))
        })
        .await
    }

    pub async fn leaderboard(&self, limit: usize) -> anyhow::Result<Leaderboard> {
        self.with(move |c| {
            let tx = c.transaction()?;
            Ok(Leaderboard {
                entrants: entrants(&tx)?,
                recent: recent(&tx, limit)?,
                matches: match_count(&tx)?,
            })
        })
        .await
    }

    pub async fn ensure_hosted(
        &self,
        new: Vec<NewHosted>,
        r: Standing,
        now_ms: i64,
    ) -> anyhow::Result<()> {
        self.with(move |c| {
            let tx = c.transaction()?;
            for h in &new {
                tx.execute(
                    "INSERT OR IGNORE INTO ladder_entrants
                        (name, kind, agent, version, rating, uncertainty, created_at_ms)
                     VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
                    params![
                        h.name,
                        HOSTED,
                        h.agent,
                        h.version,
                        r.rating,
                        r.uncertainty,
                        now_ms
                    ],
                )?;
            }
            tx.commit()
        })
        .await
    }

    pub async fn add_entrant(
        &self,
        name: &str,
        what: NewEntrant<'_>,
        owner: &str,
        limit: usize,
        r: Standing,
        now_ms: i64,
    ) -> anyhow::Result<Added> {
        let (n, o, kind) = (name.to_string(), owner.to_string(), what.kind);
        let h = what.token_hash.map(str::to_string);
        let a = what.agent.map(str::to_string);
        self.with(move |c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            let owned: i64 = tx.query_row(
                "SELECT COUNT(*) FROM ladder_entrants WHERE owner = ?1",
                params![o],
                |r| r.get(0),
            )?;
            if owned as usize >= limit {
                return Ok(Added::OverLimit);
            }
            let n = tx.execute(
                "INSERT OR IGNORE INTO ladder_entrants
                    (name, kind, token_hash, agent, rating, uncertainty, created_at_ms, owner)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)",
                params![n, kind, h, a, r.rating, r.uncertainty, now_ms, o],
            )?;
            tx.commit()?;
            Ok(if n == 1 { Added::Added } else { Added::Taken })
        })
        .await
    }

    pub async fn token_hashes(&self) -> anyhow::Result<Vec<(String, String)>> {
        self.with(|c| {
            let mut st = c.prepare(
                "SELECT token_hash, name FROM ladder_entrants WHERE token_hash IS NOT NULL",
            )?;
            let rows = st.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?;
            rows.collect()
        })
        .await
    }

    pub async fn book(
        &self,
        match_id: &str,
        names: &[String; 2],
        replica: &str,
        _now_ms: i64,
    ) -> anyhow::Result<bool> {
        let (id, names, replica) = (match_id.to_string(), names.clone(), replica.to_string());
        self.with(move |c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            let n = tx.execute(
                "UPDATE ladder_entrants SET booked_match = ?1, booked_by = ?2
                 WHERE name IN (?3, ?4) AND booked_match IS NULL",
                params![id, replica, names[0], names[1]],
            )?;
            if n == 2 {
                tx.commit()?;
            }
            Ok(n == 2)
        })
        .await
    }

    pub async fn booked(&self) -> anyhow::Result<Vec<String>> {
        self.with(|c| {
            let mut st =
                c.prepare("SELECT name FROM ladder_entrants WHERE booked_match IS NOT NULL")?;
            let rows = st.query_map([], |r| r.get(0))?;
            rows.collect()
        })
        .await
    }

    pub async fn ladder_snapshot(&self) -> anyhow::Result<LadderSnapshot> {
        self.with(|c| {
            let tx = c.transaction()?;
            let mut st = tx.prepare(
                "SELECT match_id, entrant, side, opponent, score, rating_before,
                        uncertainty_before, rating_after, uncertainty_after
                 FROM ladder_results ORDER BY rowid",
            )?;
            let results = st
                .query_map([], |r| {
                    Ok(ResultRow {
                        match_id: r.get(0)?,
                        entrant: r.get(1)?,
                        side: r.get(2)?,
                        opponent: r.get(3)?,
                        score: r.get(4)?,
                        before: Standing {
                            rating: r.get(5)?,
                            uncertainty: r.get(6)?,
                        },
                        after: Standing {
                            rating: r.get(7)?,
                            uncertainty: r.get(8)?,
                        },
                    })
                })?
                .collect::<rusqlite::Result<_>>()?;
            drop(st);
            let mut st = tx.prepare("SELECT id, status FROM matches WHERE source = 'ladder'")?;
            let ladder_matches = st
                .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?
                .collect::<rusqlite::Result<_>>()?;
            drop(st);
            Ok(LadderSnapshot {
                entrants: entrants(&tx)?,
                results,
                ladder_matches,
            })
        })
        .await
    }

    pub async fn insert_key(
        &self,
        name: &str,
        key_hash: &str,
        origin: &str,
        now_ms: i64,
    ) -> anyhow::Result<bool> {
        let (n, h, o) = (name.to_string(), key_hash.to_string(), origin.to_string());
        self.with(move |c| {
            c.execute(
                "INSERT INTO api_keys (name, key_hash, origin, created_at_ms)
                 VALUES (?1, ?2, ?3, ?4) ON CONFLICT (name) DO NOTHING",
                params![n, h, o, now_ms],
            )
            .map(|n| n == 1)
        })
        .await
    }

    pub async fn revoke_key(&self, name: &str, now_ms: i64) -> anyhow::Result<bool> {
        let n = name.to_string();
        self.with(move |c| {
            c.execute(
                "UPDATE api_keys SET revoked_at_ms = ?2
                 WHERE name = ?1 AND revoked_at_ms IS NULL",
                params![n, now_ms],
            )
            .map(|n| n == 1)
        })
        .await
    }

    pub async fn list_keys(&self) -> anyhow::Result<Vec<KeyInfo>> {
        self.with(|c| {
            let mut q = c.prepare(
                "SELECT name, origin, created_at_ms, revoked_at_ms, permissions FROM api_keys
                 ORDER BY name",
            )?;
            let rows = q.query_map([], |r| {
                Ok(KeyInfo {
                    name: r.get(0)?,
                    origin: r.get(1)?,
                    created_at_ms: r.get(2)?,
                    revoked_at_ms: r.get(3)?,
                    permissions: super::permission_list(&r.get::<_, String>(4)?),
                })
            })?;
            rows.collect()
        })
        .await
    }

    pub async fn key_name(&self, key_hash: &str) -> anyhow::Result<Option<String>> {
        let h = key_hash.to_string();
        self.with(move |c| {
            c.query_row(
                "SELECT name FROM api_keys WHERE key_hash = ?1 AND revoked_at_ms IS NULL",
                params![h],
                |r| r.get(0),
            )
            .optional()
        })
        .await
    }

    pub async fn set_key_permissions(&self, name: &str, permissions: &str) -> anyhow::Result<bool> {
        let (n, p) = (name.to_string(), permissions.to_string());
        self.with(move |c| {
            c.execute(
                "UPDATE api_keys SET permissions = ?2 WHERE name = ?1 AND revoked_at_ms IS NULL",
                params![n, p],
            )
            .map(|n| n == 1)
        })
        .await
    }

    pub async fn key_permissions(&self, name: &str) -> anyhow::Result<String> {
        let n = name.to_string();
        self.with(move |c| {
            c.query_row(
                "SELECT permissions FROM api_keys WHERE name = ?1 AND revoked_at_ms IS NULL",
                params![n],
                |r| r.get(0),
            )
            .optional()
            .map(Option::unwrap_or_default)
        })
        .await
    }

    /// Runs `sql` (tests that need a row the server would never write).
    #[cfg(test)]
    pub async fn execute(&self, sql: &str) -> anyhow::Result<()> {
        let sql = sql.to_string();
        self.with(move |c| c.execute_batch(&sql)).await
    }
}
