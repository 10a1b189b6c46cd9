//! The PostgreSQL backend of [`crate::db`]: one database shared by several server
//! processes (replicas). Connections come from a pool (`deadpool-postgres`); queries are
//! checked at run time and their statements prepared once per connection. The schema is
//! moved forward by [`MIGRATIONS`], one step per row of `schema_version`, by whichever
//! replica starts first (the others wait on an advisory lock).
//!
//! What replicas share is settled in the database, never in one process's memory: ladder
//! bookings are row locks taken with `SKIP LOCKED`, ratings are read and written under
//! `FOR UPDATE` in the transaction that records a result, the per-owner count of remote
//! entrants is taken under an advisory lock of that owner, and each replica's heartbeat is
//! a row of `replicas` that the others read to tell whether its matches still run.

use super::{
    Added, Entrant, Finished, KeyInfo, LadderSnapshot, Leaderboard, Location, MatchRecord,
    NewEntrant, NewHosted, Played, Rated, RecentMatch, ResultRow, Standing, HOSTED,
    REPLICA_TIMEOUT_MS,
};
use anyhow::{anyhow, Context};
use deadpool_postgres::{
    GenericClient, Manager, ManagerConfig, Pool, PoolError, RecyclingMethod, Runtime,
};
use std::sync::Arc;
use std::time::Duration;
use tokio_postgres::types::ToSql;
use tokio_postgres::{IsolationLevel, NoTls, Row};

/// The schema steps: step `i` takes a database from `schema_version` `i` to `i + 1`. The
/// same schema as SQLite's four steps, in one (no PostgreSQL database predates it), with
/// what only several replicas need: the order rows were written in (`seq`: SQLite has its
/// `rowid`), when each booking was taken, and the replicas' heartbeats.
pub const MIGRATIONS: &[&str] = &[
    // 1: matches and their replays; the ladder's entrants, with their ratings and the
    // match each is booked for, and each ladder match's rating changes; API keys (stored
    // hashed); the owner of each match made over HTTP and of each remote entrant
    // (`key:NAME` or `ip:ADDR`); the replica that runs each match, and each replica's
    // last heartbeat.
    "CREATE TABLE matches (
        id             TEXT PRIMARY KEY,
        env            TEXT NOT NULL,
        seed           TEXT NOT NULL,
        seats          TEXT NOT NULL,
        source         TEXT NOT NULL,
        room           TEXT,
        status         TEXT NOT NULL,
        result         TEXT,
        winners        TEXT,
        rewards        TEXT,
        steps          INTEGER,
        deadline_ms    BIGINT NOT NULL,
        created_at_ms  BIGINT NOT NULL,
        started_at_ms  BIGINT,
        finished_at_ms BIGINT,
        timings        TEXT,
        owner          TEXT,
        replica        TEXT,
        seq            BIGSERIAL NOT NULL
    );
    CREATE INDEX matches_by_created ON matches (created_at_ms DESC, seq DESC);
    CREATE INDEX matches_live_by_replica ON matches (replica)
        WHERE status IN ('waiting', 'running');
    CREATE TABLE replays (
        match_id TEXT PRIMARY KEY REFERENCES matches (id),
        replay   TEXT NOT NULL
    );
    CREATE TABLE ladder_entrants (
        name          TEXT PRIMARY KEY,
        kind          TEXT NOT NULL,
        agent         TEXT,
        version       TEXT,
        token_hash    TEXT UNIQUE,
        rating        DOUBLE PRECISION NOT NULL,
        uncertainty   DOUBLE PRECISION NOT NULL,
        games         INTEGER NOT NULL DEFAULT 0,
        wins          INTEGER NOT NULL DEFAULT 0,
        losses        INTEGER NOT NULL DEFAULT 0,
        ties          INTEGER NOT NULL DEFAULT 0,
        created_at_ms BIGINT NOT NULL,
        owner         TEXT,
        booked_match  TEXT,
        booked_by     TEXT,
        booked_at_ms  BIGINT
    );
    CREATE INDEX ladder_entrants_by_owner ON ladder_entrants (owner);
    CREATE TABLE ladder_results (
        match_id           TEXT NOT NULL REFERENCES matches (id),
        entrant            TEXT NOT NULL REFERENCES ladder_entrants (name),
        side               INTEGER NOT NULL,
        opponent           TEXT NOT NULL,
        score              DOUBLE PRECISION NOT NULL,
        rating_before      DOUBLE PRECISION NOT NULL,
        uncertainty_before DOUBLE PRECISION NOT NULL,
        rating_after       DOUBLE PRECISION NOT NULL,
        uncertainty_after  DOUBLE PRECISION NOT NULL,
        finished_at_ms     BIGINT NOT NULL,
        seq                BIGSERIAL NOT NULL,
        PRIMARY KEY (match_id, entrant)
    );
    CREATE INDEX ladder_results_by_entrant ON ladder_results (entrant, seq DESC);
    CREATE INDEX ladder_results_recent ON ladder_results (seq DESC) WHERE side = 0;
    CREATE TABLE api_keys (
        name          TEXT PRIMARY KEY,
        key_hash      TEXT NOT NULL UNIQUE,
        origin        TEXT NOT NULL,
        created_at_ms BIGINT NOT NULL,
        revoked_at_ms BIGINT
    );
    CREATE TABLE replicas (
        name       TEXT PRIMARY KEY,
        seen_at_ms BIGINT NOT NULL
    );",
    // 2: what replicas share beyond the rows: which replica holds each `/act` session
    // (`OWNER\nID`), the places in the per-owner quotas of waiting and running matches,
    // and the policies uploaded to any replica, for all of them.
    "CREATE TABLE act_sessions (
        key           TEXT PRIMARY KEY,
        replica       TEXT NOT NULL,
        claimed_at_ms BIGINT NOT NULL
    );
    CREATE INDEX act_sessions_by_replica ON act_sessions (replica);
    CREATE TABLE quota_holds (
        id          BIGSERIAL PRIMARY KEY,
        owner       TEXT NOT NULL,
        resource    TEXT NOT NULL,
        replica     TEXT NOT NULL,
        taken_at_ms BIGINT NOT NULL
    );
    CREATE INDEX quota_holds_by_owner ON quota_holds (owner, resource);
    CREATE INDEX quota_holds_by_replica ON quota_holds (replica);
    CREATE TABLE policies (
        name         TEXT PRIMARY KEY,
        version      TEXT NOT NULL,
        onnx         BYTEA NOT NULL,
        stored_at_ms BIGINT NOT NULL
    );",
    // 3: what each API key may do besides playing (comma-separated permissions, e.g.
    // `http_seats`: name HTTP seats, see `crate::http_seat`).
    "ALTER TABLE api_keys ADD COLUMN permissions TEXT NOT NULL DEFAULT '';",
];

/// The channel of `NOTIFY` that tells replicas a policy was stored.
const POLICY_CHANNEL: &str = "pommer_policies";

/// The advisory lock (the one-`bigint` form) held while the schema is migrated.
const MIGRATION_LOCK: i64 = 0x706f_6d6d_6572_0001;
/// The advisory lock held by a replica's reap, so that two replicas reaping at once do
/// not lock the same matches in different orders (a deadlock).
const REAP_LOCK: i64 = 0x706f_6d6d_6572_0002;
/// The first key of the advisory locks (the two-`int4` form, apart from the `bigint` ones)
/// of owners counting their remote entrants; the second is the owner's `hashtext`.
const OWNER_LOCKS: i32 = 0x706f_6d6d;
/// Connections per replica.
const POOL_SIZE: usize = 16;
/// A `replicas` row this much older than its replica's timeout is dropped.
const FORGET_REPLICA_MS: i64 = 10 * REPLICA_TIMEOUT_MS;

/// The error of a failed step `what`, with all the causes in its text (`{e}` shows the
/// server's own message, not just "db error").
fn failed(what: impl std::fmt::Display, e: anyhow::Error) -> anyhow::Error {
    anyhow!("{what}: {e:#}")
}

/// `e` and its causes, as one line of text.
fn chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        text.push_str(": ");
        text.push_str(&c.to_string());
        cause = c.source();
    }
    text
}

async fn query(
    c: &impl GenericClient,
    sql: &str,
    params: &[&(dyn ToSql + Sync)],
) -> Result<Vec<Row>, tokio_postgres::Error> {
    let st = c.prepare_cached(sql).await?;
    c.query(&st, params).await
}

async fn query_opt(
    c: &impl GenericClient,
    sql: &str,
    params: &[&(dyn ToSql + Sync)],
) -> Result<Option<Row>, tokio_postgres::Error> {
    let st = c.prepare_cached(sql).await?;
    c.query_opt(&st, params).await
}

async fn query_one(
    c: &impl GenericClient,
    sql: &str,
    params: &[&(dyn ToSql + Sync)],
) -> Result<Row, tokio_postgres::Error> {
    let st = c.prepare_cached(sql).await?;
    c.query_one(&st, params).await
}

async fn execute(
    c: &impl GenericClient,
    sql: &str,
    params: &[&(dyn ToSql + Sync)],
) -> Result<u64, tokio_postgres::Error> {
    let st = c.prepare_cached(sql).await?;
    c.execute(&st, params).await
}

