//! Matches over HTTP:
//!
//! - `POST /matches` with `{"env": ENV?, "seats": [NAME|"remote", ...], "seed": N?,
//!   "deadline_ms": MS?, "step_ms": MS?}` creates a match (`env` defaults to `team`, `seed`
//!   is random, `deadline_ms` is the server's `--deadline-ms`; `step_ms`, 0 by default, is
//!   the least time per step, to watch it live) and answers 201 with its record: the
//!   `id`, the `owner` (the API key's name, or `anonymous`), and `status` `running`, or
//!   `waiting` with `join`: per remote seat `{"seat", "token", "room"}`, the room
//!   (`match:<id>:<token>`) that the seat's WebSocket player joins (intent 3). The tokens
//!   are in this answer only: give each to the player of its seat. A match counts
//!   against its maker's quota of waiting or running matches (429 naming the quota).
//!   A seat may be `{"http": URL}`, an agent server this server calls
//!   ([`crate::http_seat`]): only with the admin token or a key with the `http_seats`
//!   permission, to a host of `--http-seat-hosts` (403 naming the reason otherwise); a
//!   match with one plays a 150 ms deadline unless it asks for another.
//! - `GET /matches?limit=N&offset=M`: recorded matches, most recent first (`limit` 50 by
//!   default, at most 1000).
//! - `GET /matches/<id>`: one match (a running one with its current `step`).
//! - `GET /replays/<id>`: the replay of a finished match (`rules::replay::Replay` JSON).
//! - `GET /replays/<id>/states`: the replay played again, every state as the viewer
//!   draws it (`{"match_id", "agents", "mode", "result", "winners", "states": [VIEW...]}`,
//!   see [`crate::viewer::view`]).
//!
//! Errors are `{"error": WHY, "field": NAME}` (see [`crate::http::api`]) with 400 for bad
//! input (an unknown agent also lists the `known` ones), 404 for unknown ids, 503 when
//! `max_matches` run.

