//! Hosted agents by name: the engine's agents (through its registry) and one `ppo:<name>`
//! agent per ONNX policy file; and the `/act` sessions that keep a stateful agent (the
//! SimpleAgent remembers where it has been) or a policy's [`Seat`] (its memory, for a
//! feature layout that uses one, and its sampling generator) across the requests of one game.

use crate::access::quota::{Hold, OverQuota, Quotas, Resource};
use crate::access::Client;
use crate::batcher::{Batcher, Hosted};
use agents::{registry, Agent};
use policy::{Pick, Policy, PolicyAgent, Seat};
use rules::{Move, Observation};
use serde::Serialize;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, RwLock, Weak};
use std::time::{Duration, Instant};

/// Prefix of the names of ONNX policies.
pub const POLICY_PREFIX: &str = "ppo:";

/// Suffix of a policy's name (before any `@VERSION`) that makes it play actions sampled
/// from its distribution instead of its most likely one: `ppo:agent0+sample`. A policy
/// trained with PPO is a stochastic policy; greedy play can be much weaker.
pub const SAMPLE_SUFFIX: &str = "+sample";

/// Most `/act` sessions alive at once (an engine agent holds about 1.5 KB); a request that
/// would open one more is refused.
pub const MAX_SESSIONS: usize = 50_000;

/// Longest session id accepted.
pub const MAX_SESSION_ID: usize = 256;

/// One hosted agent as `GET /agents` lists it.
#[derive(Debug, Clone, Serialize, PartialEq, Eq, utoipa::ToSchema)]
pub struct AgentInfo {
    pub name: String,
    /// `builtin` or `onnx`.
    pub kind: String,
    pub version: String,
}

/// What a hosted name stands for.
#[derive(Clone)]
pub enum Resolved {
    /// One of the engine's agents (the registry's name).
    Builtin(&'static str),
    /// An ONNX policy with its batcher, and how the name asks it to play.
    Policy(Arc<Hosted>, Pick),
}

impl Resolved {
    /// The version that answers: the engine's, or the policy file's hash.
    pub fn version(&self) -> &str {
        match self {
            Resolved::Builtin(_) => BUILTIN_VERSION,
            Resolved::Policy(h, _) => h.policy.version(),
        }
    }
}

/// Why a session could not be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SessionError {
    #[error("session '{session}' plays agent '{owner}', not '{asked}'; use a new session id")]
    WrongAgent {
        session: String,
        owner: String,
        asked: String,
    },
    #[error("too many sessions ({MAX_SESSIONS} alive); try again once idle ones expire")]
    TooMany,
    #[error("session: must be 1 to {MAX_SESSION_ID} bytes")]
    BadId,
    #[error("{0}")]
    OverQuota(OverQuota),
}

/// Who uses a session: the session ids of different clients never meet (each client has
/// its own), and each session a client opens takes a place in its quota until it expires.
#[derive(Clone, Copy)]
pub struct SessionOwner<'a> {
    pub client: &'a Client,
    pub quotas: &'a Quotas,
}

/// The version of the engine's agents: the server's version.
pub const BUILTIN_VERSION: &str = env!("CARGO_PKG_VERSION");

/// How the agent host is set up (from the server's flags).
#[derive(Debug, Clone)]
pub struct Settings {
    /// The directory of ONNX policy files (`--policies`).
    pub policies: PathBuf,
    /// How long an `/act` session lives without use (`--session-idle-s`).
    pub session_idle: Duration,
    /// How long a batcher waits to gather rows (`--batch-window-us`; zero: no batching).
    pub batch_window: Duration,
    /// The largest batch of one inference (`--max-batch`).
    pub max_batch: usize,
    /// The agents' settings (`--search-ms`).
    pub options: registry::Options,
    /// Most planners ([`registry::PLANNERS`]: `search`) seated at once (`--search-seats`).
    pub planner_seats: usize,
}

/// The places for planners ([`registry::PLANNERS`]), which spend milliseconds of CPU per
/// move: a server-wide bound, as a client's own bounds (its running matches, its sockets)
/// do not bound what all clients together make the server think.
struct PlannerSeats {
    max: usize,
    taken: AtomicUsize,
}

