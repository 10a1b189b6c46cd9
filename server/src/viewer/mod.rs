//! The web viewer, served by the server itself (HTML, JS and CSS compiled in with
//! `include_str!`; no build step): the ladder's leaderboard and entrants, recent and live
//! matches, a match page that draws the board and follows a live match or plays its
//! replay, the hosted agents with their versions, and a page where a person plays with
//! the keyboard against hosted agents.
//!
//! - `GET /viewer/...`: the pages (one page, routed in the browser by its path); also
//!   `GET /ladder` and `GET /ladder/entrants/<name>` when the browser asks for HTML.
//! - `GET /spectate/<match_id>` (WebSocket, read-only): `{"type":"match","match":RECORD}`,
//!   then `{"type":"state","state":VIEW}` for each step (see [`view`]; a slow spectator
//!   skips to the latest), then `{"type":"end","match":RECORD}` when the match is over
//!   (at once for a match that is not running), or `{"type":"error","error":WHY}` for an
//!   unknown match. Messages from the spectator are ignored. A spectator that takes no
//!   message for [`SPECTATOR_SEND_TIMEOUT`] is dropped; one that reads is never idle: the
//!   socket lives as long as the match it follows.

pub mod view;

use crate::access::quota::Resource;
use crate::access::Client;
use crate::AppState;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{Path, State};
use axum::http::{header, HeaderMap};
use axum::response::{Html, IntoResponse, Redirect, Response};
use axum::Extension;
use serde_json::json;
use std::sync::Arc;
use std::time::Duration;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The page (every viewer path serves it; its script draws the page the path names).
pub const INDEX_HTML: &str = include_str!("static/index.html");
const APP_JS: &str = include_str!("static/app.js");
const STYLE_CSS: &str = include_str!("static/style.css");

/// The routes of the viewer and the spectator socket.
pub fn routes() -> OpenApiRouter<Arc<AppState>> {
    OpenApiRouter::new()
        .routes(routes!(to_viewer))
        .routes(routes!(viewer_home))
        .routes(routes!(viewer_page))
        .routes(routes!(app_js))
        .routes(routes!(style_css))
        .routes(routes!(spectate))
}

#[utoipa::path(
    get,
    path = "/viewer",
    tag = "viewer",
    operation_id = "viewer_redirect",
    responses((status = 308, description = "To `/viewer/`")),
)]
async fn to_viewer() -> Redirect {
    Redirect::permanent("/viewer/")
}

#[utoipa::path(
    get,
    path = "/viewer/",
    tag = "viewer",
    operation_id = "viewer_home",
    responses((status = 200, description = "The viewer (the ladder's leaderboard first)", content_type = "text/html", body = String)),
)]
async fn viewer_home() -> Html<&'static str> {
    index().await
}

#[utoipa::path(
    get,
    path = "/viewer/{*page}",
    tag = "viewer",
    operation_id = "viewer_page",
    params(("page" = String, Path, description = "The rest of the path (it may hold slashes)")),
    responses((status = 200, description = "The viewer; its script draws the page the path names (`matches/ID`, `ladder/NAME`, `agents`, `play`, ...)", content_type = "text/html", body = String)),
)]
async fn viewer_page() -> Html<&'static str> {
    index().await
}

/// Whether a request asks for a page rather than JSON (a browser navigating).
pub fn wants_html(headers: &HeaderMap) -> bool {
    headers
        .get(header::ACCEPT)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|a| a.contains("text/html"))
}

/// The viewer's page.
pub async fn index() -> Html<&'static str> {
    Html(INDEX_HTML)
}

#[utoipa::path(
    get,
    path = "/viewer/static/app.js",
    tag = "viewer",
    operation_id = "viewer_script",
    responses((status = 200, description = "The viewer's script", content_type = "text/javascript", body = String)),
)]
async fn app_js() -> Response {
    (
        [(header::CONTENT_TYPE, "text/javascript; charset=utf-8")],
        APP_JS,
    )
        .into_response()
}