/// A non-negative `INTEGER` column as `T` (`u32`, `u8`).
fn unsigned<T: TryFrom<i32>>(row: &Row, i: usize) -> anyhow::Result<T> {
    let v: i32 = row.try_get(i)?;
    T::try_from(v)
        .map_err(|_| anyhow!("column {} holds {v}, out of range", row.columns()[i].name()))
}

fn unsigned_opt<T: TryFrom<i32>>(row: &Row, i: usize) -> anyhow::Result<Option<T>> {
    match row.try_get::<_, Option<i32>>(i)? {
        None => Ok(None),
        Some(_) => unsigned(row, i).map(Some),
    }
}

/// `n` as an `INTEGER` parameter.
fn int(n: impl TryInto<i32> + Copy + std::fmt::Display) -> anyhow::Result<i32> {
    n.try_into()
        .map_err(|_| anyhow!("{n} does not fit an INTEGER column"))
}

/// A `LIMIT` or `OFFSET` parameter.
fn bigint(n: usize) -> i64 {
    i64::try_from(n).unwrap_or(i64::MAX)
}

fn to_json(v: &impl serde::Serialize) -> anyhow::Result<String> {
    serde_json::to_string(v).context("encoding a column as JSON")
}

/// Brings the database of `client` to the newest schema, holding [`MIGRATION_LOCK`] so
/// that replicas starting at once migrate it one after the other; returns the version it
/// had.
async fn migrate(client: &mut deadpool_postgres::Client) -> anyhow::Result<usize> {
    let tx = client
        .transaction()
        .await
        .context("starting the migration")?;
    let version: i32 = async {
        tx.execute("SELECT pg_advisory_xact_lock($1)", &[&MIGRATION_LOCK])
            .await?;
        tx.batch_execute("CREATE TABLE IF NOT EXISTS schema_version (version INTEGER NOT NULL)")
            .await?;
        let rows = tx.query("SELECT version FROM schema_version", &[]).await?;
        Ok::<_, anyhow::Error>(match rows.as_slice() {
            [] => {
                tx.execute("INSERT INTO schema_version (version) VALUES (0)", &[])
                    .await?;
                0
            }
            [row] => row.try_get(0)?,
            _ => anyhow::bail!("schema_version has {} rows, not one", rows.len()),
        })
    }
    .await
    .map_err(|e| failed("reading the schema version", e))?;
    let version = usize::try_from(version).unwrap_or(usize::MAX);
    if version > MIGRATIONS.len() {
        anyhow::bail!(
            "the database has schema version {version}, newer than this server's {}",
            MIGRATIONS.len()
        );
    }
    for (i, sql) in MIGRATIONS.iter().enumerate().skip(version) {
        async {
            tx.batch_execute(sql).await?;
            tx.execute("UPDATE schema_version SET version = $1", &[&int(i + 1)?])
                .await?;
            Ok::<_, anyhow::Error>(())
        }
        .await
        .map_err(|e| failed(format!("migrating to schema version {}", i + 1), e))?;
    }
    tx.commit()
        .await
        .map_err(|e| failed("committing the migration", e.into()))?;
    Ok(version)
}

const COLUMNS: &str = "id, env, seed, seats, source, room, status, result, winners, rewards, \
     steps, deadline_ms, created_at_ms, started_at_ms, finished_at_ms, timings, owner";

fn json_col<T: serde::de::DeserializeOwned>(s: Option<String>) -> Option<T> {
    s.and_then(|s| serde_json::from_str(&s).ok())
}

/// A row of [`COLUMNS`]; as with SQLite, a seed or JSON column that does not parse reads
/// as 0 or nothing.
fn record(row: &Row) -> anyhow::Result<MatchRecord> {
    let seed: String = row.try_get(2)?;
    let seats: String = row.try_get(3)?;
    Ok(MatchRecord {
        id: row.try_get(0)?,
        env: row.try_get(1)?,
        seed: seed.parse().unwrap_or(0),
        seats: serde_json::from_str(&seats).unwrap_or_default(),
        source: row.try_get(4)?,
        room: row.try_get(5)?,
        status: row.try_get(6)?,
        result: row.try_get(7)?,
        winners: json_col(row.try_get(8)?),
        rewards: json_col(row.try_get(9)?),
        steps: unsigned_opt(row, 10)?,
        // Stored as SQLite does (`as i64`), so every u64 reads back as written.
        deadline_ms: row.try_get::<_, i64>(11)? as u64,
        created_at_ms: row.try_get(12)?,
        started_at_ms: row.try_get(13)?,
        finished_at_ms: row.try_get(14)?,
        timings: json_col(row.try_get(15)?),
        owner: row.try_get(16)?,
    })
}

fn records(rows: &[Row]) -> anyhow::Result<Vec<MatchRecord>> {
    rows.iter().map(record).collect()
}

const ENTRANT_COLUMNS: &str = "name, kind, agent, version, rating, uncertainty, games, wins, \
     losses, ties, created_at_ms, owner";

fn entrant(row: &Row) -> anyhow::Result<Entrant> {
    let (rating, uncertainty): (f64, f64) = (row.try_get(4)?, row.try_get(5)?);
    Ok(Entrant {
        name: row.try_get(0)?,
        kind: row.try_get(1)?,
        agent: row.try_get(2)?,
        version: row.try_get(3)?,
        rating,
        uncertainty,
        score: rating - 3.0 * uncertainty,
        games: unsigned(row, 6)?,
        wins: unsigned(row, 7)?,
        losses: unsigned(row, 8)?,
        ties: unsigned(row, 9)?,
        created_at_ms: row.try_get(10)?,
        owner: row.try_get(11)?,
    })
}

// Names are ordered bytewise (`COLLATE "C"`), as SQLite orders them, whatever the
// database's collation.

async fn entrants(c: &impl GenericClient) -> anyhow::Result<Vec<Entrant>> {
    let rows = query(
        c,
        &format!(
            "SELECT {ENTRANT_COLUMNS} FROM ladder_entrants
             ORDER BY rating - 3 * uncertainty DESC, name COLLATE \"C\""
        ),
        &[],
    )
    .await?;
    rows.iter().map(entrant).collect()
}

async fn get_entrant(c: &impl GenericClient, name: &str) -> anyhow::Result<Option<Entrant>> {
    let row = query_opt(
        c,
        &format!("SELECT {ENTRANT_COLUMNS} FROM ladder_entrants WHERE name = $1"),
        &[&name],
    )
    .await?;
    row.as_ref().map(entrant).transpose()
}

/// Inserts match `m` run by `replica`; `on_conflict` says what to do when its id exists.
async fn insert_match(
    c: &impl GenericClient,
    m: &MatchRecord,
    replica: &str,
    on_conflict: &str,
) -> anyhow::Result<()> {
    let seats = to_json(&m.seats)?;
    let winners = m.winners.as_ref().map(to_json).transpose()?;
    let rewards = m.rewards.as_ref().map(to_json).transpose()?;
    let steps = m.steps.map(int).transpose()?;
    let timings = m.timings.as_ref().map(|t| t.to_string());
    execute(
        c,
        &format!(
            "INSERT INTO matches ({COLUMNS}, replica) VALUES
             ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15, $16, $17, $18)
             ON CONFLICT (id) {on_conflict}"
        ),
        &[
            &m.id,
            &m.env,
            &m.seed.to_string(),
            &seats,
            &m.source,
            &m.room,
            &m.status,
            &m.result,
            &winners,
            &rewards,
            &steps,
            &(m.deadline_ms as i64),
            &m.created_at_ms,
            &m.started_at_ms,
            &m.finished_at_ms,
            &timings,
            &m.owner,
            &replica,
        ],
    )
    .await?;
    Ok(())
}

/// Writes `rated`'s rating changes, counts and result rows for match `id` in `tx`, from
/// the standings read in it under `FOR UPDATE`: both entrants' rows are locked in name
/// order (the same order on every replica, so two results never wait on each other).
async fn record_rating(
    tx: &impl GenericClient,
    id: &str,
    rated: &Rated,
    at_ms: i64,
) -> anyhow::Result<()> {
    let rows = query(
        tx,
        "SELECT name, rating, uncertainty FROM ladder_entrants
         WHERE name = ANY($1) ORDER BY name COLLATE \"C\" FOR UPDATE",
        &[&rated.sides.as_slice()],
    )
    .await?;
    let mut found = Vec::with_capacity(rows.len());
    for r in &rows {
        let name: String = r.try_get(0)?;
        found.push((
            name,
            Standing {
                rating: r.try_get(1)?,
                uncertainty: r.try_get(2)?,
            },
        ));
    }
    let standing = |name: &str| {
        found
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, s)| *s)
            .ok_or_else(|| anyhow!("ladder entrant {name} does not exist"))
    };
    let before = [standing(&rated.sides[0])?, standing(&rated.sides[1])?];
    let after = (rated.rate)(before, rated.score0);
    for side in 0..2 {
        let (w, l, t) = rated.counts(side);
        execute(
            tx,
            "UPDATE ladder_entrants SET rating = $2, uncertainty = $3, games = games + 1,
                wins = wins + $4, losses = losses + $5, ties = ties + $6
             WHERE name = $1",
            &[
                &rated.sides[side],
                &after[side].rating,
                &after[side].uncertainty,
                &int(w)?,
                &int(l)?,
                &int(t)?,
            ],
        )
        .await?;
        execute(
            tx,
            "INSERT INTO ladder_results (match_id, entrant, side, opponent, score,
                rating_before, uncertainty_before, rating_after, uncertainty_after,
                finished_at_ms)
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10)",
            &[
                &id,
                &rated.sides[side],
                &int(side)?,
                &rated.sides[1 - side],
                &rated.score(side),
                &before[side].rating,
                &before[side].uncertainty,
                &after[side].rating,
                &after[side].uncertainty,
                &at_ms,
            ],
        )
        .await?;
    }
    Ok(())
}