impl PlannerSeats {
    /// A place, unless all are taken (the error names the bound).
    fn take(self: &Arc<Self>) -> Result<PlannerSeat, String> {
        let free = |n: usize| (n < self.max).then_some(n + 1);
        match self
            .taken
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, free)
        {
            Ok(_) => Ok(PlannerSeat(self.clone())),
            Err(_) => Err(self.full()),
        }
    }

    fn full(&self) -> String {
        format!(
            "all {} seats for planning agents (search) are playing (the server's \
             --search-seats); try again when a match ends",
            self.max
        )
    }
}

/// One place of [`PlannerSeats`], given back when dropped.
struct PlannerSeat(Arc<PlannerSeats>);

impl Drop for PlannerSeat {
    fn drop(&mut self) {
        self.0.taken.fetch_sub(1, Ordering::AcqRel);
    }
}

/// A planner holding its place for as long as it plays.
struct Seated {
    agent: Box<dyn Agent>,
    _seat: PlannerSeat,
}

impl Agent for Seated {
    fn act(&mut self, obs: &Observation) -> rules::Action {
        self.agent.act(obs)
    }
    fn message(&mut self) -> Option<rules::state::Message> {
        self.agent.message()
    }
    fn reset(&mut self) {
        self.agent.reset();
    }
}

/// Whether `name` is a planner ([`registry::PLANNERS`]): it plays only in matches (where
/// its seats are bounded), not per request.
pub fn is_planner(name: &str) -> bool {
    registry::PLANNERS.iter().any(|(n, _)| *n == name)
}

/// The engine's agents by name: the hosted ones, then the planners.
fn engine_agents() -> impl Iterator<Item = &'static (&'static str, &'static str)> {
    registry::AGENTS.iter().chain(&registry::PLANNERS)
}

/// The agents this server hosts.
pub struct AgentHost {
    /// The policies by agent name. A swap replaces one entry; requests that resolved the
    /// old one keep it (and its batcher) until they finish.
    policies: RwLock<BTreeMap<String, Arc<Hosted>>>,
    window: Duration,
    max_batch: usize,
    sessions: Arc<Sessions>,
    options: registry::Options,
    planners: Arc<PlannerSeats>,
}

/// Why a new policy was not swapped in.
#[derive(Debug, thiserror::Error)]
pub enum SwapError {
    #[error("policy name '{0}': use 1 to 64 letters, digits, '_', '-' or '.'")]
    BadName(String),
    #[error("the model was refused, the previous version stays: {0:#}")]
    BadModel(anyhow::Error),
    #[error("saving the model: {0:#}")]
    Io(anyhow::Error),
}

/// What a swap did.
#[derive(Debug, Clone, Serialize, PartialEq, Eq, utoipa::ToSchema)]
pub struct Swapped {
    pub agent: String,
    pub version: String,
    /// The version it replaced, if the name was hosted.
    pub previous: Option<String>,
}

impl AgentHost {
    /// The engine's agents and the policies in `settings.policies` (each checked on load; a
    /// file that does not load is an error naming it). Inside a tokio runtime it also starts
    /// the sweeper that drops idle sessions.
    pub fn new(settings: &Settings) -> anyhow::Result<AgentHost> {
        let sessions = Arc::new(Sessions::new(settings.session_idle));
        if let Ok(rt) = tokio::runtime::Handle::try_current() {
            rt.spawn(sweep(Arc::downgrade(&sessions)));
        }
        let host = AgentHost {
            policies: RwLock::default(),
            window: settings.batch_window,
            max_batch: settings.max_batch,
            sessions,
            options: settings.options,
            planners: Arc::new(PlannerSeats {
                max: settings.planner_seats,
                taken: AtomicUsize::new(0),
            }),
        };
        for p in policy::load_dir(&settings.policies)? {
            tracing::info!(name = p.name(), version = p.version(), path = %p.path().display(), "policy loaded");
            host.install(p);
        }
        Ok(host)
    }

