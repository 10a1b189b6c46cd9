//! The ladder's rows in the database (tables made by [`crate::db::MIGRATIONS`] step 2):
//! entrants with their current ratings and counts, and one result row per entrant per
//! ladder match with the rating before and after. [`record`] runs inside the transaction
//! that stores the match's result; [`check`] verifies that the two agree.

use super::rating::{self, Rating, SideResult};
use rusqlite::{params, Connection, OptionalExtension, Transaction};
use serde::Serialize;

/// A hosted agent's entrant.
pub const HOSTED: &str = "hosted";
/// An entrant that plays over WebSocket with its token.
pub const REMOTE: &str = "remote";

/// One entrant as `GET /ladder` lists it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Entrant {
    pub name: String,
    /// `hosted` or `remote`.
    pub kind: String,
    /// The hosted agent it plays (`None` for a remote entrant).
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
    #[serde(serialize_with = "crate::db::owner_name")]
    pub owner: Option<String>,
}

impl Entrant {
    /// Its rating.
    pub fn rating(&self) -> Rating {
        Rating {
            mu: self.rating,
            sigma: self.uncertainty,
        }
    }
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
        score: Rating {
            mu: rating,
            sigma: uncertainty,
        }
        .score(),
        games: row.get(6)?,
        wins: row.get(7)?,
        losses: row.get(8)?,
        ties: row.get(9)?,
        created_at_ms: row.get(10)?,
        owner: row.get(11)?,
    })
}

/// Every entrant, best conservative score first.
pub fn entrants(c: &Connection) -> rusqlite::Result<Vec<Entrant>> {
    let mut st = c.prepare_cached(&format!(
        "SELECT {ENTRANT_COLUMNS} FROM ladder_entrants
         ORDER BY rating - 3 * uncertainty DESC, name"
    ))?;
    let rows = st.query_map([], entrant)?;
    rows.collect()
}

/// Entrant `name`, if there is one.
pub fn get(c: &Connection, name: &str) -> rusqlite::Result<Option<Entrant>> {
    c.query_row(
        &format!("SELECT {ENTRANT_COLUMNS} FROM ladder_entrants WHERE name = ?1"),
        params![name],
        entrant,
    )
    .optional()
}

/// Adds the entrant of hosted agent `agent` at `version` unless it exists.
pub fn ensure_hosted(
    c: &Connection,
    name: &str,
    agent: &str,
    version: &str,
    now_ms: i64,
) -> rusqlite::Result<()> {
    let r = Rating::default();
    c.execute(
        "INSERT OR IGNORE INTO ladder_entrants
            (name, kind, agent, version, rating, uncertainty, created_at_ms)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
        params![name, HOSTED, agent, version, r.mu, r.sigma, now_ms],
    )
    .map(drop)
}

/// Adds remote entrant `name` of `owner` with the hash of its token; `false` if the name
/// is taken.
pub fn add_remote(
    c: &Connection,
    name: &str,
    token_hash: &str,
    owner: &str,
    now_ms: i64,
) -> rusqlite::Result<bool> {
    let r = Rating::default();
    let n = c.execute(
        "INSERT OR IGNORE INTO ladder_entrants
            (name, kind, token_hash, rating, uncertainty, created_at_ms, owner)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
        params![name, REMOTE, token_hash, r.mu, r.sigma, now_ms, owner],
    )?;
    Ok(n == 1)
}

/// How many entrants `owner` registered.
pub fn owned_by(c: &Connection, owner: &str) -> rusqlite::Result<usize> {
    c.query_row(
        "SELECT COUNT(*) FROM ladder_entrants WHERE owner = ?1",
        params![owner],
        |r| r.get::<_, i64>(0),
    )
    .map(|n| n as usize)
}

/// The remote entrants' (token hash, name).
pub fn token_hashes(c: &Connection) -> rusqlite::Result<Vec<(String, String)>> {
    let mut st =
        c.prepare("SELECT token_hash, name FROM ladder_entrants WHERE token_hash IS NOT NULL")?;
    let rows = st.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?;
    rows.collect()
}