async fn unbook(c: &impl GenericClient, match_id: &str) -> Result<u64, tokio_postgres::Error> {
    execute(
        c,
        "UPDATE ladder_entrants SET booked_match = NULL, booked_by = NULL, booked_at_ms = NULL
         WHERE booked_match = $1",
        &[&match_id],
    )
    .await
}

async fn recent(c: &impl GenericClient, limit: usize) -> anyhow::Result<Vec<RecentMatch>> {
    let rows = query(
        c,
        "SELECT r.match_id, r.entrant, r.opponent, r.score, m.steps, r.finished_at_ms
         FROM ladder_results r JOIN matches m ON m.id = r.match_id
         WHERE r.side = 0 ORDER BY r.seq DESC LIMIT $1",
        &[&bigint(limit)],
    )
    .await?;
    rows.iter()
        .map(|r| {
            Ok(RecentMatch {
                match_id: r.try_get(0)?,
                sides: [r.try_get(1)?, r.try_get(2)?],
                result: super::recent_result(r.try_get(3)?).to_string(),
                steps: unsigned_opt(r, 4)?,
                finished_at_ms: r.try_get(5)?,
            })
        })
        .collect()
}

async fn history(c: &impl GenericClient, name: &str, limit: usize) -> anyhow::Result<Vec<Played>> {
    let rows = query(
        c,
        "SELECT r.match_id, r.side, r.opponent, r.score, r.rating_before,
                r.uncertainty_before, r.rating_after, r.uncertainty_after, m.steps,
                r.finished_at_ms
         FROM ladder_results r JOIN matches m ON m.id = r.match_id
         WHERE r.entrant = $1 ORDER BY r.seq DESC LIMIT $2",
        &[&name, &bigint(limit)],
    )
    .await?;
    rows.iter()
        .map(|r| {
            let id: String = r.try_get(0)?;
            Ok(Played {
                replay: format!("/replays/{id}"),
                match_id: id,
                side: unsigned(r, 1)?,
                opponent: r.try_get(2)?,
                outcome: super::outcome_name(r.try_get(3)?).to_string(),
                rating_before: r.try_get(4)?,
                uncertainty_before: r.try_get(5)?,
                rating_after: r.try_get(6)?,
                uncertainty_after: r.try_get(7)?,
                steps: unsigned_opt(r, 8)?,
                finished_at_ms: r.try_get(9)?,
            })
        })
        .collect()
}

async fn match_count(c: &impl GenericClient) -> anyhow::Result<u64> {
    let row = query_one(c, "SELECT COUNT(*) FROM ladder_results WHERE side = 0", &[]).await?;
    Ok(u64::try_from(row.try_get::<_, i64>(0)?).unwrap_or(0))
}

/// A replica is alive while its `replicas` row is younger than [`REPLICA_TIMEOUT_MS`]:
/// `COL` (a replica's name) is dead when it is NULL, when it is this replica (`$1`) and
/// `$2` says to count it (at its start), or when it has no recent heartbeat (`$3`: the
/// oldest heartbeat that still counts). This replica has just written its own, so it is
/// never dead by that last rule.
const DEAD: &str = "(COL IS NULL OR ($2 AND COL = $1)
     OR NOT EXISTS (SELECT 1 FROM replicas r WHERE r.name = COL AND r.seen_at_ms > $3))";

/// The PostgreSQL database: a pool of connections (closed by [`Postgres::close`]).
#[derive(Clone)]
pub struct Postgres {
    pool: Pool,
    /// The URL without its password, for errors.
    shown: Arc<str>,
    /// How to connect, for the connection that listens for notifications.
    cfg: Arc<tokio_postgres::Config>,
}

impl Postgres {
    /// Opens the database at `url` (`postgres://USER:PASSWORD@HOST:PORT/DB`) and brings it
    /// to this server's schema, as the first replica to start does; a database with a
    /// newer schema is refused. The URL's password is never part of an error.
    pub async fn open(url: &str) -> anyhow::Result<Postgres> {
        let shown: Arc<str> = Location::Postgres(url.to_string()).to_string().into();
        let cfg: tokio_postgres::Config = url
            .parse()
            .map_err(|e| anyhow!("the PostgreSQL URL {shown}: {}", chain(&e)))?;
        let manager = Manager::from_config(
            cfg.clone(),
            NoTls,
            ManagerConfig {
                recycling_method: RecyclingMethod::Fast,
            },
        );
        // Bounded waits: an unreachable server or a pool whose connections all hang fails
        // the call instead of holding it forever.
        let pool = Pool::builder(manager)
            .max_size(POOL_SIZE)
            .runtime(Runtime::Tokio1)
            .create_timeout(Some(Duration::from_secs(10)))
            .wait_timeout(Some(Duration::from_secs(30)))
            .recycle_timeout(Some(Duration::from_secs(5)))
            .build()
            .with_context(|| format!("the connection pool for {shown}"))?;
        let db = Postgres {
            pool,
            shown,
            cfg: Arc::new(cfg),
        };
        let mut client = db.conn().await?;
        migrate(&mut client).await?;
        Ok(db)
    }

    /// A connection from the pool.
    async fn conn(&self) -> anyhow::Result<deadpool_postgres::Client> {
        self.pool.get().await.map_err(|e| match e {
            PoolError::Closed => anyhow!("the database is closed: the server is stopping"),
            PoolError::Backend(e) => {
                anyhow!("connecting to PostgreSQL at {}: {}", self.shown, chain(&e))
            }
            PoolError::Timeout(_) => anyhow!(
                "connecting to PostgreSQL at {}: no connection within the pool's timeout ({e})",
                self.shown
            ),
            e => anyhow!("connecting to PostgreSQL at {}: {e}", self.shown),
        })
    }

    /// Writes the heartbeat of `replica` (its `replicas` row, at `now_ms`), then frees in
    /// one transaction what replicas without a recent heartbeat left, and with `own` (at
    /// its start) what `replica`'s previous run left: their waiting matches become
    /// `expired`, their running ones `aborted`, and their ladder bookings are cleared.
    /// Replicas silent for long are forgotten.
    pub async fn reap(&self, replica: &str, own: bool, now_ms: i64) -> anyhow::Result<()> {
        let mut c = self.conn().await?;
        let alive_after = now_ms - REPLICA_TIMEOUT_MS;
        async {
            execute(
                &c,
                "INSERT INTO replicas (name, seen_at_ms) VALUES ($1, $2)
                 ON CONFLICT (name) DO UPDATE SET seen_at_ms = excluded.seen_at_ms",
                &[&replica, &now_ms],
            )
            .await?;
            let tx = c.transaction().await?;
            execute(&tx, "SELECT pg_advisory_xact_lock($1)", &[&REAP_LOCK]).await?;
            execute(
                &tx,
                &format!(
                    "UPDATE matches SET status =
                        CASE status WHEN 'waiting' THEN 'expired' ELSE 'aborted' END
                     WHERE status IN ('waiting', 'running') AND {}",
                    DEAD.replace("COL", "matches.replica")
                ),
                &[&replica, &own, &alive_after],
            )
            .await?;
            execute(
                &tx,
                &format!(
                    "UPDATE ladder_entrants
                     SET booked_match = NULL, booked_by = NULL, booked_at_ms = NULL
                     WHERE booked_match IS NOT NULL AND {}",
                    DEAD.replace("COL", "ladder_entrants.booked_by")
                ),
                &[&replica, &own, &alive_after],
            )
            .await?;
            for table in ["act_sessions", "quota_holds"] {
                execute(
                    &tx,
                    &format!(
                        "DELETE FROM {table} WHERE {}",
                        DEAD.replace("COL", &format!("{table}.replica"))
                    ),
                    &[&replica, &own, &alive_after],
                )
                .await?;
            }
            execute(
                &tx,
                "DELETE FROM replicas WHERE seen_at_ms < $1",
                &[&(now_ms - FORGET_REPLICA_MS)],
            )
            .await?;
            tx.commit().await?;
            Ok(())
        }
        .await
        .map_err(|e| failed(format!("reaping (replica {replica})"), e))
    }

    /// Drops the heartbeat of `replica` (the others take it for gone at once), then closes
    /// the pool: calls made afterwards fail. Closing twice does nothing.
    pub async fn close(&self, replica: &str) -> anyhow::Result<()> {
        if self.pool.is_closed() {
            return Ok(());
        }
        let dropped = async {
            let c = self.conn().await?;
            execute(&c, "DELETE FROM replicas WHERE name = $1", &[&replica])
                .await
                .map_err(|e| failed(format!("dropping replica {replica}'s heartbeat"), e.into()))
        }
        .await;
        self.pool.close();
        dropped.map(drop)
    }

