//! Matchmaking: the public room, named rooms, our rooms with hosted agents (`vs:<agent>`,
//! `team:<agent>:<tag>`), the seats of matches made over HTTP (`match:<id>:<token>`,
//! each remote seat's token told only to the match's maker) and the
//! ladder's rooms (`ladder:<token>`: the two connections of a remote entrant, waiting for
//! the ladder's scheduler to seat them, see [`crate::ladder`]; the connection's handler
//! reads the token, [`Lobby::join_ladder`] seats the entrant's connection).
//!
//! `vs:` and `team:` rooms take options after `?`: `vs:simple?deadline_ms=2000` gives the
//! match that per-move deadline (a human playing from the browser needs more than a
//! program). A `vs:` room may name its three opponents one by one, each a hosted agent or
//! an agent server at a URL ([`crate::http_seat`]: `vs:http://h:1,http://h:2,simple`;
//! one server per seat, as the reference's docker agents), see [`vs_opponents`]; the
//! connection's handler checks who may name URLs and where they go before joining.
//!
//! As in the reference server, a player registers by joining (and gets a `player_id`),
//! the public room and each named room start a match as soon as four players wait, in the
//! order they joined (seat 0 first), and a player that disconnects while waiting leaves
//! its room. Unlike the reference, which checks every 2 s, a match starts the moment its
//! last player joins. A match made over HTTP that its players do not fill within
//! `--join-timeout-s` expires.

use crate::access::quota::{Hold, Resource};
use crate::access::same_secret;
use crate::arena::{self, Arena, MatchSpec, Remote, Seat, DEFAULT_ENV};
use crate::db::{self, Db};
use crate::error_throttled;
use crate::faults::{LogThrottle, LOG_INTERVAL};
use crate::hosted::AgentHost;
use rules::Config;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::mpsc;

/// A player waiting for its match.
struct Waiter {
    conn: u64,
    player_id: String,
    events: mpsc::UnboundedSender<arena::Event>,
}

impl Waiter {
    fn remote(self) -> Remote {
        Remote {
            player_id: self.player_id,
            events: self.events,
        }
    }
}

/// A match made over HTTP, waiting for its remote players.
struct Pending {
    spec: MatchSpec,
    /// Per remote seat, its join token.
    tokens: Vec<(usize, String)>,
    /// The players seated so far, by seat.
    joined: Vec<(usize, Waiter)>,
    /// Its place in its owner's quota of waiting matches.
    quota: Option<Hold>,
}

impl Pending {
    /// The remote seat whose token is `token`.
    fn seat_of(&self, token: &str) -> Option<usize> {
        self.tokens
            .iter()
            .find(|(_, t)| same_secret(t, token))
            .map(|&(seat, _)| seat)
    }
}

/// Where a registered player waits.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Place {
    Public,
    Room(String),
    Pending(String),
    /// A ladder entrant's connection, by entrant name.
    Ladder(String),
    /// Seated in a running match.
    Playing,
}

#[derive(Default)]
struct Inner {
    public: Vec<Waiter>,
    rooms: HashMap<String, Vec<Waiter>>,
    pending: HashMap<String, Pending>,
    /// The waiting connections of each remote ladder entrant (at most two).
    ladder: HashMap<String, Vec<Waiter>>,
    /// Every registered player's connection and where it is.
    registered: HashMap<u64, Place>,
}

/// What a room name asks for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RoomKind {
    /// Four players (the reference's rooms).
    Plain,
    /// `vs:<agent>` or `vs:<a>,<b>,<c>`: this player in seat 0, the opponents (see
    /// [`vs_opponents`]) in seats 1, 2, 3; starts at once.
    Vs(String),
    /// `team:<agent>:<tag>`: the first two players in seats 0 and 2, `<agent>` in 1 and 3.
    Team(String),
    /// `match:<id>:<token>`: the remote seat whose join token is `token` of match `id`,
    /// made with `POST /matches`.
    Api { id: String, token: Option<String> },
    /// `ladder:<token>`: a remote ladder entrant's connection.
    Ladder(String),
}

