//! The ladder: entrants (every hosted agent, each `ppo:NAME` version on its own, and
//! remote entrants registered with a token), their ratings, and the scheduler that keeps
//! `--ladder-concurrency` Team matches running between entrants of close rating.
//!
//! - [`rating`]: Weng-Lin team ratings (the `skillratings` crate).
//! - [`check`]: the consistency check of ratings against results.
//!
//! The entrants' and results' rows are the database's ([`crate::db`]); a match's rating
//! changes are written in the transaction that records its result
//! ([`crate::db::Db::finish_match`]), so a crash never leaves one without the other.
//! Entrants in a match are booked in the database ([`crate::db::Db::book`]): no entrant
//! plays two matches at once, on any replica.
//!
//! An entrant plays both seats of its team: side 0 is seats 0 and 2, side 1 seats 1 and 3;
//! a pair of entrants swaps sides from one match to the next. A remote entrant's two
//! connections wait in WebSocket room `ladder:<token>` (see [`crate::ws::lobby`]) and join
//! it again after each match; an entrant that is not connected is skipped. An HTTP
//! entrant's two seats are played by two agent servers this server calls
//! ([`crate::http_seat`]), always available (one that does not answer plays Stop). Pairing: the
//! available entrant with the fewest games, against the available entrant closest to it in
//! rating, or with probability [`EXPLORE`] against any other.
//!
//! The [`Scheduler`] starts ordinary arena matches (`source` `ladder`) and keeps their
//! entrants; the arena's listener (see [`crate::app`]) brings their ends back:
//! [`Ladder::rated`] for the transaction that stores a result,
//! [`Ladder::match_ended`] once a match is over and its result stored. A result the
//! database refused is retried by the arena; its match keeps its entrants (and counts
//! against `--ladder-concurrency`) until it is written, and the scheduler pauses meanwhile.

pub mod check;
pub mod rating;

use crate::access::quota::OverQuota;
use crate::access::{keys, Client};
use crate::arena::{self, Arena, MatchSpec, Seat, DEFAULT_ENV};
use crate::db::{
    self, Added, Db, Entrant, Finished, NewHosted, Rated, Standing, HOSTED, HTTP, REMOTE,
};
use crate::error_throttled;
use crate::faults::{lock, Backoff, LogThrottle, LOG_INTERVAL, RETRY_FIRST, RETRY_MAX};
use crate::hosted::{AgentHost, POLICY_PREFIX};
use crate::ws::lobby::Lobby;
use rand::seq::IndexedRandom;
use rand::Rng;
use rating::{Rating, SideResult};
use rules::Config;
use std::collections::{HashMap, HashSet};
use std::sync::{Arc, Mutex, RwLock};
use std::time::Duration;
use tokio::sync::Notify;

/// A new entrant's standing.
pub fn initial() -> Standing {
    let r = Rating::default();
    Standing {
        rating: r.mu,
        uncertainty: r.sigma,
    }
}

/// The standings after a ladder match from those before and side 0's score (each entrant
/// is a team of one: its two seats are one policy, rated once).
fn rate(before: [Standing; 2], score0: f64) -> [Standing; 2] {
    let of = |s: Standing| Rating {
        mu: s.rating,
        sigma: s.uncertainty,
    };
    let result = if score0 == 1.0 {
        SideResult::Side0
    } else if score0 == 0.0 {
        SideResult::Side1
    } else {
        SideResult::Tie
    };
    let (a, b) = rating::update(&[of(before[0])], &[of(before[1])], result);
    [a[0], b[0]].map(|r| Standing {
        rating: r.mu,
        uncertainty: r.sigma,
    })
}

/// How often [`Ladder::learn_token`] may read the tokens again.
pub const TOKENS_READ_EVERY: Duration = Duration::from_secs(1);

/// The chance that a match pairs its first entrant with a random opponent rather than the
/// closest in rating.
pub const EXPLORE: f64 = 0.2;