    /// Writes match `m` run by `replica`, or updates its status, seats, start time and
    /// replica when it exists.
    pub async fn upsert_match(&self, m: MatchRecord, replica: &str) -> anyhow::Result<()> {
        let c = self.conn().await?;
        insert_match(
            &c,
            &m,
            replica,
            "DO UPDATE SET status = excluded.status, seats = excluded.seats,
                started_at_ms = excluded.started_at_ms, replica = excluded.replica",
        )
        .await
        .map_err(|e| failed(format!("writing match {}", m.id), e))
    }

    /// Writes match `m` run by `replica` unless a row with its id exists.
    pub async fn ensure_match(&self, m: MatchRecord, replica: &str) -> anyhow::Result<()> {
        let c = self.conn().await?;
        insert_match(&c, &m, replica, "DO NOTHING")
            .await
            .map_err(|e| failed(format!("writing match {}", m.id), e))
    }

    /// Records how match `id` ended, its replay and, with `rated`, its rating changes
    /// (an entrant that does not exist fails it all), and frees its bookings: one
    /// transaction.
    pub async fn finish_match(
        &self,
        id: &str,
        f: Finished,
        rated: Option<Rated>,
    ) -> anyhow::Result<()> {
        let mut c = self.conn().await?;
        async {
            let tx = c.transaction().await?;
            execute(
                &tx,
                "UPDATE matches SET status = 'finished', result = $2, winners = $3,
                    rewards = $4, steps = $5, finished_at_ms = $6, timings = $7
                 WHERE id = $1",
                &[
                    &id,
                    &f.result,
                    &to_json(&f.winners)?,
                    &to_json(&f.rewards)?,
                    &int(f.steps)?,
                    &f.finished_at_ms,
                    &f.timings.to_string(),
                ],
            )
            .await?;
            execute(
                &tx,
                "INSERT INTO replays (match_id, replay) VALUES ($1, $2)
                 ON CONFLICT (match_id) DO UPDATE SET replay = excluded.replay",
                &[&id, &f.replay_json],
            )
            .await?;
            if let Some(rated) = &rated {
                record_rating(&tx, id, rated, f.finished_at_ms).await?;
            }
            unbook(&tx, id).await?;
            tx.commit().await?;
            Ok(())
        }
        .await
        .map_err(|e| failed(format!("recording the result of match {id}"), e))
    }

    /// Sets the status of match `id` and frees its bookings, in one transaction.
    pub async fn set_status(&self, id: &str, status: &str) -> anyhow::Result<()> {
        let mut c = self.conn().await?;
        async {
            let tx = c.transaction().await?;
            execute(
                &tx,
                "UPDATE matches SET status = $2 WHERE id = $1",
                &[&id, &status],
            )
            .await?;
            unbook(&tx, id).await?;
            tx.commit().await?;
            Ok(())
        }
        .await
        .map_err(|e| failed(format!("setting match {id} {status}"), e))
    }

    /// Up to `limit` matches after skipping `offset`, most recently created first (the
    /// later written first among those created at the same millisecond).
    pub async fn list_matches(
        &self,
        limit: usize,
        offset: usize,
    ) -> anyhow::Result<Vec<MatchRecord>> {
        let c = self.conn().await?;
        async {
            let rows = query(
                &c,
                &format!(
                    "SELECT {COLUMNS} FROM matches ORDER BY created_at_ms DESC, seq DESC
                     LIMIT $1 OFFSET $2"
                ),
                &[&bigint(limit), &bigint(offset)],
            )
            .await?;
            records(&rows)
        }
        .await
        .map_err(|e| failed("listing matches", e))
    }

    /// Match `id`, if there is one.
    pub async fn get_match(&self, id: &str) -> anyhow::Result<Option<MatchRecord>> {
        let c = self.conn().await?;
        async {
            let row = query_opt(
                &c,
                &format!("SELECT {COLUMNS} FROM matches WHERE id = $1"),
                &[&id],
            )
            .await?;
            row.as_ref().map(record).transpose()
        }
        .await
        .map_err(|e| failed(format!("reading match {id}"), e))
    }

    /// The replay JSON of match `id`, once it has finished.
    pub async fn get_replay(&self, id: &str) -> anyhow::Result<Option<String>> {
        let c = self.conn().await?;
        async {
            let row =
                query_opt(&c, "SELECT replay FROM replays WHERE match_id = $1", &[&id]).await?;
            Ok(row.map(|r| r.try_get(0)).transpose()?)
        }
        .await
        .map_err(|e| failed(format!("reading the replay of match {id}"), e))
    }

    /// Deletes the expired matches created before `before_ms` that no replay or ladder
    /// result refers to; how many.
    pub async fn purge_expired(&self, before_ms: i64) -> anyhow::Result<usize> {
        let c = self.conn().await?;
        let n = execute(
            &c,
            "DELETE FROM matches WHERE status = 'expired' AND created_at_ms < $1
                AND NOT EXISTS (SELECT 1 FROM replays WHERE match_id = matches.id)
                AND NOT EXISTS (SELECT 1 FROM ladder_results WHERE match_id = matches.id)",
            &[&before_ms],
        )
        .await
        .map_err(|e| failed("deleting expired matches", e.into()))?;
        Ok(usize::try_from(n).unwrap_or(usize::MAX))
    }

    /// Every entrant, best conservative score first.
    pub async fn entrants(&self) -> anyhow::Result<Vec<Entrant>> {
        let c = self.conn().await?;
        entrants(&c)
            .await
            .map_err(|e| failed("reading the ladder's entrants", e))
    }

    /// Entrant `name` and its last `limit` ladder matches, most recent first, read in one
    /// snapshot.
    pub async fn entrant(
        &self,
        name: &str,
        limit: usize,
    ) -> anyhow::Result<Option<(Entrant, Vec<Played>)>> {
        let mut c = self.conn().await?;
        async {
            let tx = snapshot(&mut c).await?;
            let Some(e) = get_entrant(&tx, name).await? else {
                return Ok(None);
            };
            let played = history(&tx, name, limit).await?;
            tx.commit().await?;
            Ok(Some((e, played)))
        }
        .await
        .map_err(|e| failed(format!("reading ladder entrant {name}"), e))
    }

    /// The leaderboard with the last `limit` matches, read in one snapshot.
    pub async fn leaderboard(&self, limit: usize) -> anyhow::Result<Leaderboard> {
        let mut c = self.conn().await?;
        async {
            let tx = snapshot(&mut c).await?;
            let board = Leaderboard {
                entrants: entrants(&tx).await?,
                recent: recent(&tx, limit).await?,
                matches: match_count(&tx).await?,
            };
            tx.commit().await?;
            Ok(board)
        }
        .await
        .map_err(|e| failed("reading the leaderboard", e))
    }

    /// Adds the hosted entrants of `new` that do not exist yet, at standing `r`.
    pub async fn ensure_hosted(
        &self,
        new: Vec<NewHosted>,
        r: Standing,
        now_ms: i64,
    ) -> anyhow::Result<()> {
        let mut c = self.conn().await?;
        async {
            let tx = c.transaction().await?;
            for h in &new {
                execute(
                    &tx,
                    "INSERT INTO ladder_entrants
                        (name, kind, agent, version, rating, uncertainty, created_at_ms)
                     VALUES ($1, $2, $3, $4, $5, $6, $7) ON CONFLICT DO NOTHING",
                    &[
                        &h.name,
                        &HOSTED,
                        &h.agent,
                        &h.version,
                        &r.rating,
                        &r.uncertainty,
                        &now_ms,
                    ],
                )
                .await?;
            }
            tx.commit().await?;
            Ok(())
        }
        .await
        .map_err(|e| failed("adding the hosted ladder entrants", e))
    }

    /// Adds remote entrant `name` of `owner` at standing `r` with the hash of its token,
    /// unless the name or the hash is taken or `owner` already has `limit` entrants: the
    /// count is taken under an advisory lock of the owner, so replicas adding for the same
    /// owner at once count one after the other.
    pub async fn add_entrant(
        &self,
        name: &str,
        what: NewEntrant<'_>,
        owner: &str,
        limit: usize,
        r: Standing,
        now_ms: i64,
    ) -> anyhow::Result<Added> {
        let mut c = self.conn().await?;
        async {
            let tx = c.transaction().await?;
            execute(
                &tx,
                "SELECT pg_advisory_xact_lock($1, hashtext($2))",
                &[&OWNER_LOCKS, &owner],
            )
            .await?;
            let owned: i64 = query_one(
                &tx,
                "SELECT COUNT(*) FROM ladder_entrants WHERE owner = $1",
                &[&owner],
            )
            .await?
            .try_get(0)?;
            if usize::try_from(owned).unwrap_or(usize::MAX) >= limit {
                tx.rollback().await?;
                return Ok(Added::OverLimit);
            }
            let n = execute(
                &tx,
                "INSERT INTO ladder_entrants
                    (name, kind, token_hash, agent, rating, uncertainty, created_at_ms, owner)
                 VALUES ($1, $2, $3, $4, $5, $6, $7, $8) ON CONFLICT DO NOTHING",
                &[
                    &name,
                    &what.kind,
                    &what.token_hash,
                    &what.agent,
                    &r.rating,
                    &r.uncertainty,
                    &now_ms,
                    &owner,
                ],
            )
            .await?;
            tx.commit().await?;
            Ok(if n == 1 { Added::Added } else { Added::Taken })
        }
        .await
        .map_err(|e| failed(format!("adding {} ladder entrant {name}", what.kind), e))
    }