    /// Hosts `p` under its name (with a batcher when batching is on and `p` runs on
    /// tract), replacing what was there; returns the replaced one. A file evaluated by
    /// skipping zeros is never batched: its rows cost the same alone or together, so a
    /// batch would only add the hand-off to the batching thread (README, issue 21 part 4).
    fn install(&self, p: Policy) -> Option<Arc<Hosted>> {
        let p = Arc::new(p);
        let batcher = (!self.window.is_zero() && self.max_batch > 1 && !p.skips_zeros())
            .then(|| Batcher::new(p.clone(), self.window, self.max_batch));
        let hosted = Arc::new(Hosted { policy: p, batcher });
        self.policies
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .insert(hosted.policy.name().to_string(), hosted)
    }

    fn read(&self) -> std::sync::RwLockReadGuard<'_, BTreeMap<String, Arc<Hosted>>> {
        self.policies.read().unwrap_or_else(|e| e.into_inner())
    }

    /// Checks the ONNX `bytes` as policy `ppo:<name>` (it must load and play sample
    /// observations), saves them as `<name>.onnx` in `dir` (so a restart hosts them too)
    /// and swaps them in atomically. A refused model changes nothing. Blocking: call it off
    /// the async workers.
    pub fn swap_policy(&self, dir: &Path, name: &str, bytes: &[u8]) -> Result<Swapped, SwapError> {
        let valid = (1..=64).contains(&name.len())
            && !name.starts_with('.')
            && name
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b"_-.".contains(&b));
        if !valid {
            return Err(SwapError::BadName(name.to_string()));
        }
        let agent = format!("{POLICY_PREFIX}{name}");
        let mut policy = Policy::from_bytes(&agent, bytes).map_err(SwapError::BadModel)?;
        let path = dir.join(format!("{name}.onnx"));
        let tmp = dir.join(format!(".{name}.onnx.partial"));
        std::fs::create_dir_all(dir)
            .and_then(|()| std::fs::write(&tmp, bytes))
            .and_then(|()| std::fs::rename(&tmp, &path))
            .map_err(|e| SwapError::Io(anyhow::anyhow!("{}: {e}", path.display())))?;
        policy.set_path(&path);
        let version = policy.version().to_string();
        let previous = self.install(policy).map(|h| h.policy.version().to_string());
        tracing::info!(%agent, %version, ?previous, "policy swapped in");
        Ok(Swapped {
            agent,
            version,
            previous,
        })
    }

    /// Every hosted agent.
    pub fn list(&self) -> Vec<AgentInfo> {
        let builtin = engine_agents().map(|(name, _)| AgentInfo {
            name: name.to_string(),
            kind: "builtin".into(),
            version: BUILTIN_VERSION.into(),
        });
        let policies = self.read();
        let onnx = policies.values().map(|h| AgentInfo {
            name: h.policy.name().to_string(),
            kind: "onnx".into(),
            version: h.policy.version().to_string(),
        });
        builtin.chain(onnx).collect()
    }

    /// Every hosted name, builtin first.
    pub fn names(&self) -> Vec<String> {
        engine_agents()
            .map(|(n, _)| n.to_string())
            .chain(self.read().keys().cloned())
            .collect()
    }

    fn unknown(&self, name: &str) -> String {
        format!(
            "unknown agent '{name}': known agents are {}",
            self.names().join(", ")
        )
    }

    /// What `name` stands for; the error lists the hosted names.
    ///
    /// A policy name may pin a version, `ppo:NAME@VERSION`: it resolves only while that
    /// version is the one hosted (so a match or a ladder entrant never plays a checkpoint
    /// swapped in after it was chosen).
    pub fn resolve(&self, name: &str) -> Result<Resolved, String> {
        if let Some((n, _)) = engine_agents().find(|(n, _)| *n == name) {
            return Ok(Resolved::Builtin(n));
        }
        let (base, pinned) = match name.split_once('@') {
            Some((base, version)) => (base, Some(version)),
            None => (name, None),
        };
        let (base, play) = match base.strip_suffix(SAMPLE_SUFFIX) {
            Some(base) => (base, Pick::Sample),
            None => (base, Pick::Greedy),
        };
        let found = self.read().get(base).cloned();
        match (found, pinned) {
            (Some(h), Some(v)) if h.policy.version() != v => Err(format!(
                "agent '{name}': version {v} of {base} is no longer hosted (now {})",
                h.policy.version()
            )),
            (Some(h), _) => Ok(Resolved::Policy(h, play)),
            (None, _) => Err(self.unknown(name)),
        }
    }

    /// The version of a hosted agent now.
    pub fn version(&self, name: &str) -> Option<String> {
        match self.read().get(name) {
            Some(h) => Some(h.policy.version().to_string()),
            None => engine_agents()
                .any(|(n, _)| *n == name)
                .then(|| BUILTIN_VERSION.to_string()),
        }
    }

    /// The policy hosted as `name` (`ppo:<stem>`) now.
    pub fn policy(&self, name: &str) -> Option<Arc<Hosted>> {
        self.read().get(name).cloned()
    }

    /// Whether `name` is hosted, and for a planner whether a seat is free now; the error
    /// lists the hosted names or names the bound.
    pub fn check(&self, name: &str) -> Result<(), String> {
        self.resolve(name)?;
        if is_planner(name) && self.planners.taken.load(Ordering::Acquire) >= self.planners.max {
            return Err(self.planners.full());
        }
        Ok(())
    }

    /// A new agent of `name` for one game (or one `/act` session), seeded by `seed`. A
    /// policy's agent is greedy (sampling, from `seed`, when the name ends in
    /// [`SAMPLE_SUFFIX`]) and runs its own inference (no batching).
    pub fn create(&self, name: &str, seed: u64) -> Result<Box<dyn Agent>, String> {
        match self.resolve(name)? {
            Resolved::Builtin(n) if is_planner(n) => {
                let seat = self.planners.take()?;
                let agent =
                    registry::create_with(n, seed, self.options).map_err(|e| e.to_string())?;
                Ok(Box::new(Seated { agent, _seat: seat }))
            }
            Resolved::Builtin(n) => {
                registry::create_with(n, seed, self.options).map_err(|e| e.to_string())
            }
            Resolved::Policy(h, pick) => {
                Ok(Box::new(PolicyAgent::new(h.policy.clone(), pick, seed)))
            }
        }
    }

    /// Plays `obs` with the agent of session `session`, which is created (agent `agent`,
    /// seeded by `seed()`) when the session is new or has been idle too long.
    pub fn act_in_session(
        &self,
        owner: SessionOwner<'_>,
        session: &str,
        agent: &'static str,
        seed: impl FnOnce() -> u64,
        obs: &Observation,
    ) -> Result<Move, SessionError> {
        let entry = self.sessions.get_or_open(owner, session, agent, || {
            Held::Agent(registry::create(agent, seed()).expect("a registry name creates an agent"))
        })?;
        let mut held = entry.lock();
        match &mut *held {
            Held::Agent(a) => Ok(a.play(obs)),
            Held::Seat(_) => Err(entry.wrong_agent(session, agent)),
        }
    }

    /// The seat that plays policy `agent` for `session`: the session's own (opened with
    /// `make` when new), kept for its next request, when there is a session and the
    /// policy's layout remembers; otherwise a fresh one from `make`, and no session is
    /// opened.
    pub fn policy_seat(
        &self,
        owner: SessionOwner<'_>,
        session: Option<&str>,
        agent: &str,
        make: impl FnOnce() -> Seat,
    ) -> Result<SessionSeat, SessionError> {
        let fresh = make();
        let Some(session) = session.filter(|_| fresh.layout().uses_memory()) else {
            return Ok(SessionSeat::Fresh(fresh));
        };
        let entry = self
            .sessions
            .get_or_open(owner, session, agent, || Held::Seat(fresh))?;
        if matches!(*entry.lock(), Held::Agent(_)) {
            return Err(entry.wrong_agent(session, agent));
        }
        Ok(SessionSeat::Kept(entry))
    }

    /// Sessions alive now (expired ones count until swept).
    pub fn session_count(&self) -> usize {
        self.sessions.len()
    }

    /// Whether `client`'s session `id` is alive here.
    pub fn holds_session(&self, client: &Client, id: &str) -> bool {
        self.sessions.holds(&session_key(client, id))
    }

    /// The keys ([`session_key`]) of the sessions alive here.
    pub fn session_keys(&self) -> Vec<String> {
        self.sessions.live_keys()
    }

    /// Drops the sessions idle for longer than the idle timeout; returns how many.
    pub fn sweep_sessions(&self) -> usize {
        self.sessions.sweep()
    }
}

