//! The ladder over HTTP (see [`crate::ladder`]):
//!
//! - `GET /ladder`: the leaderboard, best conservative score first: per entrant its
//!   `rating`, `uncertainty`, `score` (`rating - 3 uncertainty`), `games`, `wins`,
//!   `losses`, `ties`, and whether it can play now (`active`: a hosted agent at that
//!   version is hosted; `connected`: a remote entrant's seats waiting); also the `recent`
//!   ladder matches and counts; a remote entrant's `owner` (the name of the API key that
//!   registered it, or `anonymous`). A browser asking for HTML gets the viewer's page.
//! - `GET /ladder/entrants/<name>?limit=N`: one entrant with its `history` (most recent
//!   first, 100 by default, at most 1000), each with its replay link.
//! - `POST /ladder/entrants` `{"name": NAME}`: registers a remote entrant; 201 with its
//!   `token`, shown this once (the server keeps its hash) and the WebSocket `room`
//!   (`ladder:<token>`) its two connections join. 409 when the name is taken; 429
//!   (`"quota": "ladder_entrants"`) when its client has registered its quota of entrants.
//! - `POST /ladder/entrants` `{"name": NAME, "http": [URL, URL]}`: registers an HTTP
//!   entrant, its two seats played by the agent servers at these URLs, which the server
//!   calls ([`crate::http_seat`]; the admin token or a key with `http_seats`, listed
//!   hosts only: 403 naming the reason); 201 `{"name", "http"}`.
//!
//! Errors are `{"error": WHY, "field": NAME}` (see [`crate::http::api`]).

use crate::access::Client;
use crate::db::{self, Entrant};
use crate::hosted::POLICY_PREFIX;
use crate::http::api::{answer, name_body, read_json, ApiError};
use crate::http_seat::Target;
use crate::ladder::{self, RegisterError};
use crate::{viewer, AppState};
use axum::extract::{Path, Query, Request, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::{Extension, Json};
use serde_json::{json, Value};
use std::collections::{HashMap, HashSet};
use std::sync::Arc;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// Most history rows one request lists.
pub const MAX_HISTORY: usize = 1000;

/// The routes of this module.
pub fn routes() -> OpenApiRouter<Arc<AppState>> {
    OpenApiRouter::new()
        .routes(routes!(leaderboard))
        .routes(routes!(register))
        .routes(routes!(entrant))
}

/// A database error.
fn internal(e: anyhow::Error) -> ApiError {
    ApiError::internal(format!("{e:#}"))
}

/// The entrant as JSON with whether it can play now.
fn with_presence(state: &AppState, hosted: &HashSet<String>, e: Entrant) -> Value {
    let mut v = serde_json::to_value(&e).expect("plain fields");
    if e.kind == db::REMOTE {
        let waiting = state.lobby.ladder_waiting(&e.name);
        v["connected"] = json!(waiting >= 2);
        v["active"] = json!(waiting >= 2);
    } else if e.kind == db::HTTP {
        // Called when seated: always in play.
        v["active"] = json!(true);
    } else {
        v["active"] = json!(hosted.contains(&e.name));
    }
    v
}

fn hosted_now(state: &AppState) -> HashSet<String> {
    state
        .agents
        .list()
        .into_iter()
        .filter(|a| state.ladder.enters(&a.name))
        .map(|a| ladder::hosted_entrant(&a.name, &a.version))
        .collect()
}

#[utoipa::path(
    get,
    path = "/ladder",
    tag = "ladder",
    operation_id = "leaderboard",
    responses(
        (status = 200, description = "The leaderboard, best conservative score first (a browser asking for HTML gets the viewer's page)", body = crate::http::openapi::Leaderboard),
    ),
)]
async fn leaderboard(State(state): State<Arc<AppState>>, headers: HeaderMap) -> Response {
    if viewer::wants_html(&headers) {
        return viewer::index().await.into_response();
    }
    let read = state.db.leaderboard(20).await;
    let r = read.map_err(internal).map(|board| {
        let db::Leaderboard {
            entrants,
            recent,
            matches,
        } = board;
        let hosted = hosted_now(&state);
        let entrants: Vec<Value> = entrants
            .into_iter()
            .map(|e| with_presence(&state, &hosted, e))
            .collect();
        Json(json!({
            "entrants": entrants,
            "recent": recent,
            "matches": matches,
            "running": state.ladder.running(),
            "concurrency": state.ladder.concurrency(),
            "rating": "weng-lin",
        }))
        .into_response()
    });
    answer(&state.metrics, "/ladder", r)
}