    /// The remote entrants' (token hash, name).
    pub async fn token_hashes(&self) -> anyhow::Result<Vec<(String, String)>> {
        let c = self.conn().await?;
        async {
            let rows = query(
                &c,
                "SELECT token_hash, name FROM ladder_entrants WHERE token_hash IS NOT NULL",
                &[],
            )
            .await?;
            rows.iter()
                .map(|r| Ok((r.try_get(0)?, r.try_get(1)?)))
                .collect::<anyhow::Result<_>>()
        }
        .await
        .map_err(|e| failed("reading the ladder's token hashes", e))
    }

    /// Books entrants `names` for match `match_id` on `replica`, both or neither: the rows
    /// of those not booked are locked, skipping any another transaction holds (a replica
    /// booking or rating it now), and booked only if both came back; whether it did.
    pub async fn book(
        &self,
        match_id: &str,
        names: &[String; 2],
        replica: &str,
        now_ms: i64,
    ) -> anyhow::Result<bool> {
        let mut c = self.conn().await?;
        async {
            let tx = c.transaction().await?;
            let free = query(
                &tx,
                "SELECT name FROM ladder_entrants
                 WHERE name = ANY($1) AND booked_match IS NULL
                 ORDER BY name COLLATE \"C\" FOR UPDATE SKIP LOCKED",
                &[&names.as_slice()],
            )
            .await?;
            if free.len() != 2 {
                tx.rollback().await?;
                return Ok(false);
            }
            execute(
                &tx,
                "UPDATE ladder_entrants SET booked_match = $1, booked_by = $2, booked_at_ms = $3
                 WHERE name = ANY($4)",
                &[&match_id, &replica, &now_ms, &names.as_slice()],
            )
            .await?;
            tx.commit().await?;
            Ok(true)
        }
        .await
        .map_err(|e| {
            failed(
                format!("booking {} and {} for match {match_id}", names[0], names[1]),
                e,
            )
        })
    }

    /// The entrants booked for a match now, on any replica.
    pub async fn booked(&self) -> anyhow::Result<Vec<String>> {
        let c = self.conn().await?;
        async {
            let rows = query(
                &c,
                "SELECT name FROM ladder_entrants WHERE booked_match IS NOT NULL
                 ORDER BY name COLLATE \"C\"",
                &[],
            )
            .await?;
            Ok(rows
                .iter()
                .map(|r| r.try_get(0))
                .collect::<Result<_, _>>()?)
        }
        .await
        .map_err(|e| failed("reading the ladder's bookings", e))
    }

    /// The ladder's entrants, results (in the order written) and matches, read in one
    /// snapshot (`REPEATABLE READ`): one moment of a running system.
    pub async fn ladder_snapshot(&self) -> anyhow::Result<LadderSnapshot> {
        let mut c = self.conn().await?;
        async {
            let tx = snapshot(&mut c).await?;
            let rows = query(
                &tx,
                "SELECT match_id, entrant, side, opponent, score, rating_before,
                        uncertainty_before, rating_after, uncertainty_after
                 FROM ladder_results ORDER BY seq",
                &[],
            )
            .await?;
            let results = rows
                .iter()
                .map(|r| {
                    Ok(ResultRow {
                        match_id: r.try_get(0)?,
                        entrant: r.try_get(1)?,
                        side: unsigned(r, 2)?,
                        opponent: r.try_get(3)?,
                        score: r.try_get(4)?,
                        before: Standing {
                            rating: r.try_get(5)?,
                            uncertainty: r.try_get(6)?,
                        },
                        after: Standing {
                            rating: r.try_get(7)?,
                            uncertainty: r.try_get(8)?,
                        },
                    })
                })
                .collect::<anyhow::Result<_>>()?;
            let rows = query(
                &tx,
                "SELECT id, status FROM matches WHERE source = 'ladder' ORDER BY seq",
                &[],
            )
            .await?;
            let ladder_matches = rows
                .iter()
                .map(|r| Ok((r.try_get(0)?, r.try_get(1)?)))
                .collect::<anyhow::Result<_>>()?;
            let entrants = entrants(&tx).await?;
            tx.commit().await?;
            Ok(LadderSnapshot {
                entrants,
                results,
                ladder_matches,
            })
        }
        .await
        .map_err(|e| failed("reading the ladder", e))
    }

    /// Adds key `name` with hash `key_hash`; `false` if the name is taken (a taken hash
    /// is an error).
    pub async fn insert_key(
        &self,
        name: &str,
        key_hash: &str,
        origin: &str,
        now_ms: i64,
    ) -> anyhow::Result<bool> {
        let c = self.conn().await?;
        let n = execute(
            &c,
            "INSERT INTO api_keys (name, key_hash, origin, created_at_ms)
             VALUES ($1, $2, $3, $4) ON CONFLICT (name) DO NOTHING",
            &[&name, &key_hash, &origin, &now_ms],
        )
        .await
        .map_err(|e| failed(format!("adding key {name}"), e.into()))?;
        Ok(n == 1)
    }

    /// Revokes key `name`; `false` if there is no unrevoked key of that name.
    pub async fn revoke_key(&self, name: &str, now_ms: i64) -> anyhow::Result<bool> {
        let c = self.conn().await?;
        let n = execute(
            &c,
            "UPDATE api_keys SET revoked_at_ms = $2 WHERE name = $1 AND revoked_at_ms IS NULL",
            &[&name, &now_ms],
        )
        .await
        .map_err(|e| failed(format!("revoking key {name}"), e.into()))?;
        Ok(n == 1)
    }

    /// Every key, by name.
    pub async fn list_keys(&self) -> anyhow::Result<Vec<KeyInfo>> {
        let c = self.conn().await?;
        async {
            let rows = query(
                &c,
                "SELECT name, origin, created_at_ms, revoked_at_ms, permissions FROM api_keys
                 ORDER BY name COLLATE \"C\"",
                &[],
            )
            .await?;
            rows.iter()
                .map(|r| {
                    Ok(KeyInfo {
                        name: r.try_get(0)?,
                        origin: r.try_get(1)?,
                        created_at_ms: r.try_get(2)?,
                        revoked_at_ms: r.try_get(3)?,
                        permissions: super::permission_list(r.try_get(4)?),
                    })
                })
                .collect::<anyhow::Result<_>>()
        }
        .await
        .map_err(|e| failed("listing keys", e))
    }

    /// Sets the permissions of unrevoked key `name`; `false` if there is none.
    pub async fn set_key_permissions(&self, name: &str, permissions: &str) -> anyhow::Result<bool> {
        let c = self.conn().await?;
        let n = execute(
            &c,
            "UPDATE api_keys SET permissions = $2 WHERE name = $1 AND revoked_at_ms IS NULL",
            &[&name, &permissions],
        )
        .await
        .map_err(|e| failed(format!("setting the permissions of key {name}"), e.into()))?;
        Ok(n == 1)
    }

    /// The permissions of unrevoked key `name` (empty for none, or no such key).
    pub async fn key_permissions(&self, name: &str) -> anyhow::Result<String> {
        let c = self.conn().await?;
        async {
            let row = query_opt(
                &c,
                "SELECT permissions FROM api_keys WHERE name = $1 AND revoked_at_ms IS NULL",
                &[&name],
            )
            .await?;
            Ok(row.map(|r| r.try_get(0)).transpose()?.unwrap_or_default())
        }
        .await
        .map_err(|e| failed(format!("reading the permissions of key {name}"), e))
    }

    /// The name of the unrevoked key whose hash is `key_hash`.
    pub async fn key_name(&self, key_hash: &str) -> anyhow::Result<Option<String>> {
        let c = self.conn().await?;
        async {
            let row = query_opt(
                &c,
                "SELECT name FROM api_keys WHERE key_hash = $1 AND revoked_at_ms IS NULL",
                &[&key_hash],
            )
            .await?;
            Ok(row.map(|r| r.try_get(0)).transpose()?)
        }
        .await
        .map_err(|e| failed("looking up a key", e))
    }

    /// Claims `/act` session `key` for `replica`: `None` when it holds it now (new, its
    /// own, or left by a replica without a recent heartbeat), else the replica holding it.
    pub async fn claim_session(
        &self,
        key: &str,
        replica: &str,
        now_ms: i64,
    ) -> anyhow::Result<Option<String>> {
        let c = self.conn().await?;
        let alive_after = now_ms - REPLICA_TIMEOUT_MS;
        async {
            let claimed = query_opt(
                &c,
                "INSERT INTO act_sessions (key, replica, claimed_at_ms) VALUES ($1, $2, $3)
                 ON CONFLICT (key) DO UPDATE
                    SET replica = excluded.replica, claimed_at_ms = excluded.claimed_at_ms
                 WHERE act_sessions.replica = excluded.replica
                    OR NOT EXISTS (SELECT 1 FROM replicas r
                        WHERE r.name = act_sessions.replica AND r.seen_at_ms > $4)
                 RETURNING replica",
                &[&key, &replica, &now_ms, &alive_after],
            )
            .await?;
            if claimed.is_some() {
                return Ok(None);
            }
            let holder = query_opt(
                &c,
                "SELECT replica FROM act_sessions WHERE key = $1",
                &[&key],
            )
            .await?
            .map(|r| r.try_get::<_, String>(0))
            .transpose()?;
            // Given up meanwhile: another try would take it; say who had it.
            Ok(Some(
                holder.unwrap_or_else(|| "another replica".to_string()),
            ))
        }
        .await
        .map_err(|e: anyhow::Error| failed("claiming a session", e))
    }