use crate::access::quota::{HoldError, Resource};
use crate::access::Client;
use crate::arena::{CreateError, Created, NewMatch, Seat};
use crate::http::api::{answer, read_json, ApiError};
use crate::http_seat::{self, Refusal, Target};
use crate::viewer::view;
use crate::AppState;
use axum::extract::{Path, Query, Request, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::{Extension, Json};
use rules::Config;
use serde_json::{json, Value};
use std::collections::HashMap;
use std::sync::Arc;
use std::time::Duration;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// Longest least time per step a match may ask for.
pub const MAX_STEP_MS: u64 = 5_000;
/// Longest per-move deadline a match may ask for.
pub const MAX_DEADLINE_MS: u64 = 60_000;
/// Most matches one `GET /matches` lists.
pub const MAX_LIST: usize = 1000;

/// The routes of this module.
pub fn routes() -> OpenApiRouter<Arc<AppState>> {
    OpenApiRouter::new()
        .routes(routes!(list, create))
        .routes(routes!(one))
        .routes(routes!(replay))
        .routes(routes!(replay_states))
}

fn bad(field: &str, message: impl Into<String>) -> ApiError {
    ApiError::bad(message).at(field)
}

/// A database error.
fn internal(e: anyhow::Error) -> ApiError {
    ApiError::internal(format!("{e:#}"))
}

/// Reads a `POST /matches` body; the error names the bad field.
fn parse_new_match(state: &AppState, body: &[u8], owner: Client) -> Result<NewMatch, ApiError> {
    let v: Value = serde_json::from_slice(body)
        .map_err(|e| ApiError::bad(format!("the body is not JSON: {e}")))?;
    let Value::Object(m) = v else {
        return Err(ApiError::bad("the body must be a JSON object"));
    };
    for key in m.keys() {
        if !["env", "seats", "seed", "deadline_ms", "step_ms"].contains(&key.as_str()) {
            return Err(bad(
                key,
                format!(
                    "unknown field '{key}' (fields are env, seats, seed, deadline_ms, step_ms)"
                ),
            ));
        }
    }
    let config = match m.get("env") {
        None | Some(Value::Null) => Config::team(),
        Some(Value::String(s)) => Config::by_name(s).map_err(|e| bad("env", e.to_string()))?,
        Some(other) => return Err(bad("env", format!("expected a string, found {other}"))),
    };
    let seats = parse_seats(state, &config, m.get("seats"))?;
    let seed = match m.get("seed") {
        None | Some(Value::Null) => rand::random(),
        Some(v) => v
            .as_u64()
            .ok_or_else(|| bad("seed", format!("expected an integer 0..2^64, found {v}")))?,
    };
    let http = seats.iter().any(|s| matches!(s, Seat::Http(_)));
    let deadline_ms = match m.get("deadline_ms") {
        // As the reference's DockerAgent, unless the match asks for another.
        None | Some(Value::Null) if http => http_seat::DEFAULT_DEADLINE.as_millis() as u64,
        None | Some(Value::Null) => state.config.deadline_ms,
        Some(v) => match v.as_u64() {
            Some(d) if (1..=MAX_DEADLINE_MS).contains(&d) => d,
            _ => {
                return Err(bad(
                    "deadline_ms",
                    format!("expected milliseconds 1..={MAX_DEADLINE_MS}, found {v}"),
                ))
            }
        },
    };
    let step_ms = match m.get("step_ms") {
        None | Some(Value::Null) => 0,
        Some(v) => match v.as_u64() {
            Some(d) if d <= MAX_STEP_MS => d,
            _ => {
                return Err(bad(
                    "step_ms",
                    format!("expected milliseconds 0..={MAX_STEP_MS}, found {v}"),
                ))
            }
        },
    };
    Ok(NewMatch {
        config,
        seats,
        seed,
        deadline: Duration::from_millis(deadline_ms),
        pace: Duration::from_millis(step_ms),
        owner,
        quota: None,
    })
}

/// Reads `seats`: one hosted agent's name or `remote` per seat of `config`'s game.
fn parse_seats(
    state: &AppState,
    config: &Config,
    seats: Option<&Value>,
) -> Result<Vec<Seat>, ApiError> {
    let n = config.num_agents();
    let seats = match seats {
        Some(Value::Array(a)) => a,
        Some(other) => {
            return Err(bad(
                "seats",
                format!("expected a list of {n} agent names, found {other}"),
            ))
        }
        None => {
            return Err(bad(
                "seats",
                format!(
                    "missing: a list of {n} agent names or \"remote\" ({} has {n} seats)",
                    config.env_id
                ),
            ))
        }
    };
    if seats.len() != n {
        return Err(bad(
            "seats",
            format!("{} has {n} seats, {} given", config.env_id, seats.len()),
        ));
    }
    let mut out = Vec::with_capacity(n);
    for (i, s) in seats.iter().enumerate() {
        let field = format!("seats[{i}]");
        if let Value::Object(_) = s {
            let url = http_seat_url(s).map_err(|e| bad(&field, e))?;
            if out.contains(&Seat::Http(url.clone())) {
                return Err(bad(
                    &field,
                    format!(
                        "{url} plays another seat already: an agent server plays one agent \
                         (as the reference's DockerAgentRunner), give each seat its own"
                    ),
                ));
            }
            out.push(Seat::Http(url));
            continue;
        }
        let Value::String(name) = s else {
            return Err(bad(&field, format!("expected an agent name, found {s}")));
        };
        if name == "remote" {
            out.push(Seat::Remote);
            continue;
        }
        if let Err(e) = state.agents.check(name) {
            let known: Vec<String> = state.agents.list().into_iter().map(|a| a.name).collect();
            return Err(bad(
                &field,
                format!("{e} (or \"remote\" for a WebSocket player)"),
            )
            .with_known(known));
        }
        out.push(Seat::Hosted(name.clone()));
    }
    Ok(out)
}

/// Reads an HTTP seat, `{"http": URL}`: its URL as answers show it (the form checked;
/// who may name it and where it goes are checked by [`check_http_seats`]).
pub fn http_seat_url(v: &Value) -> Result<String, String> {
    let Value::Object(m) = v else {
        return Err(format!("expected {{\"http\": URL}}, found {v}"));
    };
    if let Some(key) = m.keys().find(|k| k.as_str() != "http") {
        return Err(format!(
            "unknown field '{key}' of an HTTP seat (the one field is http)"
        ));
    }
    match m.get("http") {
        Some(Value::String(url)) => Target::parse(url).map(|t| t.url().to_string()),
        Some(other) => Err(format!("http: expected a URL string, found {other}")),
        None => Err("expected {\"http\": URL}".to_string()),
    }
}

impl From<Refusal> for ApiError {
    fn from(r: Refusal) -> ApiError {
        ApiError::new(r.status, r.why)
    }
}

/// Checks the HTTP seats of `seats` for `client`: its right to name them, each host's
/// listing and the addresses it resolves to (the 4xx names the seat and the reason).
async fn check_http_seats(
    state: &AppState,
    client: &Client,
    seats: &[Seat],
) -> Result<(), ApiError> {
    for (i, s) in seats.iter().enumerate() {
        if let Seat::Http(url) = s {
            let checked = state.http_seats.check(&state.db, client, url).await;
            checked.map_err(|r| ApiError::from(r).at(format!("seats[{i}]")))?;
        }
    }
    Ok(())
}

#[utoipa::path(
    post,
    path = "/matches",
    tag = "matches",
    operation_id = "create_match",
    request_body = crate::http::openapi::NewMatchRequest,
    responses(
        (status = 201, description = "The match: `running`, or `waiting` with `join` for its remote seats", body = crate::http::openapi::CreatedMatch),
        (status = 400, description = "A bad field (an unknown agent lists the `known` ones)", body = crate::http::api::ApiError),
        (status = 403, description = "An HTTP seat refused: not the admin token nor a key with `http_seats`, or a host not in `--http-seat-hosts` (the message says which)", body = crate::http::api::ApiError),
        (status = 415, description = "Not `Content-Type: application/json`", body = crate::http::api::ApiError),
        (status = 429, description = "Over a quota of waiting or running matches", body = crate::http::api::ApiError),
        (status = 503, description = "`--max-matches` run", body = crate::http::api::ApiError),
    ),
)]
async fn create(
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
        let mut m = parse_new_match(&state, &body, client)?;
        check_http_seats(&state, &m.owner, &m.seats).await?;
        let resource = if m.seats.contains(&Seat::Remote) {
            Resource::WaitingMatches
        } else {
            Resource::RunningMatches
        };
        let place = state.quotas.hold_shared(&m.owner, resource).await;
        m.quota = Some(place.map_err(|e| match e {
            HoldError::Over(over) => ApiError::from(over),
            e @ HoldError::Unavailable(_) => {
                ApiError::new(StatusCode::SERVICE_UNAVAILABLE, e.to_string())
            }
        })?);
        // In a task of its own: a client that goes away mid-request cannot leave the
        // match half made (its row written, never seated).
        let arena = state.arena.clone();
        let made = tokio::spawn(async move { arena.create(m).await })
            .await
            .map_err(|e| ApiError::internal(e.to_string()))?;
        match made {
            Ok(created) => Ok((StatusCode::CREATED, Json(created_answer(created))).into_response()),
            Err(e @ (CreateError::Full(_) | CreateError::Unwritten(_))) => Err(ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                e.to_string(),
            )),
            Err(e) => Err(ApiError::internal(e.to_string())),
        }
    };
    answer(&state.metrics, "/matches", r.await)
}

