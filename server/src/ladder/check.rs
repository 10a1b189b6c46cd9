//! The ladder's consistency check: the ratings agree with the recorded matches. It reads
//! one snapshot of the database ([`Db::ladder_snapshot`]), so it may run while servers
//! play, and names the first disagreement it finds.

use super::rating::Rating;
use crate::db::{Db, LadderSnapshot, Location, Standing};
use std::collections::HashMap;

/// What [`check`] found consistent.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Checked {
    pub entrants: usize,
    pub matches: u64,
}

/// Checks `snap`: each ladder result belongs to a finished `ladder` match that has exactly
/// two (one per side, opponents of each other); each entrant's counts are its results'
/// counts; its rating is the last result's `after` (or the initial rating with none), and
/// each result's `before` is the previous one's `after` (games counted once, each rating
/// chain unbroken).
pub fn check(snap: &LadderSnapshot) -> Result<Checked, String> {
    let status: HashMap<&str, &str> = snap
        .ladder_matches
        .iter()
        .map(|(id, s)| (id.as_str(), s.as_str()))
        .collect();
    let mut per_match: HashMap<&str, Vec<&crate::db::ResultRow>> = HashMap::new();
    for r in &snap.results {
        if status.get(r.match_id.as_str()) != Some(&"finished") {
            return Err(format!(
                "match {}: results without a finished ladder match",
                r.match_id
            ));
        }
        per_match.entry(&r.match_id).or_default().push(r);
    }
    for (id, s) in &snap.ladder_matches {
        if s != "finished" {
            continue;
        }
        let rows = per_match.get(id.as_str()).map_or(&[][..], |v| &v[..]);
        let paired = matches!(rows, [a, b] if a.side + b.side == 1
            && a.entrant == b.opponent && b.entrant == a.opponent);
        if !paired {
            return Err(format!(
                "match {id}: a finished ladder match without its two results ({} found)",
                rows.len()
            ));
        }
    }
    let initial = Rating::default();
    let mut chains: HashMap<&str, Vec<&crate::db::ResultRow>> = HashMap::new();
    for r in &snap.results {
        chains.entry(&r.entrant).or_default().push(r);
    }
    for en in &snap.entrants {
        let rows = chains.remove(en.name.as_str()).unwrap_or_default();
        let count = |s: f64| rows.iter().filter(|r| r.score == s).count() as u32;
        let counts = (rows.len() as u32, count(1.0), count(0.0), count(0.5));
        if counts != (en.games, en.wins, en.losses, en.ties) {
            return Err(format!(
                "entrant {}: games/wins/losses/ties {:?} but its results give {counts:?}",
                en.name,
                (en.games, en.wins, en.losses, en.ties)
            ));
        }
        let mut cur = Standing {
            rating: initial.mu,
            uncertainty: initial.sigma,
        };
        for r in &rows {
            if r.before != cur {
                return Err(format!(
                    "entrant {}: match {} starts from {:?}, not the previous {cur:?}",
                    en.name, r.match_id, r.before
                ));
            }
            cur = r.after;
        }
        if cur != en.standing() {
            return Err(format!(
                "entrant {}: standing {:?}, but its last result left {cur:?}",
                en.name,
                en.standing()
            ));
        }
    }
    if let Some(name) = chains.keys().next() {
        return Err(format!("results of '{name}', who is not an entrant"));
    }
    Ok(Checked {
        entrants: snap.entrants.len(),
        matches: (snap.results.len() / 2) as u64,
    })
}

/// [`check`] on the database at `at`, opened beside the servers that may be running on it.
pub async fn check_database(at: &Location) -> Result<Checked, String> {
    let db = Db::open_beside_server(at)
        .await
        .map_err(|e| format!("{at}: {e:#}"))?;
    let snap = db.ladder_snapshot().await.map_err(|e| format!("{e:#}"));
    let _ = db.close().await;
    check(&snap?)
}