    /// Drops the session claims of `replica` made before `before_ms` but those in `live`.
    pub async fn keep_sessions(
        &self,
        replica: &str,
        live: Vec<String>,
        before_ms: i64,
    ) -> anyhow::Result<()> {
        let c = self.conn().await?;
        execute(
            &c,
            "DELETE FROM act_sessions
             WHERE replica = $1 AND NOT (key = ANY($2)) AND claimed_at_ms < $3",
            &[&replica, &live, &before_ms],
        )
        .await
        .map(drop)
        .map_err(|e| failed("dropping ended sessions' claims", e.into()))
    }

    /// Takes a place of quota `resource` for `owner` unless the live replicas' places
    /// number `limit` already (counted under the owner's advisory lock, so two replicas
    /// cannot both take the last one): its id, or `None` when full.
    pub async fn hold(
        &self,
        owner: &str,
        resource: &str,
        limit: usize,
        replica: &str,
        now_ms: i64,
    ) -> anyhow::Result<Option<i64>> {
        let mut c = self.conn().await?;
        let alive_after = now_ms - REPLICA_TIMEOUT_MS;
        async {
            let tx = c.transaction().await?;
            execute(
                &tx,
                "SELECT pg_advisory_xact_lock($1, hashtext($2))",
                &[&OWNER_LOCKS, &owner],
            )
            .await?;
            let held: i64 = query_one(
                &tx,
                "SELECT COUNT(*) FROM quota_holds h WHERE owner = $1 AND resource = $2
                    AND EXISTS (SELECT 1 FROM replicas r
                        WHERE r.name = h.replica AND r.seen_at_ms > $3)",
                &[&owner, &resource, &alive_after],
            )
            .await?
            .try_get(0)?;
            if held as u64 >= limit as u64 {
                return Ok(None);
            }
            let id: i64 = query_one(
                &tx,
                "INSERT INTO quota_holds (owner, resource, replica, taken_at_ms)
                 VALUES ($1, $2, $3, $4) RETURNING id",
                &[&owner, &resource, &replica, &now_ms],
            )
            .await?
            .try_get(0)?;
            tx.commit().await?;
            Ok(Some(id))
        }
        .await
        .map_err(|e: anyhow::Error| failed(format!("taking a {resource} place"), e))
    }

    /// Moves quota place `id` to `resource`.
    pub async fn move_hold(&self, id: i64, resource: &str) -> anyhow::Result<()> {
        let c = self.conn().await?;
        execute(
            &c,
            "UPDATE quota_holds SET resource = $2 WHERE id = $1",
            &[&id, &resource],
        )
        .await
        .map(drop)
        .map_err(|e| failed("moving a quota place", e.into()))
    }

    /// Gives quota place `id` back.
    pub async fn release_hold(&self, id: i64) -> anyhow::Result<()> {
        let c = self.conn().await?;
        execute(&c, "DELETE FROM quota_holds WHERE id = $1", &[&id])
            .await
            .map(drop)
            .map_err(|e| failed("giving a quota place back", e.into()))
    }

    /// Stores policy `p` and notifies every replica (at the commit).
    pub async fn put_policy(&self, p: super::StoredPolicy, now_ms: i64) -> anyhow::Result<()> {
        let mut c = self.conn().await?;
        async {
            let tx = c.transaction().await?;
            execute(
                &tx,
                "INSERT INTO policies (name, version, onnx, stored_at_ms) VALUES ($1, $2, $3, $4)
                 ON CONFLICT (name) DO UPDATE SET version = excluded.version,
                    onnx = excluded.onnx, stored_at_ms = excluded.stored_at_ms",
                &[&p.name, &p.version, &p.onnx, &now_ms],
            )
            .await?;
            execute(&tx, "SELECT pg_notify($1, $2)", &[&POLICY_CHANNEL, &p.name]).await?;
            tx.commit().await
        }
        .await
        .map_err(|e| failed(format!("storing policy {}", p.name), e.into()))
    }

    /// The stored policies' (name, version), by name.
    pub async fn policy_versions(&self) -> anyhow::Result<Vec<(String, String)>> {
        let c = self.conn().await?;
        let rows = query(&c, "SELECT name, version FROM policies ORDER BY name", &[])
            .await
            .map_err(|e| failed("listing the stored policies", e.into()))?;
        rows.iter()
            .map(|r| Ok((r.try_get(0)?, r.try_get(1)?)))
            .collect()
    }

    /// Stored policy `name`.
    pub async fn policy(&self, name: &str) -> anyhow::Result<Option<super::StoredPolicy>> {
        let c = self.conn().await?;
        let row = query_opt(
            &c,
            "SELECT name, version, onnx FROM policies WHERE name = $1",
            &[&name],
        )
        .await
        .map_err(|e| failed(format!("reading policy {name}"), e.into()))?;
        row.map(|r| {
            Ok(super::StoredPolicy {
                name: r.try_get(0)?,
                version: r.try_get(1)?,
                onnx: r.try_get(2)?,
            })
        })
        .transpose()
    }

    /// A channel that yields when a replica stores a policy, and after each (re)connect of
    /// the listening connection (what was stored meanwhile is looked for then). The
    /// connection is its own (a pooled one cannot wait on notifications) and reconnects
    /// with back-off until the receiver is dropped.
    pub async fn policy_changes(&self) -> anyhow::Result<tokio::sync::mpsc::Receiver<()>> {
        let (tx, rx) = tokio::sync::mpsc::channel(1);
        let (cfg, shown) = (self.cfg.clone(), self.shown.clone());
        tokio::spawn(async move {
            let mut backoff =
                crate::faults::Backoff::new(Duration::from_millis(500), Duration::from_secs(30));
            while !tx.is_closed() {
                match listen(&cfg, &tx).await {
                    Ok(()) => backoff.reset(),
                    Err(e) => tracing::warn!(
                        "policy notifications from {shown}: {}; reconnecting",
                        chain(&e)
                    ),
                }
                tokio::time::sleep(backoff.next_wait()).await;
            }
        });
        Ok(rx)
    }

    /// Runs `sql` (tests that need a row the server would never write).
    #[cfg(test)]
    pub async fn execute(&self, sql: &str) -> anyhow::Result<()> {
        let c = self.conn().await?;
        c.batch_execute(sql)
            .await
            .map_err(|e| failed("running SQL", e.into()))
    }
}

/// Listens on [`POLICY_CHANNEL`] over a connection of its own, passing each notification
/// to `tx`, until the connection ends or `tx`'s receiver is dropped.
async fn listen(
    cfg: &tokio_postgres::Config,
    tx: &tokio::sync::mpsc::Sender<()>,
) -> Result<(), tokio_postgres::Error> {
    let (client, mut connection) = cfg.connect(NoTls).await?;
    let (heard, mut hear) = tokio::sync::mpsc::unbounded_channel();
    // The connection delivers notifications only while it is polled.
    let driver = tokio::spawn(async move {
        loop {
            match std::future::poll_fn(|cx| connection.poll_message(cx)).await {
                Some(Ok(tokio_postgres::AsyncMessage::Notification(_))) => {
                    let _ = heard.send(());
                }
                Some(Ok(_)) => {}
                Some(Err(e)) => return Err(e),
                None => return Ok(()),
            }
        }
    });
    client
        .batch_execute(&format!("LISTEN {POLICY_CHANNEL}"))
        .await?;
    let _ = tx.try_send(());
    while hear.recv().await.is_some() {
        if tx.is_closed() {
            break;
        }
        // A full channel already has a look coming.
        let _ = tx.try_send(());
    }
    drop(client);
    driver.await.unwrap_or(Ok(()))
}

/// A read-only `REPEATABLE READ` transaction: every read in it sees one moment.
async fn snapshot(
    c: &mut deadpool_postgres::Client,
) -> Result<deadpool_postgres::Transaction<'_>, tokio_postgres::Error> {
    c.build_transaction()
        .isolation_level(IsolationLevel::RepeatableRead)
        .read_only(true)
        .start()
        .await
}

/// `url` with its database (the path) replaced by `db`; its query string is kept.
fn with_database(url: &str, db: &str) -> anyhow::Result<String> {
    let start = url
        .find("://")
        .map(|s| s + 3)
        .ok_or_else(|| anyhow!("{}: not a postgres:// URL", Location::Postgres(url.into())))?;
    let rest = &url[start..];
    let host_end = start + rest.find(['/', '?']).unwrap_or(rest.len());
    let path_end = host_end + url[host_end..].find('?').unwrap_or(url.len() - host_end);
    Ok(format!("{}/{db}{}", &url[..host_end], &url[path_end..]))
}

/// A connection to the server of `admin_url` (a URL of its `postgres` database), with
/// the task that drives it (done once the client is dropped).
async fn admin(
    admin_url: &str,
) -> anyhow::Result<(tokio_postgres::Client, tokio::task::JoinHandle<()>, String)> {
    let shown = Location::Postgres(admin_url.to_string()).to_string();
    let cfg: tokio_postgres::Config = admin_url
        .parse()
        .map_err(|e| anyhow!("the PostgreSQL URL {shown}: {}", chain(&e)))?;
    let (client, connection) = cfg
        .connect(NoTls)
        .await
        .map_err(|e| anyhow!("connecting to PostgreSQL at {shown}: {}", chain(&e)))?;
    let task = tokio::spawn(async move {
        let _ = connection.await;
    });
    Ok((client, task, shown))
}