/// How the ladder is set up (from the server's flags).
#[derive(Debug, Clone)]
pub struct Settings {
    /// Ladder matches run at once (`--ladder-concurrency`; 0: the ladder is off).
    pub concurrency: usize,
    /// The least time per step of a ladder match (`--ladder-step-ms`).
    pub pace: Duration,
    /// The hosted agents that enter (`--ladder-agents`; empty: all).
    pub agents: Vec<String>,
    /// The per-move deadline of remote entrants (`--deadline-ms`).
    pub deadline: Duration,
}

/// The ladder of one server.
pub struct Ladder {
    settings: Settings,
    /// Remote entrants by the hash of their token.
    tokens: RwLock<HashMap<String, String>>,
    /// The ladder matches running now, by match id, with their entrants: side 0 (seats 0
    /// and 2) and side 1 (seats 1 and 3).
    matches: Mutex<HashMap<String, [String; 2]>>,
    /// Matches played so far by each pair (lower name first), for alternating sides.
    pairs: Mutex<HashMap<(String, String), u64>>,
    /// Hosted entrants known to be in the database.
    known: Mutex<HashSet<String>>,
    /// When the tokens were last read again for a token this replica did not know.
    tokens_read: Mutex<Option<std::time::Instant>>,
    wake: Notify,
}

/// Why an entrant could not be registered.
#[derive(Debug, thiserror::Error)]
pub enum RegisterError {
    #[error("{0}")]
    BadName(String),
    #[error("name '{0}' is taken")]
    Taken(String),
    #[error("{0}")]
    OverQuota(OverQuota),
    #[error("database: {0:#}")]
    Db(anyhow::Error),
}

/// A registered remote entrant, with its token (shown once; only its hash is kept).
#[derive(Debug, Clone, serde::Serialize, utoipa::ToSchema)]
pub struct Registered {
    pub name: String,
    pub token: String,
    /// The WebSocket room its two connections join: `ladder:<token>`.
    pub room: String,
}

/// The entrant name of hosted agent `agent` at `version`: the agent's name for the
/// engine's agents, `ppo:NAME@VERSION` for a policy (each version is its own entrant).
pub fn hosted_entrant(agent: &str, version: &str) -> String {
    if agent.starts_with(POLICY_PREFIX) {
        format!("{agent}@{version}")
    } else {
        agent.to_string()
    }
}

/// Checks a remote entrant's name: 1 to 64 letters, digits, `_`, `-` or `.`.
pub fn check_name(name: &str) -> Result<(), String> {
    let ok = (1..=64).contains(&name.len())
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"_-.".contains(&b));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "'{name}' is not a name: use 1 to 64 letters, digits, '_', '-' or '.'"
        ))
    }
}

/// A Team match's result for the ladder: side 0 (seats 0 and 2) or side 1 won, or a tie.
fn side_result(winners: &[u8]) -> SideResult {
    match winners.first() {
        Some(w) if w % 2 == 0 => SideResult::Side0,
        Some(_) => SideResult::Side1,
        None => SideResult::Tie,
    }
}

impl Ladder {
    /// The ladder of `settings`, with the remote entrants' tokens read from `db`.
    pub async fn load(settings: Settings, db: &Db) -> anyhow::Result<Ladder> {
        let tokens = db.token_hashes().await?;
        Ok(Ladder::new(settings, tokens))
    }

    /// The ladder of `settings` with the remote entrants of `tokens` (hash, name).
    fn new(settings: Settings, tokens: Vec<(String, String)>) -> Ladder {
        Ladder {
            settings,
            tokens: RwLock::new(tokens.into_iter().collect()),
            matches: Mutex::default(),
            pairs: Mutex::default(),
            known: Mutex::default(),
            tokens_read: Mutex::default(),
            wake: Notify::new(),
        }
    }

