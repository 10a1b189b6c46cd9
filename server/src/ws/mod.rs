//! The reference's WebSocket match protocol (IonPlayer) at `ws://HOST:PORT/`: its client
//! (`pommerman.network.client.network.Network`) plays here unchanged. See
//! `docs/protocol.md` for the messages, our room extensions, limits and deadlines.
//!
//! - [`protocol`]: the messages, read and written as the reference writes them.
//! - [`lobby`]: rooms and matchmaking.
//!
//! Each connection is one task: it answers the client's messages, forwards its actions to
//! its match and writes what its match sends it ([`crate::arena::Event`]) to the socket.
//! A connection that neither waits in a room nor plays is closed once it has sent no
//! request for `--ws-join-timeout-s`, and every WebSocket of the server (here and the
//! viewer's spectators) gets the small buffers of [`small_buffers`].

pub mod lobby;
pub mod protocol;
pub mod schema;

use crate::access::quota::{OverQuota, Resource};
use crate::access::Client;
use crate::arena::{Event, Reply, Seat};
use crate::error_throttled;
use crate::faults::{LogThrottle, LOG_INTERVAL};
use crate::metrics::label;
use crate::AppState;
use axum::extract::ws::{close_code, CloseFrame, Message, WebSocket, WebSocketUpgrade};
use axum::extract::State;
use axum::response::Response;
use axum::Extension;
use lobby::{Joined, RoomKind};
use protocol::Request;
use rules::Move;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::mpsc;
use tokio::time::Instant;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The WebSocket endpoint at `/`.
pub fn routes() -> OpenApiRouter<Arc<AppState>> {
    OpenApiRouter::new().routes(routes!(upgrade))
}

#[utoipa::path(
    get,
    path = "/",
    tag = "websocket",
    operation_id = "ws_match",
    description = "The reference's WebSocket match protocol (IonPlayer), docs/protocol.md; messages: `ClientMessage` and `ServerMessage` of /schemas/ws.json. An API key may come as `Authorization: Bearer KEY` or `?key=KEY`.",
    params(("key" = Option<String>, Query, description = "An API key, for clients that cannot set headers")),
    responses(
        (status = 101, description = "Switching protocols: the WebSocket"),
        (status = 400, description = "Not a WebSocket upgrade", body = crate::http::api::ApiError),
    ),
)]
async fn upgrade(
    State(state): State<Arc<AppState>>,
    Extension(client): Extension<Client>,
    ws: WebSocketUpgrade,
) -> Response {
    let max = state.config.max_frame_bytes;
    // Counted before the upgrade; a client over its quota is told so on the socket (the
    // reference's client reads no HTTP refusal), then the socket is closed.
    let place = state.quotas.hold(&client, Resource::Sockets);
    small_buffers(ws)
        .max_message_size(max)
        .max_frame_size(max)
        .on_upgrade(move |socket| async move {
            match place {
                Ok(_place) => connection(socket, state, client).await,
                Err(over) => refuse(socket, &state, over).await,
            }
        })
}

/// Tells a client over its quota `over` why, and closes its socket.
async fn refuse(mut socket: WebSocket, state: &AppState, over: OverQuota) {
    state
        .metrics
        .inc("ws_errors_total", label("kind", "over_quota"));
    close_with(&mut socket, &over.to_string(), over.quota).await;
}

/// Bytes of the read buffer each connection allocates up front (tungstenite's default,
/// 128 KiB, made 10,000 idle connections cost 1.3 GB). Clients send actions and requests
/// of about 100 bytes; a larger message (up to `--max-frame-bytes`) still arrives, the
/// buffer growing for it.
const READ_BUFFER_BYTES: usize = 4096;

/// Largest frame the server queues for one connection. The connection task flushes each
/// message before the next, so this bounds one outgoing message: observation frames are
/// under 1 KiB gzipped, a replay frame tens of KiB.
const MAX_WRITE_BUFFER_BYTES: usize = 16 << 20;