/// Records ladder match `match_id` between entrants `sides[0]` (seats 0 and 2) and
/// `sides[1]` (seats 1 and 3): their rating changes, counts and result rows. Reads the
/// ratings inside `tx`, so matches finishing at once each update the latest ratings.
pub fn record(
    tx: &Transaction<'_>,
    match_id: &str,
    sides: &[String; 2],
    result: SideResult,
    now_ms: i64,
) -> rusqlite::Result<()> {
    let before = [
        get(tx, &sides[0])?.ok_or(rusqlite::Error::QueryReturnedNoRows)?,
        get(tx, &sides[1])?.ok_or(rusqlite::Error::QueryReturnedNoRows)?,
    ];
    let (a, b) = rating::update(&[before[0].rating()], &[before[1].rating()], result);
    let after = [a[0], b[0]];
    for side in 0..2 {
        let score = result.score(side);
        let (w, l, t) = match (result, side) {
            (SideResult::Tie, _) => (0, 0, 1),
            (SideResult::Side0, 0) | (SideResult::Side1, 1) => (1, 0, 0),
            _ => (0, 1, 0),
        };
        tx.execute(
            "UPDATE ladder_entrants SET rating = ?2, uncertainty = ?3, games = games + 1,
                wins = wins + ?4, losses = losses + ?5, ties = ties + ?6
             WHERE name = ?1",
            params![sides[side], after[side].mu, after[side].sigma, w, l, t],
        )?;
        tx.execute(
            "INSERT INTO ladder_results (match_id, entrant, side, opponent, score,
                rating_before, uncertainty_before, rating_after, uncertainty_after,
                finished_at_ms)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)",
            params![
                match_id,
                sides[side],
                side as i64,
                sides[1 - side],
                score,
                before[side].rating,
                before[side].uncertainty,
                after[side].mu,
                after[side].sigma,
                now_ms,
            ],
        )?;
    }
    Ok(())
}

/// One ladder match of one entrant.
#[derive(Debug, Clone, PartialEq, Serialize)]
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

fn outcome_name(score: f64) -> &'static str {
    if score == 1.0 {
        "win"
    } else if score == 0.0 {
        "loss"
    } else {
        "tie"
    }
}

/// The last `limit` ladder matches of `name`, most recent first.
pub fn history(c: &Connection, name: &str, limit: usize) -> rusqlite::Result<Vec<Played>> {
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
            outcome: outcome_name(r.get(3)?).to_string(),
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

/// One recent ladder match, for the leaderboard page.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecentMatch {
    pub match_id: String,
    /// The entrants of side 0 and side 1.
    pub sides: [String; 2],
    /// `side0`, `side1` or `tie`.
    pub result: String,
    pub steps: Option<u32>,
    pub finished_at_ms: i64,
}

/// The last `limit` ladder matches, most recent first.
pub fn recent(c: &Connection, limit: usize) -> rusqlite::Result<Vec<RecentMatch>> {
    let mut st = c.prepare_cached(
        "SELECT r.match_id, r.entrant, r.opponent, r.score, m.steps, r.finished_at_ms
         FROM ladder_results r JOIN matches m ON m.id = r.match_id
         WHERE r.side = 0 ORDER BY r.rowid DESC LIMIT ?1",
    )?;
    let rows = st.query_map(params![limit as i64], |r| {
        let score: f64 = r.get(3)?;
        Ok(RecentMatch {
            match_id: r.get(0)?,
            sides: [r.get(1)?, r.get(2)?],
            result: match outcome_name(score) {
                "win" => "side0",
                "loss" => "side1",
                _ => "tie",
            }
            .to_string(),
            steps: r.get(4)?,
            finished_at_ms: r.get(5)?,
        })
    })?;
    rows.collect()
}

/// Ladder matches recorded.
pub fn match_count(c: &Connection) -> rusqlite::Result<u64> {
    c.query_row(
        "SELECT COUNT(*) FROM ladder_results WHERE side = 0",
        [],
        |r| r.get::<_, i64>(0).map(|n| n as u64),
    )
}

/// What [`check`] found consistent.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Checked {
    pub entrants: usize,
    pub matches: u64,
}

/// Checks that the ratings agree with the recorded matches: each ladder result belongs to a
/// finished `ladder` match that has exactly two (one per side, opponents of each other);
/// each entrant's counts are its results' counts; its rating is the last result's
/// `after` (or the initial rating with none), and each result's `before` is the previous
/// one's `after`. The error names the first disagreement.
pub fn check(c: &Connection) -> Result<Checked, String> {
    let e = |e: rusqlite::Error| e.to_string();
    let bad: Vec<String> = c
        .prepare(
            "SELECT m.id FROM matches m
             LEFT JOIN ladder_results r ON r.match_id = m.id
             WHERE m.source = 'ladder' AND m.status = 'finished'
             GROUP BY m.id HAVING COUNT(r.entrant) != 2 OR SUM(r.side) != 1
             UNION
             SELECT r.match_id FROM ladder_results r
             LEFT JOIN matches m ON m.id = r.match_id
             WHERE m.id IS NULL OR m.status != 'finished' OR m.source != 'ladder'",
        )
        .map_err(e)?
        .query_map([], |r| r.get(0))
        .map_err(e)?
        .collect::<rusqlite::Result<_>>()
        .map_err(e)?;
    if let Some(id) = bad.first() {
        return Err(format!(
            "match {id}: a finished ladder match without its two results, or results without one"
        ));
    }
    let all = entrants(c).map_err(e)?;
    let initial = Rating::default();
    for en in &all {
        let mut st = c
            .prepare(
                "SELECT score, rating_before, uncertainty_before, rating_after,
                        uncertainty_after, match_id
                 FROM ladder_results WHERE entrant = ?1 ORDER BY rowid",
            )
            .map_err(e)?;
        let rows: Vec<(f64, f64, f64, f64, f64, String)> = st
            .query_map(params![en.name], |r| {
                Ok((
                    r.get(0)?,
                    r.get(1)?,
                    r.get(2)?,
                    r.get(3)?,
                    r.get(4)?,
                    r.get(5)?,
                ))
            })
            .map_err(e)?
            .collect::<rusqlite::Result<_>>()
            .map_err(e)?;
        let count = |s: f64| rows.iter().filter(|r| r.0 == s).count() as u32;
        let counts = (rows.len() as u32, count(1.0), count(0.0), count(0.5));
        if counts != (en.games, en.wins, en.losses, en.ties) {
            return Err(format!(
                "entrant {}: games/wins/losses/ties {:?} but its results give {counts:?}",
                en.name,
                (en.games, en.wins, en.losses, en.ties)
            ));
        }
        let mut cur = (initial.mu, initial.sigma);
        for r in &rows {
            if (r.1, r.2) != cur {
                return Err(format!(
                    "entrant {}: match {} starts from rating {:?}, not the previous {cur:?}",
                    en.name,
                    r.5,
                    (r.1, r.2)
                ));
            }
            cur = (r.3, r.4);
        }
        if cur != (en.rating, en.uncertainty) {
            return Err(format!(
                "entrant {}: rating {:?}, but its last result left {cur:?}",
                en.name,
                (en.rating, en.uncertainty)
            ));
        }
    }
    Ok(Checked {
        entrants: all.len(),
        matches: match_count(c).map_err(e)?,
    })
}

