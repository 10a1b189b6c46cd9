//! The reference's WebSocket match protocol (IonPlayer) at `ws://HOST:PORT/`: its client
//! (`pommerman.network.client.network.Network`) plays here unchanged. See
//! `docs/protocol.md` for the messages, our room extensions, limits and deadlines.
//!
//! - [`protocol`]: the messages, read and written as the reference writes them.
//! - [`lobby`]: rooms and matchmaking.
//!
//! Each connection is one task: it answers the client's messages, forwards its actions to
//! its match and writes what its match sends it ([`crate::arena::Event`]) to the socket.

pub mod lobby;
pub mod protocol;

use crate::arena::{Event, Reply};
use crate::metrics::label;
use crate::AppState;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::State;
use axum::response::Response;
use axum::routing::get;
use axum::Router;
use lobby::{Joined, RoomKind};
use protocol::Request;
use rules::Action;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use tokio::sync::mpsc;

/// The WebSocket endpoint at `/`.
pub fn routes() -> Router<Arc<AppState>> {
    Router::new().route("/", get(upgrade))
}

async fn upgrade(State(state): State<Arc<AppState>>, ws: WebSocketUpgrade) -> Response {
    let max = state.config.max_frame_bytes;
    ws.max_message_size(max)
        .max_frame_size(max)
        .on_upgrade(move |socket| connection(socket, state))
}

static NEXT_CONN: AtomicU64 = AtomicU64::new(1);

/// What a connection is doing.
enum Role {
    Idle,
    /// Registered, waiting in a room.
    Waiting,
    /// Seated in a match.
    Playing {
        match_id: String,
        seat: usize,
        replies: mpsc::UnboundedSender<Reply>,
    },
}

struct Conn {
    id: u64,
    role: Role,
    player_id: Option<String>,
    events: mpsc::UnboundedSender<Event>,
}

async fn connection(mut socket: WebSocket, state: Arc<AppState>) {
    let (events, mut inbox) = mpsc::unbounded_channel::<Event>();
    let mut conn = Conn {
        id: NEXT_CONN.fetch_add(1, Ordering::Relaxed),
        role: Role::Idle,
        player_id: None,
        events,
    };
    state.metrics.gauge_add("ws_connections", String::new(), 1);
    loop {
        tokio::select! {
            msg = socket.recv() => {
                let reply = match msg {
                    Some(Ok(Message::Text(t))) => handle(&state, &mut conn, t.as_str().as_bytes()).await,
                    Some(Ok(Message::Binary(b))) => handle(&state, &mut conn, &b).await,
                    Some(Ok(Message::Ping(_) | Message::Pong(_))) => None,
                    Some(Ok(Message::Close(_))) | None => break,
                    Some(Err(e)) => {
                        tracing::debug!(conn = conn.id, "websocket error: {e}");
                        state.metrics.inc("ws_errors_total", label("kind", "transport"));
                        break;
                    }
                };
                if let Some(reply) = reply {
                    if socket.send(reply).await.is_err() {
                        break;
                    }
                }
            }
            Some(event) = inbox.recv() => {
                let msg = match event {
                    Event::Start { match_id, seat, replies } => {
                        let text = protocol::match_start(&match_id);
                        conn.role = Role::Playing { match_id, seat, replies };
                        Message::text(text)
                    }
                    Event::Frame(bytes) => Message::Binary(bytes),
                    Event::End { reward, seat } => {
                        state.lobby.unregister(conn.id);
                        conn.role = Role::Idle;
                        conn.player_id = None;
                        Message::text(protocol::match_end(reward, seat))
                    }
                    Event::Expired { match_id } => {
                        conn.role = Role::Idle;
                        conn.player_id = None;
                        Message::text(protocol::fail_reply(&format!(
                            "match {match_id} expired: its other players did not join in time"
                        )))
                    }
                };
                if socket.send(msg).await.is_err() {
                    break;
                }
            }
        }
    }
    match std::mem::replace(&mut conn.role, Role::Idle) {
        Role::Idle => {}
        Role::Waiting => state.lobby.unregister(conn.id),
        Role::Playing { seat, replies, .. } => {
            let _ = replies.send(Reply::Left { seat });
            state.lobby.unregister(conn.id);
        }
    }
    state.metrics.gauge_add("ws_connections", String::new(), -1);
}