/// Longest per-move deadline a room option may ask for.
pub const MAX_ROOM_DEADLINE_MS: u64 = 60_000;

/// The options of a `vs:` or `team:` room (after `?`, `key=value` joined by `&`): the
/// per-move deadline, when it sets one.
pub fn room_deadline(name: &str) -> Result<Option<Duration>, String> {
    let Some((_, opts)) = name.split_once('?') else {
        return Ok(None);
    };
    let mut deadline = None;
    for opt in opts.split('&').filter(|o| !o.is_empty()) {
        match opt.split_once('=') {
            Some(("deadline_ms", v)) => match v.parse::<u64>() {
                Ok(ms) if (1..=MAX_ROOM_DEADLINE_MS).contains(&ms) => {
                    deadline = Some(Duration::from_millis(ms))
                }
                _ => {
                    return Err(format!(
                        "room option deadline_ms: expected milliseconds 1..={MAX_ROOM_DEADLINE_MS}, found '{v}'"
                    ))
                }
            },
            _ => {
                return Err(format!(
                    "unknown room option '{opt}' (options are deadline_ms=MS)"
                ))
            }
        }
    }
    Ok(deadline)
}

/// The opponents in seats 1, 2 and 3 of room `vs:<spec>`: one agent name for all three, or
/// three seats joined by `,`, each a hosted agent's name or an agent server's `http://`
/// URL (not checked here for who may name it, see [`crate::http_seat::HttpSeats::check`]).
/// An agent server plays one agent, so a URL may fill only one seat.
pub fn vs_opponents(spec: &str) -> Result<[Seat; 3], String> {
    let seat = |part: &str| {
        // Anything with a scheme is meant as a URL: Target says what is wrong with it.
        if part.contains("://") {
            crate::http_seat::Target::parse(part).map(|t| Seat::Http(t.url().to_string()))
        } else {
            Ok(Seat::Hosted(part.to_string()))
        }
    };
    let parts: Vec<&str> = spec.split(',').collect();
    let seats = match parts[..] {
        [one] => match seat(one)? {
            Seat::Http(url) => {
                return Err(format!(
                    "vs:{url}: an agent server plays one agent (as the reference's \
                     DockerAgentRunner); name one for each seat, vs:URL1,URL2,URL3"
                ))
            }
            s => [s.clone(), s.clone(), s],
        },
        [a, b, c] => [seat(a)?, seat(b)?, seat(c)?],
        _ => {
            return Err(format!(
                "vs:{spec}: name one agent or three seats joined by ',' (found {})",
                parts.len()
            ))
        }
    };
    for (i, s) in seats.iter().enumerate() {
        if matches!(s, Seat::Http(_)) && seats[..i].contains(s) {
            return Err(format!(
                "vs:{spec}: {} plays another seat already: an agent server plays one agent, \
                 give each seat its own",
                s.name()
            ));
        }
    }
    Ok(seats)
}

impl RoomKind {
    /// The kind of room `name`.
    pub fn of(name: &str) -> RoomKind {
        if let Some(token) = name.strip_prefix("ladder:") {
            return RoomKind::Ladder(token.to_string());
        }
        let name = name.split_once('?').map_or(name, |(base, _)| base);
        if let Some(agent) = name.strip_prefix("vs:") {
            RoomKind::Vs(agent.to_string())
        } else if let Some(rest) = name.strip_prefix("team:") {
            let agent = rest.split_once(':').map_or(rest, |(a, _)| a);
            RoomKind::Team(agent.to_string())
        } else if let Some(rest) = name.strip_prefix("match:") {
            let (id, token) = match rest.split_once(':') {
                Some((id, token)) => (id, Some(token.to_string())),
                None => (rest, None),
            };
            RoomKind::Api {
                id: id.to_string(),
                token,
            }
        } else {
            RoomKind::Plain
        }
    }
}