/// The prefix of the databases [`scratch_database`] makes (and the only ones
/// [`drop_scratch_database`] drops).
const SCRATCH: &str = "pommer_test_";

/// Creates an empty database `pommer_test_<uuid>` on the server of `admin_url` (a URL of
/// its `postgres` database) and returns its URL: each test gets its own database.
#[doc(hidden)]
pub async fn scratch_database(admin_url: &str) -> anyhow::Result<String> {
    let (client, task, shown) = admin(admin_url).await?;
    let name = format!("{SCRATCH}{}", uuid::Uuid::new_v4().simple());
    client
        .batch_execute(&format!("CREATE DATABASE {name}"))
        .await
        .map_err(|e| anyhow!("creating database {name} at {shown}: {}", chain(&e)))?;
    drop(client);
    let _ = task.await;
    with_database(admin_url, &name)
}

/// Drops the database of `url`, made by [`scratch_database`] on the server of
/// `admin_url`, ending its connections first (each takes about 8 MB of the cluster's
/// disk). A database not named `pommer_test_...` is refused.
#[doc(hidden)]
pub async fn drop_scratch_database(admin_url: &str, url: &str) -> anyhow::Result<()> {
    let cfg: tokio_postgres::Config = url.parse().map_err(|e| {
        anyhow!(
            "the PostgreSQL URL {}: {}",
            Location::Postgres(url.to_string()),
            chain(&e)
        )
    })?;
    let name = cfg.get_dbname().unwrap_or_default().to_string();
    let hex = name.strip_prefix(SCRATCH).unwrap_or_default();
    if hex.is_empty() || !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
        anyhow::bail!("{name:?} is not a scratch database ({SCRATCH}...): not dropped");
    }
    let (client, task, shown) = admin(admin_url).await?;
    client
        .batch_execute(&format!("DROP DATABASE IF EXISTS {name} WITH (FORCE)"))
        .await
        .map_err(|e| anyhow!("dropping database {name} at {shown}: {}", chain(&e)))?;
    drop(client);
    let _ = task.await;
    Ok(())
}