#[utoipa::path(
    get,
    path = "/viewer/static/style.css",
    tag = "viewer",
    operation_id = "viewer_style",
    responses((status = 200, description = "The viewer's style sheet", content_type = "text/css", body = String)),
)]
async fn style_css() -> Response {
    (
        [(header::CONTENT_TYPE, "text/css; charset=utf-8")],
        STYLE_CSS,
    )
        .into_response()
}

#[utoipa::path(
    get,
    path = "/spectate/{id}",
    tag = "websocket",
    operation_id = "ws_spectate",
    description = "A read-only WebSocket that follows a match: `SpectatorMessage` of /schemas/ws.json.",
    params(("id" = String, Path, description = "The match id")),
    responses(
        (status = 101, description = "Switching protocols: the WebSocket"),
        (status = 400, description = "Not a WebSocket upgrade", body = crate::http::api::ApiError),
    ),
)]
async fn spectate(
    State(state): State<Arc<AppState>>,
    Extension(client): Extension<Client>,
    Path(id): Path<String>,
    ws: WebSocketUpgrade,
) -> Response {
    // A spectator's socket counts in its client's quota of sockets, as a player's does.
    let place = state.quotas.hold(&client, Resource::Sockets);
    crate::ws::small_buffers(ws)
        .max_message_size(4096)
        .max_frame_size(4096)
        .on_upgrade(move |mut socket| async move {
            match place {
                Ok(_place) => follow(socket, state, id).await,
                Err(over) => {
                    let refused = json!({"type": "error", "error": over.to_string()});
                    if send(&mut socket, Message::text(refused.to_string())).await {
                        send(&mut socket, Message::Close(None)).await;
                    }
                }
            }
        })
}

/// How long one message to a spectator may take to be written: longer, and the spectator
/// (gone, or a client that never reads) is dropped rather than holding its task and
/// socket until TCP gives up. A spectator skips to the latest state, so one that reads at
/// all keeps up.
pub const SPECTATOR_SEND_TIMEOUT: Duration = Duration::from_secs(10);

/// Writes `msg` to a spectator; false if it failed or took longer than
/// [`SPECTATOR_SEND_TIMEOUT`].
async fn send(socket: &mut WebSocket, msg: Message) -> bool {
    matches!(
        tokio::time::timeout(SPECTATOR_SEND_TIMEOUT, socket.send(msg)).await,
        Ok(Ok(()))
    )
}

async fn record_json(state: &AppState, id: &str) -> Result<Option<serde_json::Value>, String> {
    match state.db.get_match(id).await {
        Ok(m) => Ok(m.map(|m| state.arena.with_live_step(m))),
        Err(e) => Err(format!("{e:#}")),
    }
}

async fn follow(mut socket: WebSocket, state: Arc<AppState>, id: String) {
    let rx = state.arena.watch(&id);
    let record = record_json(&state, &id).await;
    let first = match (&rx, record) {
        (_, Err(e)) => json!({"type": "error", "error": e}),
        (None, Ok(None)) => json!({"type": "error", "error": format!("no match '{id}'")}),
        (None, Ok(Some(m))) => json!({"type": "end", "match": m}),
        (Some(_), Ok(m)) => json!({"type": "match", "match": m}),
    };
    if !send(&mut socket, Message::text(first.to_string())).await {
        return;
    }
    let Some(mut rx) = rx else {
        send(&mut socket, Message::Close(None)).await;
        return;
    };
    loop {
        tokio::select! {
            changed = rx.changed() => {
                if changed.is_err() {
                    break;
                }
                let view = rx.borrow_and_update().clone();
                if let Some(v) = view {
                    let msg = format!("{{\"type\":\"state\",\"state\":{v}}}");
                    if !send(&mut socket, Message::text(msg)).await {
                        return;
                    }
                }
            }
            msg = socket.recv() => match msg {
                None | Some(Err(_)) | Some(Ok(Message::Close(_))) => return,
                Some(Ok(_)) => {}
            },
        }
    }
    let end = match record_json(&state, &id).await {
        Ok(m) => json!({"type": "end", "match": m}),
        Err(e) => json!({"type": "error", "error": e}),
    };
    if send(&mut socket, Message::text(end.to_string())).await {
        send(&mut socket, Message::Close(None)).await;
    }
}