/// The answer to a join.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Joined {
    /// Registered: `{"intent":13,"player_id":..,"mode":..}`.
    Registered { player_id: String, mode: String },
    /// `{"intent":12}`.
    Full,
    /// `{"intent":11}`, with the reason.
    Fail(String),
}

/// The lobby's limits (from the server's flags).
#[derive(Debug, Clone)]
pub struct Limits {
    /// Most players registered at once (`--max-players`).
    pub max_players: usize,
    /// The per-move deadline of the matches it starts, unless a room asks for another
    /// (`--deadline-ms`).
    pub deadline: Duration,
    /// How long a match made over HTTP waits for its players (`--join-timeout-s`).
    pub join_timeout: Duration,
}

/// A match to start with waiting players.
struct Group<'r> {
    seats: Vec<Seat>,
    /// The players by seat (`None` for a hosted seat).
    players: Vec<Option<Waiter>>,
    source: &'static str,
    room: Option<&'r str>,
    deadline: Duration,
}

/// The players waiting for matches.
pub struct Lobby {
    inner: Mutex<Inner>,
    limits: Limits,
    /// Where an expired match is recorded.
    db: Db,
}

impl Lobby {
    /// A lobby with `limits`, recording in `db` the matches that expire.
    pub fn new(limits: Limits, db: Db) -> Lobby {
        Lobby {
            inner: Mutex::new(Inner::default()),
            limits,
            db,
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Registered players (waiting or playing), as the reference's `check` counts them.
    pub fn players(&self) -> usize {
        self.lock().registered.len()
    }

    /// Players waiting in the public room.
    pub fn public_waiting(&self) -> usize {
        self.lock().public.len()
    }

    /// Adds a match made over HTTP, whose remote seats players fill by joining room
    /// `match:<id>:<token>` with their seat's token; it expires (status `expired`, the
    /// players who joined told) if they do not within the join timeout.
    pub fn add_pending(self: &Arc<Self>, waiting: arena::Waiting) {
        let id = waiting.spec.id.clone();
        self.lock().pending.insert(
            id.clone(),
            Pending {
                spec: waiting.spec,
                tokens: waiting.tokens,
                joined: Vec::new(),
                quota: waiting.quota,
            },
        );
        let lobby = self.clone();
        tokio::spawn(async move {
            tokio::time::sleep(lobby.limits.join_timeout).await;
            if let Some(spec) = lobby.expire_pending(&id) {
                tracing::info!(match_id = %id, "no players joined in time: expired");
                if let Err(e) = lobby.db.upsert_match(spec.record("expired", None)).await {
                    // Left `waiting`; the next start marks it expired.
                    static FAILED: LogThrottle = LogThrottle::new(LOG_INTERVAL);
                    error_throttled!(FAILED, match_id = %id, "recording the expiry: {e:#}");
                }
            }
        });
    }

    /// Registers connection `conn` in the public room (`room` `None`) or room `room`, and
    /// starts the match it completes in `arena`; `agents` checks the agents that `vs:` and
    /// `team:` rooms name. Ladder rooms are joined with [`Lobby::join_ladder`].
    pub fn join(
        &self,
        arena: &Arc<Arena>,
        agents: &AgentHost,
        conn: u64,
        events: mpsc::UnboundedSender<arena::Event>,
        room: Option<&str>,
    ) -> Joined {
        let deadline = match self.room_deadline(agents, room) {
            Ok(d) => d,
            Err(e) => return Joined::Fail(e),
        };
        let mut g = self.lock();
        let waiter = match self.admit(&g, arena, conn, events) {
            Ok(w) => w,
            Err(refused) => return refused,
        };
        let player_id = waiter.player_id.clone();
        let g = &mut *g;
        // Every room plays the default env but a match made over HTTP, which plays its own.
        let default_mode = || DEFAULT_ENV.to_string();
        let placed = match room {
            None => self.join_public(arena, g, waiter).map(|()| default_mode()),
            Some(name) => match RoomKind::of(name) {
                RoomKind::Plain => self
                    .join_room(arena, g, waiter, name)
                    .map(|()| default_mode()),
                RoomKind::Vs(agent) => self
                    .join_vs(arena, g, waiter, agent, name, deadline)
                    .map(|()| default_mode()),
                RoomKind::Team(agent) => self
                    .join_team(arena, g, waiter, agent, name, deadline)
                    .map(|()| default_mode()),
                RoomKind::Api { id, token } => {
                    self.join_match(arena, g, waiter, &id, token.as_deref())
                }
                RoomKind::Ladder(_) => Err(Joined::Fail(
                    "a ladder room is joined with its entrant's token (Lobby::join_ladder)".into(),
                )),
            },
        };
        match placed {
            Ok(mode) => Joined::Registered { player_id, mode },
            Err(refused) => {
                // Not registered after all: refused, or no place for the match (taken
                // meanwhile by a match made over HTTP); the others keep waiting.
                remove_waiter(g, conn);
                g.registered.remove(&conn);
                refused
            }
        }
    }

    /// The per-move deadline of a match in `room`: a `vs:` or `team:` room's option, once
    /// its agents are known to be hosted; with an agent server among its opponents, the
    /// reference `DockerAgent`'s unless the room asks for another; the lobby's otherwise.
    fn room_deadline(&self, agents: &AgentHost, room: Option<&str>) -> Result<Duration, String> {
        let Some(name) = room else {
            return Ok(self.limits.deadline);
        };
        let mut default = self.limits.deadline;
        match RoomKind::of(name) {
            RoomKind::Vs(spec) => {
                for seat in vs_opponents(&spec)? {
                    match seat {
                        Seat::Hosted(agent) => agents.check(&agent)?,
                        _ => default = crate::http_seat::DEFAULT_DEADLINE,
                    }
                }
            }
            RoomKind::Team(agent) => agents.check(&agent)?,
            _ => return Ok(self.limits.deadline),
        }
        Ok(room_deadline(name)?.unwrap_or(default))
    }

    /// A new waiter for connection `conn`, unless it is registered already or the server
    /// is full.
    fn admit(
        &self,
        g: &Inner,
        arena: &Arena,
        conn: u64,
        events: mpsc::UnboundedSender<arena::Event>,
    ) -> Result<Waiter, Joined> {
        if g.registered.contains_key(&conn) {
            return Err(Joined::Fail(
                "this connection already waits for or plays a match".into(),
            ));
        }
        if g.registered.len() >= self.limits.max_players || !arena.has_room() {
            return Err(Joined::Full);
        }
        Ok(Waiter {
            conn,
            player_id: uuid::Uuid::new_v4().to_string(),
            events,
        })
    }

    /// The public room: a match of the first four players.
    fn join_public(&self, arena: &Arc<Arena>, g: &mut Inner, waiter: Waiter) -> Result<(), Joined> {
        let conn = waiter.conn;
        g.public.push(waiter);
        g.registered.insert(conn, Place::Public);
        if g.public.len() < 4 {
            return Ok(());
        }
        let players: Vec<Waiter> = g.public.drain(..4).collect();
        self.start_group(arena, g, self.remote_group(players, "public", None))
    }

    /// A named room: a match once four players wait.
    fn join_room(
        &self,
        arena: &Arc<Arena>,
        g: &mut Inner,
        waiter: Waiter,
        name: &str,
    ) -> Result<(), Joined> {
        let conn = waiter.conn;
        let q = g.rooms.entry(name.to_string()).or_default();
        q.push(waiter);
        let full = q.len() >= 4;
        g.registered.insert(conn, Place::Room(name.to_string()));
        if !full {
            return Ok(());
        }
        let players = g.rooms.remove(name).unwrap_or_default();
        self.start_group(arena, g, self.remote_group(players, "room", Some(name)))
    }

    /// `vs:<spec>`: this player against the opponents `spec` names (see
    /// [`vs_opponents`]) in the other three seats, at once.
    fn join_vs(
        &self,
        arena: &Arc<Arena>,
        g: &mut Inner,
        waiter: Waiter,
        spec: String,
        name: &str,
        deadline: Duration,
    ) -> Result<(), Joined> {
        let [a, b, c] = vs_opponents(&spec).map_err(Joined::Fail)?;
        g.registered.insert(waiter.conn, Place::Playing);
        let seats = vec![Seat::Remote, a, b, c];
        let group = Group {
            seats,
            players: vec![Some(waiter), None, None, None],
            source: "vs",
            room: Some(name),
            deadline,
        };
        self.start_group(arena, g, group)
    }

    /// `team:<agent>:<tag>`: the first two players in seats 0 and 2, `agent` in 1 and 3.
    fn join_team(
        &self,
        arena: &Arc<Arena>,
        g: &mut Inner,
        waiter: Waiter,
        agent: String,
        name: &str,
        deadline: Duration,
    ) -> Result<(), Joined> {
        let conn = waiter.conn;
        let q = g.rooms.entry(name.to_string()).or_default();
        q.push(waiter);
        let full = q.len() >= 2;
        g.registered.insert(conn, Place::Room(name.to_string()));
        if !full {
            return Ok(());
        }
        let mut players = g.rooms.remove(name).unwrap_or_default().into_iter();
        let (a, b) = (players.next(), players.next());
        let seats = vec![
            Seat::Remote,
            Seat::Hosted(agent.clone()),
            Seat::Remote,
            Seat::Hosted(agent),
        ];
        let group = Group {
            seats,
            players: vec![a, None, b, None],
            source: "team",
            room: Some(name),
            deadline,
        };
        self.start_group(arena, g, group)
    }

    /// `match:<id>:<token>`: the remote seat of match `id` made over HTTP whose join
    /// token is `token`; the match starts once its last remote seat is filled; the mode is
    /// the match's env.
    fn join_match(
        &self,
        arena: &Arc<Arena>,
        g: &mut Inner,
        waiter: Waiter,
        id: &str,
        token: Option<&str>,
    ) -> Result<String, Joined> {
        let conn = waiter.conn;
        let Some(p) = g.pending.get_mut(id) else {
            return Err(Joined::Fail(format!(
                "no match '{id}' waits for players (see POST /matches)"
            )));
        };
        let Some(token) = token else {
            return Err(Joined::Fail(format!(
                "match '{id}': join a seat with its token, room match:{id}:<token> as \
                 POST /matches answered"
            )));
        };
        let Some(seat) = p.seat_of(token) else {
            return Err(Joined::Fail(format!(
                "match '{id}': that is not the join token of any of its seats"
            )));
        };
        if p.joined.iter().any(|(s, _)| *s == seat) {
            return Err(Joined::Fail(format!(
                "match '{id}': seat {seat} is taken (its player joined with its token)"
            )));
        }
        let mode = p.spec.config.env_id.clone();
        p.joined.push((seat, waiter));
        let complete = p.joined.len() >= p.tokens.len();
        g.registered.insert(conn, Place::Pending(id.to_string()));
        if complete {
            self.start_pending(arena, g, id)?;
        }
        Ok(mode)
    }

    /// Registers connection `conn` of remote ladder entrant `entrant` (its token checked by
    /// the caller) in the entrant's room, where the ladder's scheduler finds it.
    pub fn join_ladder(
        &self,
        arena: &Arena,
        conn: u64,
        events: mpsc::UnboundedSender<arena::Event>,
        entrant: String,
    ) -> Joined {
        let mut g = self.lock();
        let waiter = match self.admit(&g, arena, conn, events) {
            Ok(w) => w,
            Err(refused) => return refused,
        };
        let q = g.ladder.entry(entrant.clone()).or_default();
        if q.len() >= 2 {
            return Joined::Fail(format!(
                "both seats of ladder entrant '{entrant}' are already connected"
            ));
        }
        let player_id = waiter.player_id.clone();
        q.push(waiter);
        g.registered.insert(conn, Place::Ladder(entrant));
        Joined::Registered {
            player_id,
            mode: DEFAULT_ENV.to_string(),
        }
    }

    /// The match of four players of the public room or a named room.
    fn remote_group<'r>(
        &self,
        players: Vec<Waiter>,
        source: &'static str,
        room: Option<&'r str>,
    ) -> Group<'r> {
        Group {
            seats: vec![Seat::Remote; players.len()],
            players: players.into_iter().map(Some).collect(),
            source,
            room,
            deadline: self.limits.deadline,
        }
    }