/// The URL of the test cluster's `postgres` database (`POMMER_TEST_POSTGRES`, which
/// `tools/pg.sh start` prints); without it the test fails, never skips.
#[doc(hidden)]
pub fn test_admin_url() -> String {
    std::env::var("POMMER_TEST_POSTGRES").unwrap_or_else(|_| {
        panic!(
            "POMMER_TEST_POSTGRES is not set: start the test cluster with \
             `eval \"$(bash tools/pg.sh start)\"` (what .ci/run does)"
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::db::{now_ms, Db, REMOTE};

    /// A remote entrant's row with token hash `h`.
    fn remote(h: &str) -> NewEntrant<'_> {
        NewEntrant {
            kind: REMOTE,
            token_hash: Some(h),
            agent: None,
        }
    }

    /// A fresh database in the test cluster.
    async fn fresh() -> String {
        scratch_database(&test_admin_url()).await.unwrap()
    }

    fn running(id: &str, status: &str) -> MatchRecord {
        MatchRecord {
            id: id.into(),
            env: "PommeTeamCompetition-v0".into(),
            seed: u64::MAX - 1,
            seats: vec!["simple".into(); 4],
            source: "ladder".into(),
            room: None,
            status: status.into(),
            result: None,
            winners: None,
            rewards: None,
            steps: None,
            deadline_ms: u64::MAX,
            created_at_ms: 5,
            started_at_ms: None,
            finished_at_ms: None,
            timings: None,
            owner: None,
        }
    }

    fn hosted(name: &str) -> NewHosted {
        NewHosted {
            name: name.into(),
            agent: "simple".into(),
            version: "1".into(),
        }
    }

    const INITIAL: Standing = Standing {
        rating: 25.0,
        uncertainty: 8.0,
    };

    #[test]
    fn scratch_urls_replace_the_database_only() {
        assert_eq!(
            with_database("postgres://pommer@127.0.0.1:5/postgres", "t").unwrap(),
            "postgres://pommer@127.0.0.1:5/t"
        );
        assert_eq!(
            with_database("postgres://u:p@h/postgres?sslmode=disable", "t").unwrap(),
            "postgres://u:p@h/t?sslmode=disable"
        );
        assert_eq!(
            with_database("postgresql://h", "t").unwrap(),
            "postgresql://h/t"
        );
        assert_eq!(
            with_database("postgres://h?x=1", "t").unwrap(),
            "postgres://h/t?x=1"
        );
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 4)]
    async fn replicas_migrate_once_and_a_newer_schema_is_refused() {
        let url = fresh().await;
        // Replicas starting at once: the advisory lock has them migrate one at a time.
        let opens = (0..6).map(|_| {
            let url = url.clone();
            tokio::spawn(async move { Postgres::open(&url).await.map(drop) })
        });
        for o in opens {
            o.await.unwrap().unwrap();
        }
        let db = Postgres::open(&url).await.unwrap();
        db.execute("UPDATE schema_version SET version = 99")
            .await
            .unwrap();
        let e = Postgres::open(&url).await.err().unwrap().to_string();
        assert_eq!(
            e,
            format!(
                "the database has schema version 99, newer than this server's {}",
                MIGRATIONS.len()
            )
        );
    }

    #[tokio::test]
    async fn errors_name_the_server_but_not_the_password() {
        let e = Postgres::open("postgres://u:secret@127.0.0.1:1/db")
            .await
            .err()
            .unwrap();
        let e = format!("{e:#}");
        assert!(
            e.starts_with("connecting to PostgreSQL at postgres://u:***@127.0.0.1:1/db: "),
            "{e}"
        );
        assert!(!e.contains("secret"), "{e}");
        // A database error says what failed and the server's own words.
        let db = Postgres::open(&fresh().await).await.unwrap();
        let e = db.execute("SELECT nope").await.err().unwrap().to_string();
        assert!(e.contains("running SQL") && e.contains("nope"), "{e}");
        db.close("r").await.unwrap();
        let e = db.get_match("m").await.err().unwrap().to_string();
        assert_eq!(e, "the database is closed: the server is stopping");
        db.close("r").await.unwrap();
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 4)]
    async fn a_silent_replica_is_reaped_by_the_others() {
        let url = fresh().await;
        let (a, b) = (
            Postgres::open(&url).await.unwrap(),
            Postgres::open(&url).await.unwrap(),
        );
        let t = 1_000_000;
        a.reap("a", true, t).await.unwrap();
        b.reap("b", true, t).await.unwrap();
        a.ensure_hosted(
            vec![hosted("x"), hosted("y"), hosted("z"), hosted("w")],
            INITIAL,
            t,
        )
        .await
        .unwrap();
        a.upsert_match(running("wa", "waiting"), "a").await.unwrap();
        a.upsert_match(running("ra", "running"), "a").await.unwrap();
        b.upsert_match(running("rb", "running"), "b").await.unwrap();
        assert!(a
            .book("ra", &["x".into(), "y".into()], "a", t)
            .await
            .unwrap());
        assert!(b
            .book("rb", &["z".into(), "w".into()], "b", t)
            .await
            .unwrap());
        let status = |db: &Postgres, id: &'static str| {
            let db = db.clone();
            async move { db.get_match(id).await.unwrap().unwrap().status }
        };
        // Both beat: nothing is theirs to take, and a reap without `own` spares its own.
        b.reap("b", false, t + 1000).await.unwrap();
        a.reap("a", false, t + 1000).await.unwrap();
        assert_eq!(status(&a, "ra").await, "running");
        assert_eq!(b.booked().await.unwrap(), ["w", "x", "y", "z"]);
        // `a` falls silent: once its heartbeat is older than the timeout, `b` frees what
        // it left, and nothing of its own.
        b.reap("b", false, t + 1000 + REPLICA_TIMEOUT_MS)
            .await
            .unwrap();
        assert_eq!(status(&b, "wa").await, "expired");
        assert_eq!(status(&b, "ra").await, "aborted");
        assert_eq!(status(&b, "rb").await, "running");
        assert_eq!(b.booked().await.unwrap(), ["w", "z"]);
        // A replica that restarts (`own`) frees what its last run left, not the others'.
        b.upsert_match(running("rb2", "running"), "b")
            .await
            .unwrap();
        a.upsert_match(running("ra2", "running"), "a")
            .await
            .unwrap();
        a.reap("a", false, t + 2000 + REPLICA_TIMEOUT_MS)
            .await
            .unwrap();
        b.reap("b", true, t + 2000 + REPLICA_TIMEOUT_MS)
            .await
            .unwrap();
        assert_eq!(status(&b, "rb2").await, "aborted");
        assert_eq!(status(&b, "ra2").await, "running");
        assert!(b.booked().await.unwrap().is_empty());
        // A replica that closes is gone at once: its heartbeat is dropped.
        a.close("a").await.unwrap();
        b.reap("b", false, t + 2001 + REPLICA_TIMEOUT_MS)
            .await
            .unwrap();
        assert_eq!(status(&b, "ra2").await, "aborted");
        // Replicas silent for long are forgotten.
        b.reap("b", false, t + 100 * REPLICA_TIMEOUT_MS)
            .await
            .unwrap();
        let c = b.conn().await.unwrap();
        let names: Vec<String> = c
            .query("SELECT name FROM replicas", &[])
            .await
            .unwrap()
            .iter()
            .map(|r| r.get(0))
            .collect();
        assert_eq!(names, ["b"]);
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 4)]
    async fn replicas_racing_book_once_and_count_owners_once() {
        let url = fresh().await;
        let dbs: Vec<Postgres> =
            futures_util::future::join_all((0..4).map(|_| Postgres::open(&url)))
                .await
                .into_iter()
                .collect::<anyhow::Result<_>>()
                .unwrap();
        dbs[0]
            .ensure_hosted(vec![hosted("x"), hosted("y")], INITIAL, 1)
            .await
            .unwrap();
        let books = (0..16).map(|i| {
            let db = dbs[i % 4].clone();
            tokio::spawn(async move {
                db.book(&format!("m{i}"), &["y".into(), "x".into()], "r", 1)
                    .await
                    .unwrap()
            })
        });
        let mut booked = 0;
        for b in books {
            booked += b.await.unwrap() as usize;
        }
        assert_eq!(booked, 1, "one of the racing bookings");
        assert!(!dbs[1]
            .book("n", &["x".into(), "x".into()], "r", 1)
            .await
            .unwrap());
        let adds = (0..16).map(|i| {
            let db = dbs[i % 4].clone();
            tokio::spawn(async move {
                let h = format!("h{i}");
                db.add_entrant(&format!("e{i}"), remote(&h), "key:k", 3, INITIAL, 1)
                    .await
                    .unwrap()
            })
        });
        let mut added = 0;
        for a in adds {
            added += (a.await.unwrap() == Added::Added) as usize;
        }
        assert_eq!(added, 3, "the owner's limit, counted across replicas");
        // A taken token hash is Taken too, not an error.
        assert_eq!(
            dbs[2]
                .add_entrant("other", remote("h0"), "key:j", 3, INITIAL, 1)
                .await
                .unwrap(),
            Added::Taken
        );
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 4)]
    async fn results_finishing_at_once_each_start_from_the_latest_ratings() {
        let url = fresh().await;
        let (a, b) = (
            Postgres::open(&url).await.unwrap(),
            Postgres::open(&url).await.unwrap(),
        );
        a.ensure_hosted(vec![hosted("x"), hosted("y")], INITIAL, 1)
            .await
            .unwrap();
        let rate: fn([Standing; 2], f64) -> [Standing; 2] = |s, score0| {
            [
                Standing {
                    rating: s[0].rating + score0,
                    uncertainty: s[0].uncertainty,
                },
                Standing {
                    rating: s[1].rating + 1.0 - score0,
                    uncertainty: s[1].uncertainty,
                },
            ]
        };
        let n = 20;
        for i in 0..n {
            a.upsert_match(running(&format!("m{i}"), "running"), "a")
                .await
                .unwrap();
        }
        let finishes = (0..n).map(|i| {
            let db = if i % 2 == 0 { a.clone() } else { b.clone() };
            // Sides swap: the rows are locked in name order whatever the sides.
            let sides = if i % 3 == 0 { ["x", "y"] } else { ["y", "x"] };
            tokio::spawn(async move {
                let f = Finished {
                    result: "Win".into(),
                    winners: vec![0, 2],
                    rewards: vec![1, -1, 1, -1],
                    steps: 7,
                    finished_at_ms: now_ms(),
                    timings: serde_json::json!({}),
                    replay_json: "{}".into(),
                };
                let rated = Rated {
                    sides: sides.map(String::from),
                    score0: 1.0,
                    rate,
                };
                db.finish_match(&format!("m{i}"), f, Some(rated)).await
            })
        });
        for f in finishes {
            f.await.unwrap().unwrap();
        }
        let snap = a.ladder_snapshot().await.unwrap();
        let total: f64 = snap.entrants.iter().map(|e| e.rating).sum();
        assert_eq!(total, 2.0 * INITIAL.rating + n as f64, "no update was lost");
        assert_eq!(snap.results.len(), 2 * n);
        assert_eq!(snap.ladder_matches.len(), n);
        assert!(snap.ladder_matches.iter().all(|(_, s)| s == "finished"));
        // Each result starts where the one before it of the same entrant ended.
        for name in ["x", "y"] {
            let mine: Vec<&ResultRow> = snap.results.iter().filter(|r| r.entrant == name).collect();
            for w in mine.windows(2) {
                assert_eq!(w[0].after, w[1].before, "{name}");
            }
        }
        let board = b.leaderboard(5).await.unwrap();
        assert_eq!(board.matches, n as u64);
        assert_eq!(board.recent.len(), 5);
        assert_eq!(board.recent[0].result, "side0");
        let (x, played) = b.entrant("x", 100).await.unwrap().unwrap();
        assert_eq!(x.games as usize, n);
        assert_eq!(played.len(), n);
        assert_eq!(played[0].steps, Some(7));
        assert!(b.entrant("nobody", 5).await.unwrap().is_none());
        // A result of an entrant that does not exist writes nothing.
        b.upsert_match(running("lost", "running"), "b")
            .await
            .unwrap();
        let e = b
            .finish_match(
                "lost",
                Finished {
                    result: "Tie".into(),
                    winners: vec![],
                    rewards: vec![0; 4],
                    steps: 1,
                    finished_at_ms: 1,
                    timings: serde_json::json!(null),
                    replay_json: "{}".into(),
                },
                Some(Rated {
                    sides: ["x".into(), "ghost".into()],
                    score0: 0.5,
                    rate,
                }),
            )
            .await
            .err()
            .unwrap();
        assert!(
            e.to_string()
                .contains("ladder entrant ghost does not exist"),
            "{e}"
        );
        assert_eq!(
            b.get_match("lost").await.unwrap().unwrap().status,
            "running"
        );
        assert_eq!(b.get_replay("lost").await.unwrap(), None);
    }

    #[tokio::test]
    async fn through_db_keys_and_matches_round_trip() {
        let at = crate::db::Location::Postgres(fresh().await);
        let db = Db::open(&at, "r1").await.unwrap();
        assert!(db.replicated());
        let m = running("a", "waiting");
        db.upsert_match(m.clone()).await.unwrap();
        db.ensure_match(MatchRecord {
            status: "finished".into(),
            ..m.clone()
        })
        .await
        .unwrap();
        assert_eq!(db.get_match("a").await.unwrap(), Some(m.clone()));
        db.upsert_match(MatchRecord {
            id: "b".into(),
            steps: Some(3),
            winners: Some(vec![1, 3]),
            rewards: Some(vec![-1, 1, -1, 1]),
            timings: Some(serde_json::json!({"x": [1, 2]})),
            room: Some("room".into()),
            owner: Some("key:k".into()),
            started_at_ms: Some(6),
            finished_at_ms: Some(7),
            result: Some("Win".into()),
            ..m.clone()
        })
        .await
        .unwrap();
        let list = db.list_matches(10, 0).await.unwrap();
        assert_eq!(list.len(), 2);
        assert_eq!(
            list[0].id, "b",
            "same created_at_ms: the later written first"
        );
        assert_eq!(list[0].steps, Some(3));
        assert_eq!(list[0].timings, Some(serde_json::json!({"x": [1, 2]})));
        assert_eq!(list[1], m);
        db.set_status("a", "aborted").await.unwrap();
        assert_eq!(db.get_match("a").await.unwrap().unwrap().status, "aborted");
        assert!(db.insert_key("k1", "h1", "cli",).await.unwrap());
        assert!(!db.insert_key("k1", "h2", "cli").await.unwrap());
        assert!(
            db.insert_key("k2", "h1", "cli").await.is_err(),
            "a taken hash"
        );
        assert!(db.insert_key("K0", "h3", "http").await.unwrap());
        assert_eq!(db.key_name("h1").await.unwrap().as_deref(), Some("k1"));
        assert!(db.revoke_key("k1").await.unwrap());
        assert!(!db.revoke_key("k1").await.unwrap());
        assert_eq!(db.key_name("h1").await.unwrap(), None);
        let keys = db.list_keys().await.unwrap();
        let names: Vec<&str> = keys.iter().map(|k| k.name.as_str()).collect();
        assert_eq!(names, ["K0", "k1"]);
        assert!(keys[1].revoked_at_ms.is_some() && keys[0].revoked_at_ms.is_none());
        db.close().await.unwrap();
        // Reopened: the schema is there, what waited is expired.
        let db = Db::open(&at, "r1").await.unwrap();
        assert_eq!(db.list_matches(10, 0).await.unwrap().len(), 2);
        // Dropped even while a connection is open; never a database of another name.
        let crate::db::Location::Postgres(url) = &at else {
            unreachable!()
        };
        drop_scratch_database(&test_admin_url(), url).await.unwrap();
        assert!(db.list_matches(10, 0).await.is_err());
        let e = drop_scratch_database(&test_admin_url(), &test_admin_url())
            .await
            .err()
            .unwrap();
        assert!(e.to_string().contains("not a scratch database"), "{e}");
        db.close().await.ok();
    }
}