    /// Ladder matches running at once (0: the ladder is off).
    pub fn concurrency(&self) -> usize {
        self.settings.concurrency
    }

    /// Ladder matches running now.
    pub fn running(&self) -> usize {
        lock(&self.matches).len()
    }

    /// The remote entrant whose token this is.
    pub fn entrant_of_token(&self, token: &str) -> Option<String> {
        let h = keys::hash(token);
        self.tokens
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .get(&h)
            .cloned()
    }

    /// With replicas, reads the remote entrants' tokens from `db` again when this replica
    /// does not know `token`: an entrant registered on another replica since this one
    /// loaded them plays on whichever replica its connections reach. At most once per
    /// [`TOKENS_READ_EVERY`], so that made-up tokens cost the database no more.
    pub async fn learn_token(&self, db: &Db, token: &str) -> anyhow::Result<()> {
        if !db.replicated() || self.entrant_of_token(token).is_some() {
            return Ok(());
        }
        {
            let mut read = lock(&self.tokens_read);
            if read.is_some_and(|at| at.elapsed() < TOKENS_READ_EVERY) {
                return Ok(());
            }
            *read = Some(std::time::Instant::now());
        }
        let tokens = db.token_hashes().await?;
        self.tokens
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .extend(tokens);
        Ok(())
    }

    /// Tells the scheduler to look for a match now (an entrant got ready, a match ended).
    pub fn wake(&self) {
        self.wake.notify_one();
    }

    /// What the transaction that stores match `match_id`'s result writes for the ladder,
    /// if it is a ladder match: its entrants' rating changes. A kept result is stored
    /// again on each try; the ratings are read and written inside the transaction, so
    /// they change once, when one commits.
    pub fn rated(&self, match_id: &str, finished: &Finished) -> Option<Rated> {
        let sides = lock(&self.matches).get(match_id).cloned()?;
        Some(Rated {
            sides,
            score0: side_result(&finished.winners).score(0),
            rate,
        })
    }

    /// Match `match_id` ended (finished or aborted): if it was a ladder match, the
    /// scheduler may start another.
    pub fn match_ended(&self, match_id: &str) {
        if lock(&self.matches).remove(match_id).is_some() {
            self.wake();
        }
    }

    /// Whether hosted agent `agent` enters the ladder (`--ladder-agents`).
    pub fn enters(&self, agent: &str) -> bool {
        let agents = &self.settings.agents;
        agents.is_empty()
            || agents
                .iter()
                .any(|a| a == agent || (a == "ppo:*" && agent.starts_with(POLICY_PREFIX)))
    }

    /// Registers remote entrant `name` (not a hosted agent's) for `owner`, who may own
    /// `limit` entrants (`None`: any number): a new token, stored hashed in `db`.
    pub async fn register(
        &self,
        agents: &AgentHost,
        db: &Db,
        name: &str,
        owner: &Client,
        limit: Option<usize>,
    ) -> Result<Registered, RegisterError> {
        check_name(name).map_err(RegisterError::BadName)?;
        if agents.check(name).is_ok() {
            return Err(RegisterError::Taken(name.to_string()));
        }
        let token = keys::hex(&rand::random::<[u8; 24]>());
        let hash = keys::hash(&token);
        let limit = limit.unwrap_or(usize::MAX);
        let added = db
            .add_remote(name, &hash, &owner.owner(), limit, initial())
            .await
            .map_err(RegisterError::Db)?;
        match added {
            Added::OverLimit => {
                let over = OverQuota::full("ladder_entrants", limit, owner);
                return Err(RegisterError::OverQuota(over));
            }
            Added::Taken => return Err(RegisterError::Taken(name.to_string())),
            Added::Added => {}
        }
        self.tokens
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .insert(hash, name.to_string());
        Ok(Registered {
            name: name.to_string(),
            room: format!("ladder:{token}"),
            token,
        })
    }