    /// Starts `group`'s match, or (no place for it) puts its players back where they
    /// waited, in order, and answers [`Joined::Full`].
    fn start_group(&self, arena: &Arc<Arena>, g: &mut Inner, group: Group) -> Result<(), Joined> {
        let Some(slot) = arena.try_reserve() else {
            let back: Vec<Waiter> = group.players.into_iter().flatten().collect();
            match group.room {
                Some(name) if group.source != "vs" => {
                    g.rooms.entry(name.to_string()).or_default().extend(back)
                }
                Some(_) => {}
                None => {
                    for (i, w) in back.into_iter().enumerate() {
                        g.public.insert(i, w);
                    }
                }
            }
            return Err(Joined::Full);
        };
        for w in group.players.iter().flatten() {
            g.registered.insert(w.conn, Place::Playing);
        }
        let spec = MatchSpec {
            id: arena::new_match_id(),
            config: Config::by_name(DEFAULT_ENV).expect("a known env"),
            seed: rand::random(),
            deadline: group.deadline,
            seats: group.seats,
            source: group.source,
            room: group.room.map(str::to_string),
            created_at_ms: db::now_ms(),
            pace: Duration::ZERO,
            owner: None,
        };
        let remotes = group
            .players
            .into_iter()
            .map(|w| w.map(Waiter::remote))
            .collect();
        arena.start(spec, remotes, slot);
        Ok(())
    }