/// The answer to `POST /matches`: the match's record and, for a match that waits, how
/// each remote seat is joined (`join`: its seat, token and room). Only this answer holds
/// the tokens.
fn created_answer(created: Created) -> Value {
    let mut v = serde_json::to_value(&created.record).expect("a record serializes");
    if !created.tokens.is_empty() {
        let id = &created.record.id;
        let join: Vec<Value> = created
            .tokens
            .iter()
            .map(|(seat, token)| {
                json!({"seat": seat, "token": token, "room": format!("match:{id}:{token}")})
            })
            .collect();
        v["join"] = Value::Array(join);
    }
    v
}

#[utoipa::path(
    get,
    path = "/matches",
    tag = "matches",
    operation_id = "list_matches",
    params(
        ("limit" = Option<usize>, Query, description = "At most 1000; 50 by default"),
        ("offset" = Option<usize>, Query, description = "0 by default"),
    ),
    responses(
        (status = 200, description = "Recorded matches, most recent first", body = crate::http::openapi::MatchList),
        (status = 400, description = "A bad limit or offset", body = crate::http::api::ApiError),
    ),
)]
async fn list(
    State(state): State<Arc<AppState>>,
    Query(q): Query<HashMap<String, String>>,
) -> Response {
    let number = |key: &str, default: usize, max: usize| -> Result<usize, ApiError> {
        match q.get(key) {
            None => Ok(default),
            Some(s) => match s.parse::<usize>() {
                Ok(v) if v <= max => Ok(v),
                _ => Err(bad(
                    key,
                    format!("expected an integer 0..={max}, found '{s}'"),
                )),
            },
        }
    };
    let r = async {
        let limit = number("limit", 50, MAX_LIST)?;
        let offset = number("offset", 0, usize::MAX)?;
        let ms = state
            .db
            .list_matches(limit, offset)
            .await
            .map_err(internal)?;
        let ms: Vec<Value> = ms
            .into_iter()
            .map(|m| state.arena.with_live_step(m))
            .collect();
        Ok(Json(json!({ "matches": ms })).into_response())
    };
    answer(&state.metrics, "/matches", r.await)
}