// ---------------------------------------------------------------------------------------
// Sessions
// ---------------------------------------------------------------------------------------

/// The key of `client`'s session `id`: session ids are per client, so two clients may
/// each have a session `a`.
pub fn session_key(client: &Client, id: &str) -> String {
    format!("{}\n{id}", client.owner())
}

/// What a session keeps between requests.
enum Held {
    /// An engine agent, which plays the requests itself.
    Agent(Box<dyn Agent>),
    /// A policy's seat: its memory of the game so far and its sampling generator.
    Seat(Seat),
}

/// A policy seat for one request: a session's, or a fresh one for this request only.
pub enum SessionSeat {
    Fresh(Seat),
    Kept(Arc<Session>),
}

impl SessionSeat {
    /// Runs `f` on the seat (under the session's lock for a kept one).
    pub fn with<R>(&mut self, f: impl FnOnce(&mut Seat) -> R) -> R {
        match self {
            SessionSeat::Fresh(seat) => f(seat),
            SessionSeat::Kept(session) => match &mut *session.lock() {
                Held::Seat(seat) => f(seat),
                Held::Agent(_) => unreachable!("policy_seat returns only policy sessions"),
            },
        }
    }
}

/// One `/act` session.
pub struct Session {
    /// The agent the session plays (the same name always makes the same kind of [`Held`]).
    agent_name: Box<str>,
    /// Milliseconds since the store's start at the last use.
    last_used: AtomicU64,
    held: Mutex<Held>,
    /// Its place in its owner's quota of sessions.
    _place: Hold,
}