    /// Starts pending match `id`, all of whose remote seats are filled.
    fn start_pending(&self, arena: &Arc<Arena>, g: &mut Inner, id: &str) -> Result<(), Joined> {
        let Some(slot) = arena.try_reserve() else {
            return Err(Joined::Full);
        };
        let p = g.pending.remove(id).expect("checked by the caller");
        let mut remotes: Vec<Option<Remote>> = (0..p.spec.seats.len()).map(|_| None).collect();
        for (seat, w) in p.joined {
            g.registered.insert(w.conn, Place::Playing);
            remotes[seat] = Some(w.remote());
        }
        // The owner's waiting match becomes a running one.
        let quota = p.quota.map(|h| h.into_resource(Resource::RunningMatches));
        arena.start(p.spec, remotes, slot.with_quota(quota));
        Ok(())
    }

    /// Drops the match `id` if it still waits for players, telling those who joined;
    /// returns its spec (`None` once it started).
    fn expire_pending(&self, id: &str) -> Option<MatchSpec> {
        let mut g = self.lock();
        let p = g.pending.remove(id)?;
        for (_, w) in p.joined {
            g.registered.remove(&w.conn);
            let _ = w.events.send(arena::Event::Expired {
                match_id: id.to_string(),
            });
        }
        Some(p.spec)
    }