#[utoipa::path(
    get,
    path = "/matches/{id}",
    tag = "matches",
    operation_id = "get_match",
    params(("id" = String, Path, description = "The match id")),
    responses(
        (status = 200, description = "The match (a running one with its `step`)", body = crate::db::MatchRecord),
        (status = 404, description = "No such match", body = crate::http::api::ApiError),
    ),
)]
async fn one(State(state): State<Arc<AppState>>, Path(id): Path<String>) -> Response {
    let r = match state.db.get_match(&id).await {
        Ok(Some(m)) => Ok(Json(state.arena.with_live_step(m)).into_response()),
        Ok(None) => Err(ApiError::new(StatusCode::NOT_FOUND, format!("no match '{id}'")).at("id")),
        Err(e) => Err(internal(e)),
    };
    answer(&state.metrics, "/matches/{id}", r)
}

/// The stored replay of match `id`, or why there is none.
async fn stored_replay(state: &AppState, id: &str) -> Result<String, ApiError> {
    match state.db.get_replay(id).await.map_err(internal)? {
        Some(r) => Ok(r),
        None => {
            let why = match state.db.get_match(id).await {
                Ok(Some(m)) => format!("match '{id}' has no replay (it is {})", m.status),
                _ => format!("no match '{id}'"),
            };
            Err(ApiError::new(StatusCode::NOT_FOUND, why).at("id"))
        }
    }
}

#[utoipa::path(
    get,
    path = "/replays/{id}",
    tag = "matches",
    operation_id = "get_replay",
    params(("id" = String, Path, description = "The match id")),
    responses(
        (status = 200, description = "The replay of a finished match", body = crate::http::openapi::Replay),
        (status = 404, description = "No such match, or it has no replay", body = crate::http::api::ApiError),
    ),
)]
async fn replay(State(state): State<Arc<AppState>>, Path(id): Path<String>) -> Response {
    let r = stored_replay(&state, &id)
        .await
        .map(|r| ([(header::CONTENT_TYPE, "application/json")], r).into_response());
    answer(&state.metrics, "/replays/{id}", r)
}

#[utoipa::path(
    get,
    path = "/replays/{id}/states",
    tag = "matches",
    operation_id = "get_replay_states",
    params(("id" = String, Path, description = "The match id")),
    responses(
        (status = 200, description = "The replay played again, every state as the viewer draws it", body = crate::http::openapi::ReplayStates),
        (status = 404, description = "No such match, or it has no replay", body = crate::http::api::ApiError),
    ),
)]
async fn replay_states(State(state): State<Arc<AppState>>, Path(id): Path<String>) -> Response {
    let r = async {
        let text = stored_replay(&state, &id).await?;
        let made = tokio::task::spawn_blocking(move || {
            let r: rules::replay::Replay =
                serde_json::from_str(&text).map_err(|e| format!("the stored replay: {e}"))?;
            let states = view::replay_states(&r)?;
            Ok::<_, String>(json!({
                "match_id": id,
                "agents": r.agents,
                "mode": r.mode,
                "result": r.result,
                "winners": r.winners,
                "states": states,
            }))
        })
        .await
        .map_err(|e| ApiError::internal(e.to_string()))?
        .map_err(ApiError::internal)?;
        Ok(Json(made).into_response())
    };
    answer(&state.metrics, "/replays/{id}/states", r.await)
}