    /// Registers HTTP entrant `name` for `owner` (under the same `limit` as remote
    /// entrants): its seats are played by the agent servers at `urls` (checked by the
    /// caller; the first plays seat 0 or 1, the second seat 2 or 3).
    pub async fn register_http(
        &self,
        agents: &AgentHost,
        db: &Db,
        name: &str,
        urls: &[String; 2],
        owner: &Client,
        limit: Option<usize>,
    ) -> Result<(), RegisterError> {
        check_name(name).map_err(RegisterError::BadName)?;
        if agents.check(name).is_ok() {
            return Err(RegisterError::Taken(name.to_string()));
        }
        let limit = limit.unwrap_or(usize::MAX);
        let added = db
            .add_http(name, &urls.join(" "), &owner.owner(), limit, initial())
            .await
            .map_err(RegisterError::Db)?;
        match added {
            Added::OverLimit => Err(RegisterError::OverQuota(OverQuota::full(
                "ladder_entrants",
                limit,
                owner,
            ))),
            Added::Taken => Err(RegisterError::Taken(name.to_string())),
            Added::Added => {
                self.wake();
                Ok(())
            }
        }
    }

    /// The sides of the next match between `a` and `b`: they swap each time.
    fn sides(&self, a: &str, b: &str) -> [String; 2] {
        let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
        let mut pairs = lock(&self.pairs);
        let n = pairs.entry((lo.to_string(), hi.to_string())).or_insert(0);
        *n += 1;
        if *n % 2 == 1 {
            [lo.to_string(), hi.to_string()]
        } else {
            [hi.to_string(), lo.to_string()]
        }
    }
}

/// The two entrants of the next match among `avail` (indices): the one with the fewest
/// games against the closest in rating, or with probability [`EXPLORE`] a random other.
pub fn choose(avail: &[&Entrant], rng: &mut impl Rng) -> Option<(usize, usize)> {
    if avail.len() < 2 {
        return None;
    }
    let fewest = avail.iter().map(|e| e.games).min()?;
    let firsts: Vec<usize> = (0..avail.len())
        .filter(|&i| avail[i].games == fewest)
        .collect();
    let a = *firsts.choose(rng)?;
    let others: Vec<usize> = (0..avail.len()).filter(|&i| i != a).collect();
    let b = if rng.random_bool(EXPLORE) {
        *others.choose(rng)?
    } else {
        let gap = |i: usize| (avail[i].rating - avail[a].rating).abs();
        let best = others.iter().map(|&i| gap(i)).fold(f64::INFINITY, f64::min);
        let closest: Vec<usize> = others
            .into_iter()
            .filter(|&i| gap(i) <= best + 1e-9)
            .collect();
        *closest.choose(rng)?
    };
    Some((a, b))
}

/// What the ladder's scheduler works with.
pub struct Scheduler {
    pub ladder: Arc<Ladder>,
    /// Where its matches run.
    pub arena: Arc<Arena>,
    /// Where remote entrants' connections wait.
    pub lobby: Arc<Lobby>,
    /// The hosted entrants' agents.
    pub agents: Arc<AgentHost>,
    pub db: Db,
}

impl Scheduler {
    /// Runs the scheduler for as long as the server runs: starts matches while fewer than
    /// `--ladder-concurrency` run, then waits for one to end or an entrant to get ready.
    /// While match results wait to be written, or the database fails, it starts nothing
    /// and waits with back-off (woken early when a kept result is written).
    pub async fn run(self) {
        static FAILED: LogThrottle = LogThrottle::new(LOG_INTERVAL);
        let mut backoff = Backoff::new(RETRY_FIRST, RETRY_MAX);
        let mut paused = false;
        loop {
            let mut failed = false;
            if let Some(why) = self.arena.fault() {
                if !std::mem::replace(&mut paused, true) {
                    tracing::warn!("ladder paused: {why}");
                }
                failed = true;
            } else {
                if std::mem::take(&mut paused) {
                    tracing::info!("ladder resumed");
                }
                loop {
                    match self.schedule_one().await {
                        Ok(true) => continue,
                        Ok(false) => break,
                        Err(e) => {
                            error_throttled!(FAILED, "ladder: {e:#}");
                            failed = true;
                            break;
                        }
                    }
                }
            }
            let wait = if failed {
                backoff.next_wait()
            } else {
                backoff.reset();
                Duration::from_millis(500)
            };
            let _ = tokio::time::timeout(wait, self.ladder.wake.notified()).await;
        }
    }