#[utoipa::path(
    get,
    path = "/ladder/entrants/{name}",
    tag = "ladder",
    operation_id = "get_entrant",
    params(
        ("name" = String, Path, description = "The entrant's name"),
        ("limit" = Option<usize>, Query, description = "History rows, at most 1000; 100 by default"),
    ),
    responses(
        (status = 200, description = "The entrant with its history, most recent first", body = crate::http::openapi::EntrantDetail),
        (status = 400, description = "A bad limit", body = crate::http::api::ApiError),
        (status = 404, description = "No such entrant", body = crate::http::api::ApiError),
    ),
)]
async fn entrant(
    State(state): State<Arc<AppState>>,
    Path(name): Path<String>,
    Query(q): Query<HashMap<String, String>>,
    headers: HeaderMap,
) -> Response {
    if viewer::wants_html(&headers) {
        return viewer::index().await.into_response();
    }
    let r = async {
        let limit = match q.get("limit") {
            None => 100,
            Some(s) => match s.parse::<usize>() {
                Ok(v) if v <= MAX_HISTORY => v,
                _ => {
                    return Err(ApiError::bad(format!(
                        "expected an integer 0..={MAX_HISTORY}, found '{s}'"
                    ))
                    .at("limit"))
                }
            },
        };
        let read = state.db.entrant(&name, limit).await.map_err(internal)?;
        match read {
            Some((e, history)) => {
                let hosted = hosted_now(&state);
                let mut v = with_presence(&state, &hosted, e);
                v["history"] = json!(history);
                Ok(Json(v).into_response())
            }
            None => Err(ApiError::new(
                StatusCode::NOT_FOUND,
                format!("no ladder entrant '{name}'"),
            )
            .at("name")),
        }
    };
    answer(&state.metrics, "/ladder/entrants/{name}", r.await)
}

#[utoipa::path(
    post,
    path = "/ladder/entrants",
    tag = "ladder",
    operation_id = "register_entrant",
    request_body = crate::http::openapi::EntrantRequest,
    responses(
        (status = 201, description = "Registered: its token, shown this once, and the WebSocket room its two connections join; an HTTP entrant its URLs", body = crate::http::openapi::EntrantRegistered),
        (status = 400, description = "A bad name", body = crate::http::api::ApiError),
        (status = 409, description = "The name is taken", body = crate::http::api::ApiError),
        (status = 403, description = "HTTP seats refused: not the admin token nor a key with `http_seats`, or a host not in `--http-seat-hosts`", body = crate::http::api::ApiError),
        (status = 415, description = "Not `Content-Type: application/json`", body = crate::http::api::ApiError),
        (status = 429, description = "Over the ladder_entrants quota", body = crate::http::api::ApiError),
    ),
)]
async fn register(
    State(state): State<Arc<AppState>>,
    Extension(client): Extension<Client>,
    request: Request,
) -> Response {
    let r = async {
        let body = read_json(
            request,
            state.config.max_frame_bytes,
            state.config.body_read_timeout(),
        )
        .await?;
        let limit = state.quotas.limits(&client).map(|l| l.ladder_entrants);
        if let Some((name, urls)) = http_entrant(&body)? {
            for (i, url) in urls.iter().enumerate() {
                let checked = state.http_seats.check(&state.db, &client, url).await;
                checked.map_err(|r| ApiError::from(r).at(format!("http[{i}]")))?;
            }
            let registered = state
                .ladder
                .register_http(&state.agents, &state.db, &name, &urls, &client, limit)
                .await;
            registered.map_err(register_error)?;
            let made = json!({"name": name, "http": urls});
            return Ok((StatusCode::CREATED, Json(made)).into_response());
        }
        let name = entrant_name(&body)?;
        let registered = state
            .ladder
            .register(&state.agents, &state.db, &name, &client, limit)
            .await;
        match registered {
            Ok(r) => Ok((StatusCode::CREATED, Json(r)).into_response()),
            Err(e) => Err(register_error(e)),
        }
    };
    answer(&state.metrics, "/ladder/entrants", r.await)
}