/// [`check`] on the database file at `path`, opened read-only (the server may be running).
pub fn check_file(path: &std::path::Path) -> Result<Checked, String> {
    let c = Connection::open_with_flags(path, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    c.busy_timeout(std::time::Duration::from_secs(5))
        .map_err(|e| e.to_string())?;
    // One read transaction, so that the checks see one moment of a running server.
    c.execute_batch("BEGIN").map_err(|e| e.to_string())?;
    let out = check(&c);
    let _ = c.execute_batch("COMMIT");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn db() -> Connection {
        let mut c = Connection::open_in_memory().unwrap();
        crate::db::migrate(&mut c).unwrap();
        c
    }

    fn add_match(c: &Connection, id: &str, status: &str) {
        c.execute(
            "INSERT INTO matches (id, env, seed, seats, source, status, deadline_ms,
                created_at_ms) VALUES (?1, 'e', '1', '[]', 'ladder', ?2, 100, 0)",
            params![id, status],
        )
        .unwrap();
    }

    #[test]
    fn results_move_ratings_counts_and_pass_the_check() {
        let mut c = db();
        ensure_hosted(&c, "a", "simple", "1", 0).unwrap();
        ensure_hosted(&c, "a", "simple", "1", 0).unwrap();
        assert!(add_remote(&c, "b", "hash", "key:k", 0).unwrap());
        assert!(
            !add_remote(&c, "b", "hash2", "key:k", 0).unwrap(),
            "name taken"
        );
        assert!(
            !add_remote(&c, "a", "hash3", "key:k", 0).unwrap(),
            "a hosted name"
        );
        assert_eq!(owned_by(&c, "key:k").unwrap(), 1);
        assert_eq!(owned_by(&c, "ip:1.2.3.4").unwrap(), 0);
        let sides = ["a".to_string(), "b".to_string()];
        for (i, r) in [SideResult::Side0, SideResult::Side0, SideResult::Tie]
            .into_iter()
            .enumerate()
        {
            let id = format!("m{i}");
            add_match(&c, &id, "finished");
            let tx = c.transaction().unwrap();
            record(&tx, &id, &sides, r, i as i64).unwrap();
            tx.commit().unwrap();
        }
        assert_eq!(
            check(&c),
            Ok(Checked {
                entrants: 2,
                matches: 3
            })
        );
        let all = entrants(&c).unwrap();
        assert_eq!(all[0].name, "a");
        assert_eq!((all[0].games, all[0].wins, all[0].ties), (3, 2, 1));
        assert_eq!((all[1].losses, all[1].ties), (2, 1));
        let h = history(&c, "b", 10).unwrap();
        assert_eq!(h.len(), 3);
        assert_eq!(h[0].outcome, "tie");
        assert_eq!(h[2].outcome, "loss");
        assert_eq!(h[0].replay, "/replays/m2");
        assert_eq!(recent(&c, 1).unwrap()[0].result, "tie");
        assert_eq!(token_hashes(&c).unwrap(), [("hash".into(), "b".into())]);

        // A rating changed without a result is caught.
        c.execute("UPDATE ladder_entrants SET rating = 1 WHERE name = 'a'", [])
            .unwrap();
        assert!(check(&c).unwrap_err().contains("entrant a"));
        // So is a finished ladder match without results.
        let mut c = db();
        add_match(&c, "x", "finished");
        assert!(check(&c).unwrap_err().contains("match x"));
        let _ = c.transaction();
    }
}