impl Session {
    fn lock(&self) -> std::sync::MutexGuard<'_, Held> {
        self.held.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn wrong_agent(&self, session: &str, asked: &str) -> SessionError {
        SessionError::WrongAgent {
            session: session.to_string(),
            owner: self.agent_name.to_string(),
            asked: asked.to_string(),
        }
    }
}

struct Sessions {
    start: Instant,
    idle: Duration,
    map: Mutex<HashMap<String, Arc<Session>>>,
}

impl Sessions {
    fn new(idle: Duration) -> Sessions {
        Sessions {
            start: Instant::now(),
            idle,
            map: Mutex::new(HashMap::new()),
        }
    }

    fn now_ms(&self) -> u64 {
        self.start.elapsed().as_millis() as u64
    }

    fn expired(&self, s: &Session, now_ms: u64) -> bool {
        now_ms.saturating_sub(s.last_used.load(Ordering::Relaxed)) > self.idle.as_millis() as u64
    }

    fn get_or_open(
        &self,
        owner: SessionOwner<'_>,
        id: &str,
        agent: &str,
        make: impl FnOnce() -> Held,
    ) -> Result<Arc<Session>, SessionError> {
        if id.is_empty() || id.len() > MAX_SESSION_ID {
            return Err(SessionError::BadId);
        }
        let (raw, key) = (id, session_key(owner.client, id));
        let id = key.as_str();
        let now = self.now_ms();
        let mut map = self.map.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(s) = map.get(id) {
            if !self.expired(s, now) {
                if &*s.agent_name != agent {
                    return Err(s.wrong_agent(raw, agent));
                }
                s.last_used.store(now, Ordering::Relaxed);
                return Ok(s.clone());
            }
            map.remove(id);
        }
        if map.len() >= MAX_SESSIONS {
            // Make room from idle sessions before refusing.
            map.retain(|_, s| !self.expired(s, now));
            if map.len() >= MAX_SESSIONS {
                return Err(SessionError::TooMany);
            }
        }
        let place = owner
            .quotas
            .hold(owner.client, Resource::ActSessions)
            .map_err(SessionError::OverQuota)?;
        let s = Arc::new(Session {
            agent_name: agent.into(),
            last_used: AtomicU64::new(now),
            held: Mutex::new(make()),
            _place: place,
        });
        map.insert(id.to_string(), s.clone());
        Ok(s)
    }