/// `ws` with the server's per-connection buffer sizes: a small read buffer, and messages
/// written out at once rather than gathered (tungstenite's default gathers 128 KiB; each
/// message is flushed anyway).
pub fn small_buffers(ws: WebSocketUpgrade) -> WebSocketUpgrade {
    ws.read_buffer_size(READ_BUFFER_BYTES)
        .write_buffer_size(0)
        .max_write_buffer_size(MAX_WRITE_BUFFER_BYTES)
}

static NEXT_CONN: AtomicU64 = AtomicU64::new(1);

static CLOSED: AtomicU64 = AtomicU64::new(0);

/// Connections to `/` closed since the server started: the binary gives the memory of
/// many closed connections back to the system after them (see `main.rs`).
pub fn closed_total() -> u64 {
    CLOSED.load(Ordering::Relaxed)
}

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
    /// Who connected (for the rooms that name agent servers, which not everyone may).
    client: Client,
    role: Role,
    player_id: Option<String>,
    events: mpsc::UnboundedSender<Event>,
}

async fn connection(mut socket: WebSocket, state: Arc<AppState>, client: Client) {
    let (events, mut inbox) = mpsc::unbounded_channel::<Event>();
    let mut conn = Conn {
        id: NEXT_CONN.fetch_add(1, Ordering::Relaxed),
        client,
        role: Role::Idle,
        player_id: None,
        events,
    };
    state.metrics.gauge_add("ws_connections", String::new(), 1);
    let idle_limit = state.config.ws_join_timeout_s;
    // Since the last request, or since a match that ended or expired: the reference's
    // client asks for the server's status, a replay or another match on the socket it has.
    let mut idle_since = Instant::now();
    loop {
        let deadline = idle_deadline(&conn.role, idle_since, idle_limit);
        tokio::select! {
            msg = socket.recv() => {
                let reply = match msg {
                    Some(Ok(Message::Text(t))) => {
                        idle_since = Instant::now();
                        handle(&state, &mut conn, t.as_str().as_bytes()).await
                    }
                    Some(Ok(Message::Binary(b))) => {
                        idle_since = Instant::now();
                        handle(&state, &mut conn, &b).await
                    }
                    Some(Ok(Message::Ping(_) | Message::Pong(_))) => None,
                    Some(Ok(Message::Close(_))) | None => break,
                    Some(Err(e)) => {
                        tracing::debug!(conn = conn.id, "websocket error: {e}");
                        state.metrics.inc("ws_errors_total", label("kind", "transport"));
                        break;
                    }
                };
                if let Some(reply) = reply {
                    let deadline = idle_deadline(&conn.role, idle_since, idle_limit);
                    if !send_by(&mut socket, reply, deadline).await {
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
                    // Only HTTP seats are sent observations as such.
                    Event::Observation { .. } => continue,
                    Event::End { reward, seat } => {
                        state.lobby.unregister(conn.id);
                        conn.role = Role::Idle;
                        conn.player_id = None;
                        idle_since = Instant::now();
                        Message::text(protocol::match_end(reward, seat))
                    }
                    Event::Expired { match_id } => {
                        conn.role = Role::Idle;
                        conn.player_id = None;
                        idle_since = Instant::now();
                        Message::text(protocol::fail_reply(&format!(
                            "match {match_id} expired: its other players did not join in time"
                        )))
                    }
                };
                let deadline = idle_deadline(&conn.role, idle_since, idle_limit);
                if !send_by(&mut socket, msg, deadline).await {
                    break;
                }
            }
            () = until(deadline) => {
                state.metrics.inc("ws_errors_total", label("kind", "join_timeout"));
                close_idle(&mut socket, idle_limit).await;
                break;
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
    CLOSED.fetch_add(1, Ordering::Relaxed);
}

/// When a connection in `role`, idle since `since`, is closed: only one that neither
/// waits in a room nor plays is, `limit_s` seconds after its last request (never for 0).
fn idle_deadline(role: &Role, since: Instant, limit_s: u64) -> Option<Instant> {
    (limit_s > 0 && matches!(role, Role::Idle)).then(|| since + Duration::from_secs(limit_s))
}

/// Waits until `deadline`; forever for none.
async fn until(deadline: Option<Instant>) {
    match deadline {
        Some(d) => tokio::time::sleep_until(d).await,
        None => std::future::pending().await,
    }
}

/// Writes `msg`; false if the connection failed or, with a `deadline`, if the client has
/// not taken it by then (an idle client that sends requests without reading the answers
/// would otherwise hold its task in this write forever).
async fn send_by(socket: &mut WebSocket, msg: Message, deadline: Option<Instant>) -> bool {
    match deadline {
        None => socket.send(msg).await.is_ok(),
        Some(d) => matches!(
            tokio::time::timeout_at(d, socket.send(msg)).await,
            Ok(Ok(()))
        ),
    }
}

/// How long the last words to a connection closed for idling may take: the `fail`, the
/// Close frame, the client's Close in answer.
const CLOSE_GRACE: Duration = Duration::from_secs(2);

/// Tells an idle connection why it is closed.
async fn close_idle(socket: &mut WebSocket, limit_s: u64) {
    let why = format!(
        "closed: joined no room within {limit_s} s of connecting or of its last request \
         (the server's --ws-join-timeout-s)"
    );
    close_with(socket, &why, "join timeout").await;
}

/// Closes a connection the server refuses: `fail` with `why`, then a Close frame (1008,
/// `reason`), then a brief wait for the client's Close, so that its kernel gets both
/// before the socket goes; all within [`CLOSE_GRACE`], as the client may not read.
async fn close_with(socket: &mut WebSocket, why: &str, reason: &'static str) {
    let close = CloseFrame {
        code: close_code::POLICY,
        reason: reason.into(),
    };
    let _ = tokio::time::timeout(CLOSE_GRACE, async {
        socket
            .send(Message::text(protocol::fail_reply(why)))
            .await?;
        socket.send(Message::Close(Some(close))).await?;
        while let Some(Ok(msg)) = socket.recv().await {
            if matches!(msg, Message::Close(_)) {
                break;
            }
        }
        Ok::<(), axum::Error>(())
    })
    .await;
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
        Request::Room(room) => {
            match RoomKind::of(&room) {
                RoomKind::Ladder(token) => {
                    static FAILED: LogThrottle = LogThrottle::new(LOG_INTERVAL);
                    if let Err(e) = state.ladder.learn_token(&state.db, &token).await {
                        error_throttled!(FAILED, "reading the ladder's tokens: {e:#}");
                    }
                }
                RoomKind::Vs(spec) => {
                    if let Err(why) = check_agent_servers(state, &conn.client, &spec).await {
                        return text(protocol::fail_reply(&why));
                    }
                }
                _ => {}
            }
            join_reply(state, conn, Some(&room))
        }
        Request::Act {
            play,
            turn_id,
            match_id,
            player_id,
        } => {
            // As the reference, actions are never answered.
            let (to_match, to_player) = (match_id.as_deref(), player_id.as_deref());
            forward_action(state, conn, play, turn_id, to_match, to_player);
            None
        }
        Request::Replay(id) => Some(replay_reply(state, &id).await),
    }
}

/// Whether `client` may seat the agent servers a `vs:` room's `spec` names, and each may
/// be called (as for `POST /matches`: [`crate::http_seat::HttpSeats::check`]). A spec that
/// does not read is left to the join to refuse.
async fn check_agent_servers(state: &AppState, client: &Client, spec: &str) -> Result<(), String> {
    let Ok(seats) = lobby::vs_opponents(spec) else {
        return Ok(());
    };
    for seat in seats {
        if let Seat::Http(url) = seat {
            state
                .http_seats
                .check(&state.db, client, &url)
                .await
                .map_err(|r| r.why)?;
        }
    }
    Ok(())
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
    play: Move,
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
                play,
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
                static FAILED: LogThrottle = LogThrottle::new(LOG_INTERVAL);
                error_throttled!(FAILED, "replay {id}: {e:#}");
                None
            }
        }
    } else {
        None
    };
    Message::Binary(protocol::replay_frame(replay.as_deref()).into())
}