    /// Whether both connections of remote ladder entrant `name` wait in its room.
    pub fn ladder_ready(&self, name: &str) -> bool {
        self.ladder_waiting(name) >= 2
    }

    /// How many connections of ladder entrant `name` wait in its room.
    pub fn ladder_waiting(&self, name: &str) -> usize {
        self.lock().ladder.get(name).map_or(0, Vec::len)
    }

    /// Seats the two waiting connections of each ladder entrant of `names` (all or none):
    /// their remotes, in the order of `names`.
    pub fn take_ladder(&self, names: &[&str]) -> Option<Vec<[Remote; 2]>> {
        let mut g = self.lock();
        if !names
            .iter()
            .all(|n| g.ladder.get(*n).is_some_and(|q| q.len() >= 2))
        {
            return None;
        }
        let mut out = Vec::with_capacity(names.len());
        for n in names {
            let mut q = g.ladder.remove(*n).unwrap_or_default().into_iter();
            let (a, b) = (q.next()?, q.next()?);
            g.registered.insert(a.conn, Place::Playing);
            g.registered.insert(b.conn, Place::Playing);
            out.push([a.remote(), b.remote()]);
        }
        Some(out)
    }

    /// Forgets connection `conn`'s registration (it disconnected, or its match ended); a
    /// waiting player leaves its room.
    pub fn unregister(&self, conn: u64) {
        let mut g = self.lock();
        remove_waiter(&mut g, conn);
        g.registered.remove(&conn);
    }
}