/// Registers `conn` in `room` (the public room when `None`). A ladder room's token names
/// its entrant, and the ladder's scheduler hears at once of a connection that waits.
fn join(state: &AppState, conn: &Conn, room: Option<&str>) -> Joined {
    let events = conn.events.clone();
    let Some(RoomKind::Ladder(token)) = room.map(RoomKind::of) else {
        return state
            .lobby
            .join(&state.arena, &state.agents, conn.id, events, room);
    };
    let Some(entrant) = state.ladder.entrant_of_token(&token) else {
        return Joined::Fail("unknown ladder token (register with POST /ladder/entrants)".into());
    };
    let joined = state
        .lobby
        .join_ladder(&state.arena, conn.id, events, entrant);
    if matches!(joined, Joined::Registered { .. }) {
        state.ladder.wake();
    }
    joined
}

fn text(s: String) -> Option<Message> {
    Some(Message::text(s))
}

/// The answer to one client message, if it has one.
async fn handle(state: &Arc<AppState>, conn: &mut Conn, bytes: &[u8]) -> Option<Message> {
    let req = match protocol::parse_request(bytes) {
        Ok(r) => r,
        Err(e) => {
            state
                .metrics
                .inc("ws_errors_total", label("kind", "bad_message"));
            return text(protocol::fail_reply(&e));
        }
    };
    let name = match &req {
        Request::Check => "check",
        Request::Ping => "ping",
        Request::Match => "match",
        Request::Room(_) => "room",
        Request::Act { .. } => "match_act",
        Request::Replay(_) => "replay",
    };
    state
        .metrics
        .inc("ws_messages_total", label("intent", name));
    match req {
        Request::Check => text(protocol::check_reply(
            state.lobby.players(),
            state.arena.running(),
        )),
        Request::Ping => text(protocol::ok_reply()),
        Request::Match => join_reply(state, conn, None),
        Request::Room(room) => join_reply(state, conn, Some(&room)),
        Request::Act {
            action,
            turn_id,
            match_id,
            player_id,
        } => {
            // As the reference, actions are never answered.
            let (to_match, to_player) = (match_id.as_deref(), player_id.as_deref());
            forward_action(state, conn, action, turn_id, to_match, to_player);
            None
        }
        Request::Replay(id) => Some(replay_reply(state, &id).await),
    }
}

/// The answer to a join: registered (the connection now waits), full or refused.
fn join_reply(state: &AppState, conn: &mut Conn, room: Option<&str>) -> Option<Message> {
    if !matches!(conn.role, Role::Idle) {
        return text(protocol::fail_reply(
            "this connection already waits for or plays a match",
        ));
    }
    match join(state, conn, room) {
        Joined::Registered { player_id, mode } => {
            conn.role = Role::Waiting;
            let reply = protocol::reg_reply(&player_id, &mode);
            conn.player_id = Some(player_id);
            text(reply)
        }
        Joined::Full => {
            state.metrics.inc("ws_full_total", String::new());
            text(protocol::full_reply())
        }
        Joined::Fail(e) => text(protocol::fail_reply(&e)),
    }
}

/// Forwards an action to this connection's match; one that is not for its current match
/// and player (`to_match`, `to_player`: the ids the client named, if any) is dropped, and
/// its seat plays Stop.
fn forward_action(
    state: &AppState,
    conn: &Conn,
    action: Action,
    turn_id: String,
    to_match: Option<&str>,
    to_player: Option<&str>,
) {
    if let Role::Playing {
        match_id: mine,
        seat,
        replies,
    } = &conn.role
    {
        let ours = to_match.is_none_or(|m| m == mine)
            && to_player.is_none_or(|p| Some(p) == conn.player_id.as_deref());
        if ours {
            let _ = replies.send(Reply::Act {
                seat: *seat,
                turn_id,
                action,
            });
            return;
        }
    }
    state
        .metrics
        .inc("remote_actions_total", label("outcome", "not_in_match"));
}

/// The replay frame of match `id` (an empty one for an unknown or malformed id).
async fn replay_reply(state: &AppState, id: &str) -> Message {
    let replay = if protocol::valid_replay_id(id) {
        match state.db.get_replay(id).await {
            Ok(r) => r,
            Err(e) => {
                tracing::error!("replay {id}: {e:#}");
                None
            }
        }
    } else {
        None
    };
    Message::Binary(protocol::replay_frame(replay.as_deref()).into())
}