fn register_error(e: RegisterError) -> ApiError {
    match e {
        e @ RegisterError::BadName(_) => ApiError::bad(e.to_string()).at("name"),
        e @ RegisterError::Taken(_) => {
            ApiError::new(StatusCode::CONFLICT, e.to_string()).at("name")
        }
        RegisterError::OverQuota(over) => over.into(),
        RegisterError::Db(e) => internal(e),
    }
}

/// Reads a `POST /ladder/entrants` body that registers an HTTP entrant, `{"name": NAME,
/// "http": [URL, URL]}` (its two seats' agent servers, as the reference ran one container
/// per seat); `None` for a body without `http`.
fn http_entrant(body: &[u8]) -> Result<Option<(String, [String; 2])>, ApiError> {
    let v: Value = serde_json::from_slice(body)
        .map_err(|e| ApiError::bad(format!("the body is not JSON: {e}")))?;
    let Some(urls) = v.get("http") else {
        return Ok(None);
    };
    if let Some(key) = v
        .as_object()
        .and_then(|m| m.keys().find(|k| !["name", "http"].contains(&k.as_str())))
    {
        return Err(ApiError::bad(format!(
            "unknown field '{key}' (an HTTP entrant's fields are name and http)"
        ))
        .at(key));
    }
    let name = match v.get("name") {
        Some(Value::String(s)) => s.clone(),
        Some(other) => {
            return Err(ApiError::bad(format!("expected a string, found {other}")).at("name"))
        }
        None => return Err(ApiError::bad("missing: the entrant's name").at("name")),
    };
    let list: Vec<String> = match urls {
        Value::Array(a) if a.len() == 2 => a
            .iter()
            .enumerate()
            .map(|(i, u)| match u {
                Value::String(u) => Target::parse(u)
                    .map(|t| t.url().to_string())
                    .map_err(|e| ApiError::bad(e).at(format!("http[{i}]"))),
                other => Err(
                    ApiError::bad(format!("expected a URL string, found {other}"))
                        .at(format!("http[{i}]")),
                ),
            })
            .collect::<Result<_, _>>()?,
        other => {
            return Err(ApiError::bad(format!(
                "expected the two URLs of the entrant's seats' agent servers, found {other}"
            ))
            .at("http"))
        }
    };
    let [first, second]: [String; 2] = list.try_into().expect("two checked above");
    if first == second {
        return Err(ApiError::bad(format!(
            "{first} at both seats: an agent server plays one agent (as the reference's \
             DockerAgentRunner), give each seat its own"
        ))
        .at("http[1]"));
    }
    Ok(Some((entrant_name_checked(name)?, [first, second])))
}

/// Reads a `POST /ladder/entrants` body: `{"name": NAME}`.
fn entrant_name(body: &[u8]) -> Result<String, ApiError> {
    entrant_name_checked(name_body(body, "the entrant's name")?)
}

/// `name`, unless it is a hosted policy's.
fn entrant_name_checked(name: String) -> Result<String, ApiError> {
    if name.starts_with(POLICY_PREFIX) {
        return Err(ApiError::bad(format!(
            "'{name}': names starting with '{POLICY_PREFIX}' are hosted policies'"
        ))
        .at("name"));
    }
    Ok(name)
}