/// Takes `conn` out of the room it waits in.
fn remove_waiter(g: &mut Inner, conn: u64) {
    match g.registered.get(&conn).cloned() {
        Some(Place::Public) => g.public.retain(|w| w.conn != conn),
        Some(Place::Room(name)) => {
            if let Some(q) = g.rooms.get_mut(&name) {
                q.retain(|w| w.conn != conn);
                if q.is_empty() {
                    g.rooms.remove(&name);
                }
            }
        }
        Some(Place::Pending(id)) => {
            if let Some(p) = g.pending.get_mut(&id) {
                p.joined.retain(|(_, w)| w.conn != conn);
            }
        }
        Some(Place::Ladder(name)) => {
            if let Some(q) = g.ladder.get_mut(&name) {
                q.retain(|w| w.conn != conn);
                if q.is_empty() {
                    g.ladder.remove(&name);
                }
            }
        }
        Some(Place::Playing) | None => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vs_rooms_name_one_agent_or_three_seats_each_url_once() {
        let hosted = |n: &str| Seat::Hosted(n.into());
        assert_eq!(
            vs_opponents("simple"),
            Ok([hosted("simple"), hosted("simple"), hosted("simple")])
        );
        assert_eq!(
            vs_opponents("HTTP://A:1/x/,static,http://a:2"),
            Ok([
                Seat::Http("http://a:1/x".into()),
                hosted("static"),
                Seat::Http("http://a:2".into())
            ])
        );
        for (bad, says) in [
            ("http://a:1", "plays one agent"),
            (
                "http://a:1,static,http://A:1/",
                "plays another seat already",
            ),
            ("a,b", "found 2"),
            ("a,b,c,d", "found 4"),
            ("https://a:1,b,c", "https is not supported"),
        ] {
            let e = vs_opponents(bad).unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }

    #[test]
    fn room_names_name_their_kind() {
        assert_eq!(RoomKind::of("abc"), RoomKind::Plain);
        assert_eq!(RoomKind::of("vs:simple"), RoomKind::Vs("simple".into()));
        assert_eq!(
            RoomKind::of("team:static:x1"),
            RoomKind::Team("static".into())
        );
        assert_eq!(RoomKind::of("team:static"), RoomKind::Team("static".into()));
        assert_eq!(
            RoomKind::of("match:ab-12"),
            RoomKind::Api {
                id: "ab-12".into(),
                token: None
            }
        );
        assert_eq!(
            RoomKind::of("match:ab-12:f00d"),
            RoomKind::Api {
                id: "ab-12".into(),
                token: Some("f00d".into())
            }
        );
        assert_eq!(RoomKind::of("ladder:x?y"), RoomKind::Ladder("x?y".into()));
        assert_eq!(
            RoomKind::of("vs:simple?deadline_ms=5"),
            RoomKind::Vs("simple".into())
        );
        assert_eq!(
            room_deadline("vs:simple?deadline_ms=1500"),
            Ok(Some(Duration::from_millis(1500)))
        );
        assert_eq!(room_deadline("vs:simple"), Ok(None));
        assert!(room_deadline("vs:simple?deadline_ms=0")
            .unwrap_err()
            .contains("deadline_ms"));
        assert!(room_deadline("vs:simple?speed=2")
            .unwrap_err()
            .contains("unknown room option"));
    }
}