    /// The hosted entrants now (entrant name to agent name): each agent at the version it
    /// is hosted at, those new to the database added to it.
    async fn hosted_entrants(&self) -> anyhow::Result<HashMap<String, String>> {
        let ladder = &self.ladder;
        let hosted: HashMap<String, String> = self
            .agents
            .list()
            .into_iter()
            .filter(|a| ladder.enters(&a.name))
            .map(|a| (hosted_entrant(&a.name, &a.version), a.name))
            .collect();
        let new: Vec<NewHosted> = {
            let known = lock(&ladder.known);
            hosted
                .iter()
                .filter(|(name, _)| !known.contains(*name))
                .filter_map(|(name, agent)| {
                    let version = self.agents.version(agent)?;
                    (hosted_entrant(agent, &version) == *name).then(|| NewHosted {
                        name: name.clone(),
                        agent: agent.clone(),
                        version,
                    })
                })
                .collect()
        };
        if !new.is_empty() {
            let names: Vec<String> = new.iter().map(|h| h.name.clone()).collect();
            self.db.ensure_hosted(new, initial()).await?;
            lock(&ladder.known).extend(names);
        }
        Ok(hosted)
    }

    /// Starts one ladder match if there is room and a pair; whether it did.
    async fn schedule_one(&self) -> anyhow::Result<bool> {
        let ladder = &self.ladder;
        if ladder.running() >= ladder.concurrency() || !self.arena.has_room() {
            return Ok(false);
        }
        let hosted = self.hosted_entrants().await?;
        let entrants = self.db.entrants().await?;
        let booked: HashSet<String> = self.db.booked().await?.into_iter().collect();
        let avail: Vec<&Entrant> = entrants
            .iter()
            .filter(|e| !booked.contains(&e.name))
            .filter(|e| match e.kind.as_str() {
                HOSTED => hosted.contains_key(&e.name),
                // Called when seated; one that does not answer plays Stop.
                HTTP => true,
                _ => self.lobby.ladder_ready(&e.name),
            })
            .collect();
        let Some((a, b)) = choose(&avail, &mut rand::rng()) else {
            return Ok(false);
        };
        let (a, b) = (avail[a], avail[b]);
        let Some(slot) = self.arena.try_reserve() else {
            return Ok(false);
        };
        let id = arena::new_match_id();
        // Another replica may have booked either meanwhile: then look again.
        if !self.db.book(&id, &[a.name.clone(), b.name.clone()]).await? {
            return Ok(true);
        }
        let sides = ladder.sides(&a.name, &b.name);
        let by_name = |n: &str| if n == a.name { a } else { b };
        let side_entrants = [by_name(&sides[0]), by_name(&sides[1])];
        let remote_names: Vec<&str> = side_entrants
            .iter()
            .filter(|e| e.kind == REMOTE)
            .map(|e| e.name.as_str())
            .collect();
        let mut taken = match self.lobby.take_ladder(&remote_names) {
            Some(t) => t.into_iter(),
            // A connection left meanwhile: free the booking and try again.
            None => {
                self.db.set_status(&id, "expired").await?;
                return Ok(true);
            }
        };
        let mut seats = Vec::with_capacity(4);
        let mut remotes: Vec<Option<arena::Remote>> = (0..4).map(|_| None).collect();
        for (side, e) in side_entrants.iter().enumerate() {
            if e.kind == REMOTE {
                let [first, second] = taken.next().expect("one pair per remote entrant");
                remotes[side] = Some(first);
                remotes[side + 2] = Some(second);
            }
        }
        for seat in 0..4 {
            let e = side_entrants[seat % 2];
            seats.push(match (&e.kind[..], &e.agent) {
                // The entrant's name pins a policy's version (`ppo:NAME@VERSION`).
                (HOSTED, Some(_)) => Seat::Hosted(e.name.clone()),
                // Its first agent server plays its first seat (0 or 1), the other its second.
                (HTTP, Some(urls)) => {
                    let url = urls.split(' ').nth(seat / 2).unwrap_or_default();
                    Seat::Http(url.to_string())
                }
                _ => Seat::Remote,
            });
        }
        let mut deadline = ladder.settings.deadline;
        if seats.iter().any(|s| matches!(s, Seat::Http(_))) {
            // At least what the reference's DockerAgent waits.
            deadline = deadline.max(crate::http_seat::DEFAULT_DEADLINE);
        }
        let spec = MatchSpec {
            id,
            config: Config::by_name(DEFAULT_ENV).expect("a known env"),
            seed: rand::random(),
            deadline,
            seats,
            source: "ladder",
            room: None,
            created_at_ms: db::now_ms(),
            pace: ladder.settings.pace,
            owner: None,
        };
        lock(&ladder.matches).insert(spec.id.clone(), sides);
        self.arena.start(spec, remotes, slot);
        Ok(true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entrant(name: &str, rating: f64, games: u32) -> Entrant {
        Entrant {
            name: name.into(),
            kind: HOSTED.into(),
            agent: Some(name.into()),
            version: Some("1".into()),
            rating,
            uncertainty: 1.0,
            score: rating - 3.0,
            games,
            wins: 0,
            losses: 0,
            ties: 0,
            created_at_ms: 0,
            owner: None,
        }
    }

    #[test]
    fn pairing_takes_the_fewest_games_first_and_mostly_the_closest_rating() {
        let es = [
            entrant("a", 20.0, 5),
            entrant("b", 30.0, 1),
            entrant("c", 29.0, 4),
            entrant("d", 10.0, 6),
        ];
        let avail: Vec<&Entrant> = es.iter().collect();
        let mut rng = rand::rng();
        let mut against = HashMap::new();
        for _ in 0..2000 {
            let (x, y) = choose(&avail, &mut rng).unwrap();
            assert_eq!(avail[x].name, "b");
            *against.entry(avail[y].name.clone()).or_insert(0) += 1;
        }
        // Closest (c) 80% + a third of the 20% exploration; the others about 6.7% each.
        assert!(against["c"] > 1500, "{against:?}");
        assert!(against["a"] > 60 && against["d"] > 60, "{against:?}");
        assert_eq!(choose(&avail[..1], &mut rng), None);
    }

    #[test]
    fn sides_alternate_per_pair_and_names_and_tokens_check() {
        let l = Ladder::new(
            Settings {
                concurrency: 1,
                pace: Duration::ZERO,
                agents: vec!["static".into(), "ppo:*".into()],
                deadline: Duration::from_millis(100),
            },
            Vec::new(),
        );
        assert_eq!(l.sides("b", "a"), ["a", "b"]);
        assert_eq!(l.sides("a", "b"), ["b", "a"]);
        assert_eq!(l.sides("b", "a"), ["a", "b"]);
        assert!(l.enters("static") && l.enters("ppo:x") && !l.enters("simple"));
        assert_eq!(hosted_entrant("ppo:x", "ab12"), "ppo:x@ab12");
        assert_eq!(hosted_entrant("simple", "0.1.0"), "simple");
        assert!(check_name("bob_1.x-y").is_ok());
        assert!(check_name("").is_err() && check_name("a:b").is_err());
        assert!(check_name(&"x".repeat(65)).is_err());
    }
}
