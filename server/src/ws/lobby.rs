//! Matchmaking: the public room, named rooms, our rooms with hosted agents (`vs:<agent>`,
//! `team:<agent>:<tag>`), the rooms of matches made over HTTP (`match:<id>`) and the
//! ladder's rooms (`ladder:<token>`: the two connections of a remote entrant, waiting for
//! the ladder's scheduler to seat them, see [`crate::ladder`]).
//!
//! `vs:` and `team:` rooms take options after `?`: `vs:simple?deadline_ms=2000` gives the
//! match that per-move deadline (a human playing from the browser needs more than a
//! program).
//!
//! As in the reference server, a player registers by joining (and gets a `player_id`),
//! the public room and each named room start a match as soon as four players wait, in the
//! order they joined (seat 0 first), and a player that disconnects while waiting leaves
//! its room. Unlike the reference, which checks every 2 s, a match starts the moment its
//! last player joins.

use crate::arena::{self, MatchSpec, Remote, Seat, DEFAULT_ENV};
use crate::config::ServerConfig;
use crate::{db, AppState};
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
    joined: Vec<Waiter>,
}

impl Pending {
    fn remote_seats(&self) -> Vec<usize> {
        (0..self.spec.seats.len())
            .filter(|&s| self.spec.seats[s] == Seat::Remote)
            .collect()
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
    /// `vs:<agent>`: this player in seat 0, `<agent>` in seats 1, 2, 3; starts at once.
    Vs(String),
    /// `team:<agent>:<tag>`: the first two players in seats 0 and 2, `<agent>` in 1 and 3.
    Team(String),
    /// `match:<id>`: the remote seats of a match made with `POST /matches`.
    Api(String),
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
        } else if let Some(id) = name.strip_prefix("match:") {
            RoomKind::Api(id.to_string())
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

/// The players waiting for matches.
pub struct Lobby {
    inner: Mutex<Inner>,
    max_players: usize,
    deadline: Duration,
}

impl Lobby {
    /// A lobby with the limits of `config`.
    pub fn new(config: &ServerConfig) -> Lobby {
        Lobby {
            inner: Mutex::new(Inner::default()),
            max_players: config.max_players,
            deadline: Duration::from_millis(config.deadline_ms),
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
    /// `match:<id>`.
    pub fn add_pending(&self, spec: MatchSpec) {
        let id = spec.id.clone();
        self.lock().pending.insert(
            id,
            Pending {
                spec,
                joined: Vec::new(),
            },
        );
    }

    /// Registers connection `conn` in the public room (`room` `None`) or room `room`, and
    /// starts the match it completes.
    pub fn join(
        &self,
        state: &Arc<AppState>,
        conn: u64,
        events: mpsc::UnboundedSender<arena::Event>,
        room: Option<&str>,
    ) -> Joined {
        let kind = room.map(RoomKind::of);
        let mut deadline = self.deadline;
        if let Some(RoomKind::Vs(agent) | RoomKind::Team(agent)) = &kind {
            if let Err(e) = state.agents.check(agent) {
                return Joined::Fail(e);
            }
            match room_deadline(room.unwrap_or_default()) {
                Ok(Some(d)) => deadline = d,
                Ok(None) => {}
                Err(e) => return Joined::Fail(e),
            }
        }
        let entrant = match &kind {
            Some(RoomKind::Ladder(token)) => match state.ladder.entrant_of_token(token) {
                Some(name) => Some(name),
                None => {
                    return Joined::Fail(
                        "unknown ladder token (register with POST /ladder/entrants)".into(),
                    )
                }
            },
            _ => None,
        };
        let mut g = self.lock();
        if g.registered.contains_key(&conn) {
            return Joined::Fail("this connection already waits for or plays a match".into());
        }
        if g.registered.len() >= self.max_players || !state.arena.has_room() {
            return Joined::Full;
        }
        let waiter = Waiter {
            conn,
            player_id: uuid::Uuid::new_v4().to_string(),
            events,
        };
        let player_id = waiter.player_id.clone();
        let mut mode = DEFAULT_ENV.to_string();
        let placed = match (kind, room) {
            (None, _) => {
                g.public.push(waiter);
                g.registered.insert(conn, Place::Public);
                if g.public.len() >= 4 {
                    let group: Vec<Waiter> = g.public.drain(..4).collect();
                    self.start_group(state, &mut g, group, "public", None)
                } else {
                    Ok(())
                }
            }
            (Some(RoomKind::Plain), Some(name)) => {
                let q = g.rooms.entry(name.to_string()).or_default();
                q.push(waiter);
                let full = q.len() >= 4;
                g.registered.insert(conn, Place::Room(name.to_string()));
                if full {
                    let group = g.rooms.remove(name).unwrap_or_default();
                    self.start_group(state, &mut g, group, "room", Some(name))
                } else {
                    Ok(())
                }
            }
            (Some(RoomKind::Vs(agent)), Some(name)) => {
                g.registered.insert(conn, Place::Playing);
                let seats = vec![
                    Seat::Remote,
                    Seat::Hosted(agent.clone()),
                    Seat::Hosted(agent.clone()),
                    Seat::Hosted(agent),
                ];
                let remotes = vec![Some(waiter), None, None, None];
                self.start_seats(state, &mut g, seats, remotes, "vs", Some(name), deadline)
            }
            (Some(RoomKind::Team(agent)), Some(name)) => {
                let q = g.rooms.entry(name.to_string()).or_default();
                q.push(waiter);
                let full = q.len() >= 2;
                g.registered.insert(conn, Place::Room(name.to_string()));
                if full {
                    let mut group = g.rooms.remove(name).unwrap_or_default().into_iter();
                    let (a, b) = (group.next(), group.next());
                    let seats = vec![
                        Seat::Remote,
                        Seat::Hosted(agent.clone()),
                        Seat::Remote,
                        Seat::Hosted(agent),
                    ];
                    self.start_seats(
                        state,
                        &mut g,
                        seats,
                        vec![a, None, b, None],
                        "team",
                        Some(name),
                        deadline,
                    )
                } else {
                    Ok(())
                }
            }
            (Some(RoomKind::Api(id)), _) => {
                let Some(p) = g.pending.get_mut(&id) else {
                    return Joined::Fail(format!(
                        "no match '{id}' waits for players (see POST /matches)"
                    ));
                };
                mode = p.spec.config.env_id.clone();
                p.joined.push(waiter);
                let complete = p.joined.len() >= p.remote_seats().len();
                g.registered.insert(conn, Place::Pending(id.clone()));
                if complete {
                    self.start_pending(state, &mut g, &id)
                } else {
                    Ok(())
                }
            }
            (Some(RoomKind::Ladder(_)), _) => {
                let name = entrant.unwrap_or_default();
                let q = g.ladder.entry(name.clone()).or_default();
                if q.len() >= 2 {
                    return Joined::Fail(format!(
                        "both seats of ladder entrant '{name}' are already connected"
                    ));
                }
                q.push(waiter);
                g.registered.insert(conn, Place::Ladder(name));
                state.ladder.wake();
                Ok(())
            }
            (Some(_), None) => unreachable!("a kind comes from a name"),
        };
        match placed {
            Ok(()) => Joined::Registered { player_id, mode },
            Err(()) => {
                // No place for the match after all (taken meanwhile by a match made over
                // HTTP): this player is not registered, the others keep waiting.
                remove_waiter(&mut g, conn);
                g.registered.remove(&conn);
                Joined::Full
            }
        }
    }

    /// Starts the match of four players of the public room or a named room.
    fn start_group(
        &self,
        state: &Arc<AppState>,
        g: &mut Inner,
        group: Vec<Waiter>,
        source: &'static str,
        room: Option<&str>,
    ) -> Result<(), ()> {
        let seats = vec![Seat::Remote; group.len()];
        let remotes: Vec<Option<Waiter>> = group.into_iter().map(Some).collect();
        self.start_seats(state, g, seats, remotes, source, room, self.deadline)
    }

    #[allow(clippy::too_many_arguments)]
    fn start_seats(
        &self,
        state: &Arc<AppState>,
        g: &mut Inner,
        seats: Vec<Seat>,
        remotes: Vec<Option<Waiter>>,
        source: &'static str,
        room: Option<&str>,
        deadline: Duration,
    ) -> Result<(), ()> {
        let Some(slot) = state.arena.try_reserve() else {
            // Put the others back where they were, in order.
            let back: Vec<Waiter> = remotes.into_iter().flatten().collect();
            match room {
                Some(name) if source != "vs" => {
                    g.rooms.entry(name.to_string()).or_default().extend(back)
                }
                Some(_) => {}
                None => {
                    for (i, w) in back.into_iter().enumerate() {
                        g.public.insert(i, w);
                    }
                }
            }
            return Err(());
        };
        for w in remotes.iter().flatten() {
            g.registered.insert(w.conn, Place::Playing);
        }
        let spec = MatchSpec {
            id: arena::new_match_id(),
            config: Config::by_name(DEFAULT_ENV).expect("a known env"),
            seed: rand::random(),
            deadline,
            seats,
            source,
            room: room.map(str::to_string),
            created_at_ms: db::now_ms(),
            pace: Duration::ZERO,
            ladder: None,
        };
        let remotes = remotes.into_iter().map(|w| w.map(Waiter::remote)).collect();
        arena::start(state, spec, remotes, slot);
        Ok(())
    }

    fn start_pending(&self, state: &Arc<AppState>, g: &mut Inner, id: &str) -> Result<(), ()> {
        let Some(slot) = state.arena.try_reserve() else {
            return Err(());
        };
        let p = g.pending.remove(id).expect("checked by the caller");
        let seats = p.remote_seats();
        let mut remotes: Vec<Option<Remote>> = (0..p.spec.seats.len()).map(|_| None).collect();
        for (seat, w) in seats.into_iter().zip(p.joined) {
            g.registered.insert(w.conn, Place::Playing);
            remotes[seat] = Some(w.remote());
        }
        arena::start(state, p.spec, remotes, slot);
        Ok(())
    }

    /// Drops the match `id` if it still waits for players, telling those who joined;
    /// returns its spec (`None` once it started).
    pub fn expire_pending(&self, id: &str) -> Option<MatchSpec> {
        let mut g = self.lock();
        let p = g.pending.remove(id)?;
        for w in p.joined {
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
                p.joined.retain(|w| w.conn != conn);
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
    fn room_names_name_their_kind() {
        assert_eq!(RoomKind::of("abc"), RoomKind::Plain);
        assert_eq!(RoomKind::of("vs:simple"), RoomKind::Vs("simple".into()));
        assert_eq!(
            RoomKind::of("team:static:x1"),
            RoomKind::Team("static".into())
        );
        assert_eq!(RoomKind::of("team:static"), RoomKind::Team("static".into()));
        assert_eq!(RoomKind::of("match:ab-12"), RoomKind::Api("ab-12".into()));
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