    fn len(&self) -> usize {
        self.map.lock().unwrap_or_else(|p| p.into_inner()).len()
    }

    /// The keys of the sessions alive now.
    fn live_keys(&self) -> Vec<String> {
        let now = self.now_ms();
        let map = self.map.lock().unwrap_or_else(|p| p.into_inner());
        map.iter()
            .filter(|(_, s)| !self.expired(s, now))
            .map(|(k, _)| k.clone())
            .collect()
    }

    fn holds(&self, key: &str) -> bool {
        let now = self.now_ms();
        let map = self.map.lock().unwrap_or_else(|p| p.into_inner());
        map.get(key).is_some_and(|s| !self.expired(s, now))
    }

    fn sweep(&self) -> usize {
        let now = self.now_ms();
        let mut map = self.map.lock().unwrap_or_else(|p| p.into_inner());
        let before = map.len();
        map.retain(|_, s| !self.expired(s, now));
        before - map.len()
    }
}

/// Sweeps idle sessions every quarter of the idle timeout (0.25 s to 30 s) while the store
/// lives.
async fn sweep(sessions: Weak<Sessions>) {
    let every = match sessions.upgrade() {
        Some(s) => (s.idle / 4).clamp(Duration::from_millis(250), Duration::from_secs(30)),
        None => return,
    };
    let mut tick = tokio::time::interval(every);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tick.tick().await;
        let Some(s) = sessions.upgrade() else { return };
        let n = s.sweep();
        if n > 0 {
            tracing::debug!(expired = n, "idle /act sessions dropped");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A host of the engine's agents only (its policies directory does not exist).
    fn host() -> AgentHost {
        AgentHost::new(&Settings {
            options: registry::Options::default(),
            planner_seats: 2,
            policies: std::env::temp_dir().join("pommer-hosted-unit/policies"),
            session_idle: Duration::from_secs(300),
            batch_window: Duration::from_micros(500),
            max_batch: 64,
        })
        .unwrap()
    }

    #[test]
    fn planners_take_a_seat_each_while_they_play_and_give_it_back() {
        let h = host();
        let a = h.create("search", 1).unwrap();
        let b = h.create("search", 2).unwrap();
        for refused in [
            h.create("search", 3).err().unwrap(),
            h.check("search").unwrap_err(),
        ] {
            assert!(
                refused.contains("all 2 seats") && refused.contains("--search-seats"),
                "{refused}"
            );
        }
        assert!(
            h.create("simple", 3).is_ok(),
            "other agents are not bounded"
        );
        drop(a);
        assert!(h.check("search").is_ok());
        let c = h.create("search", 3).unwrap();
        drop((b, c));
        assert_eq!(h.planners.taken.load(Ordering::Acquire), 0);
    }

    #[test]
    fn builtin_agents_are_listed_and_created_and_unknown_names_list_the_known() {
        let h = host();
        let names: Vec<String> = h.list().into_iter().map(|a| a.name).collect();
        assert_eq!(
            names,
            [
                "static",
                "random",
                "simple",
                "smart_simple",
                "smart_simple_nobomb",
                "talker",
                "search"
            ]
        );
        assert!(h.create("smart_simple", 3).is_ok());
        let err = h.check("ppo:nope").unwrap_err();
        assert_eq!(
            err,
            "unknown agent 'ppo:nope': known agents are static, random, simple, smart_simple, smart_simple_nobomb, talker, search"
        );
        assert_eq!(h.version("simple").as_deref(), Some(BUILTIN_VERSION));
        assert_eq!(h.version("nope"), None);
    }

    #[test]
    fn sessions_keep_their_agent_refuse_another_and_expire() {
        let sessions = Sessions::new(Duration::from_millis(300));
        let quotas = test_quotas(2);
        let alice = Client::Key("alice".into());
        let owner = SessionOwner {
            client: &alice,
            quotas: &quotas,
        };
        let make = |name: &str| Held::Agent(registry::create(name, 1).unwrap());
        let a = sessions
            .get_or_open(owner, "a", "simple", || make("simple"))
            .unwrap();
        let again = sessions
            .get_or_open(owner, "a", "simple", || make("simple"))
            .unwrap();
        assert!(Arc::ptr_eq(&a, &again), "the same agent");
        assert_eq!(sessions.len(), 1);
        let err = sessions
            .get_or_open(owner, "a", "random", || make("random"))
            .err()
            .unwrap();
        assert!(matches!(err, SessionError::WrongAgent { .. }), "{err}");
        assert_eq!(
            sessions
                .get_or_open(owner, "", "simple", || make("simple"))
                .err(),
            Some(SessionError::BadId)
        );
        assert_eq!(sessions.sweep(), 0);
        std::thread::sleep(Duration::from_millis(400));
        // Idle too long: the id is free again, for another agent too.
        let b = sessions
            .get_or_open(owner, "a", "random", || make("random"))
            .unwrap();
        assert!(!Arc::ptr_eq(&a, &b));
        std::thread::sleep(Duration::from_millis(400));
        assert_eq!(sessions.sweep(), 1);
        assert_eq!(sessions.len(), 0);
        // A session's place is given back once nothing uses it any more.
        assert_eq!(quotas.held(&alice, Resource::ActSessions), 2);
        drop((a, again, b));
        assert_eq!(quotas.held(&alice, Resource::ActSessions), 0, "given back");
    }

    fn test_quotas(sessions: usize) -> Quotas {
        let limits = crate::config::QuotaLimits {
            rate: 0,
            burst: 0,
            sockets: 1,
            waiting_matches: 1,
            running_matches: 1,
            act_sessions: sessions,
            ladder_entrants: 1,
        };
        Quotas::new(limits.clone(), limits, 0)
    }

    #[test]
    fn clients_have_their_own_session_ids_and_a_quota_of_them() {
        let sessions = Sessions::new(Duration::from_secs(300));
        let quotas = test_quotas(2);
        let (alice, bob) = (Client::Key("alice".into()), Client::Key("bob".into()));
        let of = |client| SessionOwner {
            client,
            quotas: &quotas,
        };
        let make = || Held::Agent(registry::create("simple", 1).unwrap());
        let a = sessions
            .get_or_open(of(&alice), "x", "simple", make)
            .unwrap();
        let b = sessions.get_or_open(of(&bob), "x", "simple", make).unwrap();
        assert!(
            !Arc::ptr_eq(&a, &b),
            "the same id, two clients, two sessions"
        );
        sessions
            .get_or_open(of(&alice), "y", "simple", make)
            .unwrap();
        // Reusing a session costs nothing; a third one is over the quota.
        sessions
            .get_or_open(of(&alice), "x", "simple", make)
            .unwrap();
        let e = sessions
            .get_or_open(of(&alice), "z", "simple", make)
            .err()
            .unwrap();
        assert!(
            matches!(&e, SessionError::OverQuota(o) if o.quota == "act_sessions"),
            "{e}"
        );
        sessions.get_or_open(of(&bob), "z", "simple", make).unwrap();
    }

    #[test]
    fn a_host_plays_in_sessions() {
        let h = host();
        let obs = rules::Game::new(rules::Config::team())
            .unwrap()
            .new_initial_state(1)
            .observation(0);
        let mut fresh = registry::create("simple", 7).unwrap();
        let quotas = test_quotas(1);
        let owner = SessionOwner {
            client: &Client::Admin,
            quotas: &quotas,
        };
        for _ in 0..3 {
            let got = h.act_in_session(owner, "s", "simple", || 7, &obs).unwrap();
            assert_eq!(got, fresh.play(&obs));
        }
        assert_eq!(h.session_count(), 1);
    }
}
