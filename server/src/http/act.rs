//! `POST /act` and `POST /act/batch`: one action (or many) from a hosted agent for
//! observations as the reference's HTTP agents send them.
//!
//! `/act` takes `{"agent": NAME, "obs": OBS, "session": ID?, "sample": BOOL?, "seed": N?}`
//! and answers `{"action": 0-5, "agent": NAME, "version": V}`. OBS is the reference's
//! observation dict as a JSON object, or a JSON string of one (what `HttpAgent` sends).
//! Session ids are the client's own (two API keys, or two addresses, never share one),
//! and each client may keep `--key-act-sessions` (`--anonymous-act-sessions`) alive.
//! With a `session`, an engine agent keeps its state across requests (until it is idle for
//! `--session-idle-s`; a session plays one agent, another on it is a 409); without one,
//! each request gets a fresh agent. `seed` seeds a fresh agent (a session's when it is
//! opened; random when absent). A policy plays through a `policy::Seat`, the decision the
//! trainer plays too: in a session whose layout remembers (`egocentric_memory`: where each
//! enemy was last seen) the seat — its memory and its sampling generator — is kept; without
//! one, or for a stateless layout, each request gets a fresh seat.
//! Concurrent policy requests are batched into one inference (`--batch-window-us`).
//! `sample` draws a policy's action from the softmax of its logits instead of taking the
//! largest (engine agents ignore it).
//!
//! `/act/batch` takes `{"agent": NAME, "obs": [OBS, ...], "sessions": [ID|null, ...]?,
//! "sample": BOOL?, "seed": N?}` (fresh agent `i` seeded `seed + i`) and answers
//! `{"actions": [...], "agent": NAME, "version": V}`; a policy scores all rows in one
//! inference.
//!
//! Bad input is answered 4xx with `{"error": "...", "field": "..."}` (see [`crate::http::api`]),
//! the message naming the field too (`obs.board[3]: ...`); an unknown agent (404) lists the
//! hosted ones.

use crate::access::Client;
use crate::batcher::Hosted;
use crate::hosted::{Resolved, SessionError, SessionOwner};
use crate::http::api::{error_response, json_bytes, parse_obs, read_json, scan, ApiError};
use crate::metrics::label;
use crate::AppState;
use axum::body::Bytes;
use axum::extract::{Request, State};
use axum::http::StatusCode;
use axum::response::Response;
use axum::Extension;
use policy::{NoAction, Pick};
use rules::state::Message;
use rules::{Move, Observation};
use serde::Deserialize;
use std::borrow::Cow;
use std::sync::Arc;
use std::time::Instant;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// Most observations in one `/act/batch` request.
pub const MAX_BATCH_OBS: usize = 4096;

/// The routes of this module.
pub fn routes() -> OpenApiRouter<Arc<AppState>> {
    OpenApiRouter::new()
        .routes(routes!(act))
        .routes(routes!(act_batch))
}

impl From<SessionError> for ApiError {
    fn from(e: SessionError) -> ApiError {
        let status = match e {
            SessionError::WrongAgent { .. } => StatusCode::CONFLICT,
            SessionError::TooMany => StatusCode::SERVICE_UNAVAILABLE,
            SessionError::BadId => StatusCode::BAD_REQUEST,
            SessionError::OverQuota(over) => return over.into(),
        };
        ApiError::new(status, e.to_string())
    }
}

/// The fields of a request body, each kept as raw JSON text to be checked with its name.
struct Fields<'a> {
    agent: Option<&'a str>,
    obs: Option<&'a str>,
    session: Option<&'a str>,
    sessions: Option<&'a str>,
    sample: Option<&'a str>,
    seed: Option<&'a str>,
}

const FIELDS: [&str; 6] = ["agent", "obs", "session", "sessions", "sample", "seed"];

fn body_fields(body: &[u8]) -> Result<Fields<'_>, ApiError> {
    if body.iter().all(u8::is_ascii_whitespace) {
        return Err(ApiError::bad(
            "empty body: expected a JSON object with 'agent' and 'obs'",
        ));
    }
    let text = std::str::from_utf8(body)
        .map_err(|e| ApiError::bad(format!("the body is not UTF-8: {e}")))?;
    if !text.trim_start().starts_with('{') {
        return Err(ApiError::bad(format!(
            "expected a JSON object with 'agent' and 'obs', found {}",
            scan::kind_of(text)
        )));
    }
    let [agent, obs, session, sessions, sample, seed] =
        scan::object_fields(text, FIELDS, true).map_err(ApiError::bad)?;
    Ok(Fields {
        agent,
        obs,
        session,
        sessions,
        sample,
        seed,
    })
}

/// A field's value as `T`; `null` counts as absent.
fn typed<'a, T: Deserialize<'a>>(
    raw: Option<&'a str>,
    name: &str,
    expected: &str,
) -> Result<Option<T>, ApiError> {
    match raw {
        None => Ok(None),
        Some("null") => Ok(None),
        Some(r) => serde_json::from_str(r).map(Some).map_err(|_| {
            ApiError::bad(format!(
                "{name}: expected {expected}, found {}",
                scan::kind_of(r)
            ))
            .at(name)
        }),
    }
}

/// What `/act` and `/act/batch` read alike: the agent and how it plays.
struct Common<'a> {
    agent: Cow<'a, str>,
    resolved: Resolved,
    sample: bool,
    seed: Option<u64>,
}

impl Common<'_> {
    /// How a policy picks for this request.
    fn pick(&self) -> Pick {
        if self.sample {
            Pick::Sample
        } else {
            Pick::Greedy
        }
    }
}

/// The answer when a policy's logits give no action (all NaN).
fn no_action(e: NoAction) -> ApiError {
    ApiError::internal(e.to_string())
}

fn common<'a>(s: &AppState, f: &Fields<'a>) -> Result<Common<'a>, ApiError> {
    let agent: Cow<'a, str> =
        typed(f.agent, "agent", "a string (an agent name)")?.ok_or_else(|| {
            ApiError::bad("agent: missing (an agent name, see GET /agents)").at("agent")
        })?;
    let resolved = s
        .agents
        .resolve(&agent)
        .map_err(|e| ApiError::new(StatusCode::NOT_FOUND, e).at("agent"))?;
    if crate::hosted::is_planner(&agent) {
        return Err(ApiError::bad(planner_per_request(&agent)).at("agent"));
    }
    // A `+sample` name samples unless the request says otherwise.
    let sample = typed(f.sample, "sample", "true or false")?
        .unwrap_or(matches!(resolved, Resolved::Policy(_, Pick::Sample)));
    let seed = typed(f.seed, "seed", "a whole number 0..2^64")?;
    Ok(Common {
        agent,
        resolved,
        sample,
        seed,
    })
}

/// Why planner `agent` is not played per request.
pub fn planner_per_request(agent: &str) -> String {
    format!(
        "agent '{agent}' plays only in matches (POST /matches, vs: rooms, the ladder): each \
         of its moves spends up to the server's --search-ms of CPU, so its seats are \
         bounded per match (--search-seats), not per request"
    )
}

/// The answer of `route`: the reply with its latency counted, or the error.
fn finish(
    s: &AppState,
    route: &'static str,
    started: Instant,
    r: Result<(Vec<u8>, String), ApiError>,
) -> Response {
    match r {
        Ok((body, agent)) => {
            s.metrics.observe(
                "act_latency_seconds",
                label("agent", &agent),
                started.elapsed(),
            );
            json_bytes(StatusCode::OK, body)
        }
        Err(e) => error_response(&s.metrics, route, e),
    }
}

#[derive(serde::Serialize)]
struct ActReply<'a> {
    action: u8,
    /// In radio games, the words an agent that talks sends with its action.
    #[serde(skip_serializing_if = "Option::is_none")]
    message: Option<Message>,
    agent: &'a str,
    version: &'a str,
}

#[utoipa::path(
    post,
    path = "/act",
    tag = "act",
    operation_id = "act",
    request_body = crate::http::openapi::ActRequest,
    responses(
        (status = 200, description = "The agent's action", body = crate::http::openapi::ActAnswer),
        (status = 400, description = "A bad field, named in `field` and the message (`obs.board[3]: ...`)", body = crate::http::api::ApiError),
        (status = 404, description = "No such agent (the message lists the hosted ones)", body = crate::http::api::ApiError),
        (status = 409, description = "The session plays another agent", body = crate::http::api::ApiError),
        (status = 413, description = "The body is over `--max-frame-bytes`", body = crate::http::api::ApiError),
        (status = 415, description = "Not `Content-Type: application/json`", body = crate::http::api::ApiError),
        (status = 429, description = "Over a quota (`rate`, `act_sessions`)", body = crate::http::api::ApiError),
        (status = 503, description = "Too many sessions", body = crate::http::api::ApiError),
    ),
)]
async fn act(
    State(s): State<Arc<AppState>>,
    Extension(client): Extension<Client>,
    request: Request,
) -> Response {
    let started = Instant::now();
    // `label("route", "/act")`, written out: this counts every request.
    s.metrics.inc("http_requests_total", r#"route="/act""#);
    let r = match read_json(
        request,
        s.config.max_frame_bytes,
        s.config.body_read_timeout(),
    )
    .await
    {
        Ok(b) => act_one(&s, &b, &client).await,
        Err(e) => Err(e),
    };
    finish(&s, "/act", started, r)
}

async fn act_one(
    s: &AppState,
    body: &[u8],
    client: &Client,
) -> Result<(Vec<u8>, String), ApiError> {
    let owner = SessionOwner {
        client,
        quotas: &s.quotas,
    };
    let f = body_fields(body)?;
    if f.sessions.is_some() {
        return Err(
            ApiError::bad("sessions: only for /act/batch; /act takes one 'session'").at("sessions"),
        );
    }
    let c = common(s, &f)?;
    let raw_obs = f.obs.ok_or_else(|| {
        ApiError::bad("obs: missing (the observation, a JSON object or a JSON string of one)")
            .at("obs")
    })?;
    let session: Option<Cow<str>> = typed(f.session, "session", "a string")?;
    claim_sessions(s, client, session.as_deref().into_iter()).await?;
    let play = match &c.resolved {
        Resolved::Builtin(name) => {
            let obs = parse_obs(raw_obs, "obs")?;
            let seed = || c.seed.unwrap_or_else(rand::random);
            match &session {
                Some(id) => s.agents.act_in_session(owner, id, name, seed, &obs)?,
                None => {
                    let mut a = agents::registry::create(name, seed())
                        .expect("a resolved name creates an agent");
                    a.play(&obs)
                }
            }
        }
        Resolved::Policy(h, _) => {
            // Tell the batcher early that a row is coming, so it waits for it.
            let ticket = h.announce();
            let obs = parse_obs(raw_obs, "obs")?;
            let seed = c.seed.unwrap_or_else(rand::random);
            let mut seat = s
                .agents
                .policy_seat(owner, session.as_deref(), &c.agent, || {
                    h.policy.seat(c.pick(), seed)
                })?;
            let mut row = vec![0.0; h.policy.layout().row_len()].into_boxed_slice();
            seat.with(|seat| seat.featurize(&obs, &mut row));
            let logits = h.logits(ticket, row).await.map_err(ApiError::internal)?;
            let action = seat
                .with(|seat| seat.choose(&obs, logits))
                .map_err(no_action)?
                .action;
            Move::silent(action)
        }
    };
    let version = c.resolved.version();
    let body = serde_json::to_vec(&ActReply {
        action: play.action.id(),
        message: play.message,
        agent: &c.agent,
        version,
    })
    .expect("a reply serializes");
    Ok((body, c.agent.into_owned()))
}

#[derive(serde::Serialize)]
struct BatchReply<'a> {
    actions: Vec<u8>,
    /// In radio games, when an agent that talks answered: the words sent with each action
    /// (`null`: silence).
    #[serde(skip_serializing_if = "Option::is_none")]
    messages: Option<Vec<Option<Message>>>,
    agent: &'a str,
    version: &'a str,
}

#[utoipa::path(
    post,
    path = "/act/batch",
    tag = "act",
    operation_id = "act_batch",
    request_body = crate::http::openapi::ActBatchRequest,
    responses(
        (status = 200, description = "One action per observation", body = crate::http::openapi::ActBatchAnswer),
        (status = 400, description = "A bad field, named in `field` and the message (`obs.board[3]: ...`)", body = crate::http::api::ApiError),
        (status = 404, description = "No such agent (the message lists the hosted ones)", body = crate::http::api::ApiError),
        (status = 409, description = "The session plays another agent", body = crate::http::api::ApiError),
        (status = 413, description = "The body is over `--max-frame-bytes`", body = crate::http::api::ApiError),
        (status = 415, description = "Not `Content-Type: application/json`", body = crate::http::api::ApiError),
        (status = 429, description = "Over a quota (`rate`, `act_sessions`)", body = crate::http::api::ApiError),
        (status = 503, description = "Too many sessions", body = crate::http::api::ApiError),
    ),
)]
async fn act_batch(
    State(s): State<Arc<AppState>>,
    Extension(client): Extension<Client>,
    request: Request,
) -> Response {
    let started = Instant::now();
    s.metrics
        .inc("http_requests_total", label("route", "/act/batch"));
    let r = match read_json(
        request,
        s.config.max_frame_bytes,
        s.config.body_read_timeout(),
    )
    .await
    {
        Ok(b) => act_many(&s, b, client).await,
        Err(e) => Err(e),
    };
    finish(&s, "/act/batch", started, r)
}

/// The observations of an `/act/batch` request, with what each one plays with.
struct Items {
    obs: Vec<Observation>,
    /// One session id (or none) per observation.
    sessions: Option<Vec<Option<String>>>,
    /// Observation `i`'s fresh agent is seeded `base_seed + i`.
    base_seed: u64,
}

impl Items {
    /// The session of observation `i`, if it has one.
    fn session(&self, i: usize) -> Option<&str> {
        self.sessions.as_ref().and_then(|v| v[i].as_deref())
    }

    /// The seed of observation `i`'s fresh agent.
    fn seed(&self, i: usize) -> u64 {
        self.base_seed.wrapping_add(i as u64)
    }
}

async fn act_many(
    s: &Arc<AppState>,
    body: Bytes,
    client: Client,
) -> Result<(Vec<u8>, String), ApiError> {
    let (common, items) = read_batch(s, &body)?;
    let ids = items
        .sessions
        .iter()
        .flatten()
        .flatten()
        .map(String::as_str);
    claim_sessions(s, &client, ids).await?;
    let plays = match common.resolved.clone() {
        Resolved::Builtin(name) => {
            builtin_actions(s, name, items, obs_len_small(&body), client).await?
        }
        Resolved::Policy(h, _) => policy_actions(s, &h, &common, &items, &client).await?,
    };
    let version = common.resolved.version();
    let talked = plays.iter().any(|p| p.message.is_some());
    let body = serde_json::to_vec(&BatchReply {
        actions: plays.iter().map(|p| p.action.id()).collect(),
        messages: talked.then(|| plays.iter().map(|p| p.message).collect()),
        agent: &common.agent,
        version,
    })
    .expect("a reply serializes");
    Ok((body, common.agent.into_owned()))
}

/// With replicas, claims in the database the sessions of `ids` this replica does not hold
/// yet: a session another live replica holds is a 409, never a fresh agent in its place
/// (the load balancer should route by the `X-Pommer-Session` header; docs/deploy.md).
async fn claim_sessions<'a>(
    s: &AppState,
    client: &Client,
    ids: impl Iterator<Item = &'a str>,
) -> Result<(), ApiError> {
    if !s.db.replicated() {
        return Ok(());
    }
    for id in ids {
        if s.agents.holds_session(client, id) {
            continue;
        }
        let claimed =
            s.db.claim_session(&crate::hosted::session_key(client, id))
                .await;
        match claimed {
            Ok(None) => {}
            Ok(Some(holder)) => {
                return Err(ApiError::new(
                    StatusCode::CONFLICT,
                    format!(
                        "session '{id}' is held by replica '{holder}', not this one ('{}'): \
                         send a session's requests to one replica (route by the \
                         X-Pommer-Session header)",
                        s.db.replica()
                    ),
                )
                .at("session"))
            }
            Err(e) => {
                return Err(ApiError::new(
                    StatusCode::SERVICE_UNAVAILABLE,
                    format!("cannot claim session '{id}' across replicas: {e:#}"),
                ))
            }
        }
    }
    Ok(())
}

/// Reads an `/act/batch` body: its agent and how it plays, and its observations.
fn read_batch<'a>(s: &AppState, body: &'a [u8]) -> Result<(Common<'a>, Items), ApiError> {
    let f = body_fields(body)?;
    if f.session.is_some() {
        return Err(ApiError::bad(
            "session: /act/batch takes 'sessions', a list with one id (or null) per observation",
        )
        .at("session"));
    }
    let common = common(s, &f)?;
    let raws = obs_items(f.obs)?;
    let sessions: Option<Vec<Option<String>>> = typed(
        f.sessions,
        "sessions",
        "a list of session ids (strings or null)",
    )?;
    if let Some(ids) = &sessions {
        if ids.len() != raws.len() {
            return Err(ApiError::bad(format!(
                "sessions: {} ids for {} observations",
                ids.len(),
                raws.len()
            ))
            .at("sessions"));
        }
    }
    let obs: Vec<Observation> = raws
        .iter()
        .enumerate()
        .map(|(i, r)| parse_obs(r, &format!("obs[{i}]")))
        .collect::<Result<_, _>>()?;
    let base_seed = common.seed.unwrap_or_else(rand::random);
    let items = Items {
        obs,
        sessions,
        base_seed,
    };
    Ok((common, items))
}

/// The raw observations of `/act/batch`'s `obs`: 1 to [`MAX_BATCH_OBS`] of them.
fn obs_items(raw: Option<&str>) -> Result<Vec<&str>, ApiError> {
    let raw =
        raw.ok_or_else(|| ApiError::bad("obs: missing (a list of observations)").at("obs"))?;
    if !raw.starts_with('[') {
        return Err(ApiError::bad(format!(
            "obs: expected a list of observations, found {}",
            scan::kind_of(raw)
        ))
        .at("obs"));
    }
    let raws = scan::array_items(raw).map_err(|e| ApiError::bad(format!("obs: {e}")).at("obs"))?;
    if raws.is_empty() {
        return Err(ApiError::bad("obs: the list is empty").at("obs"));
    }
    if raws.len() > MAX_BATCH_OBS {
        return Err(ApiError::new(
            StatusCode::PAYLOAD_TOO_LARGE,
            format!("obs: {} observations, at most {MAX_BATCH_OBS}", raws.len()),
        )
        .at("obs"));
    }
    Ok(raws)
}

/// The actions of engine agent `name` for a batch: each observation's session agent, or a
/// fresh agent. Small batches run right on the async worker, larger ones on the blocking
/// pool.
async fn builtin_actions(
    s: &Arc<AppState>,
    name: &'static str,
    items: Items,
    small: bool,
    client: Client,
) -> Result<Vec<Move>, ApiError> {
    let state = s.clone();
    let run = move || -> Result<Vec<Move>, ApiError> {
        let owner = SessionOwner {
            client: &client,
            quotas: &state.quotas,
        };
        let mut out = Vec::with_capacity(items.obs.len());
        for (i, o) in items.obs.iter().enumerate() {
            let seed = items.seed(i);
            out.push(match items.session(i) {
                Some(id) => state.agents.act_in_session(owner, id, name, || seed, o)?,
                None => agents::registry::create(name, seed)
                    .expect("a resolved name creates an agent")
                    .play(o),
            });
        }
        Ok(out)
    };
    if small {
        run()
    } else {
        tokio::task::spawn_blocking(run)
            .await
            .map_err(|e| ApiError::internal(e.to_string()))?
    }
}

/// The actions of policy `h` for a batch: every row featurized on its seat (a session's,
/// or a fresh one), all scored in one inference, each action chosen on its seat.
async fn policy_actions(
    s: &AppState,
    h: &Hosted,
    common: &Common<'_>,
    items: &Items,
    client: &Client,
) -> Result<Vec<Move>, ApiError> {
    let owner = SessionOwner {
        client,
        quotas: &s.quotas,
    };
    let row_len = h.policy.layout().row_len();
    let mut rows = vec![0.0f32; items.obs.len() * row_len];
    let mut seats = Vec::with_capacity(items.obs.len());
    for (i, (o, row)) in items
        .obs
        .iter()
        .zip(rows.chunks_exact_mut(row_len))
        .enumerate()
    {
        let mut seat = s
            .agents
            .policy_seat(owner, items.session(i), &common.agent, || {
                h.policy.seat(common.pick(), items.seed(i))
            })?;
        seat.with(|seat| seat.featurize(o, row));
        seats.push(seat);
    }
    let p = h.policy.clone();
    let logits = tokio::task::spawn_blocking(move || p.logits(&rows))
        .await
        .map_err(|e| ApiError::internal(e.to_string()))?
        .map_err(|e| ApiError::internal(format!("inference failed: {e:#}")))?;
    logits
        .into_iter()
        .zip(&items.obs)
        .zip(&mut seats)
        .map(|((l, o), seat)| {
            seat.with(|seat| seat.choose(o, l))
                .map(|c| Move::silent(c.action))
                .map_err(no_action)
        })
        .collect()
}

/// Whether a batch is small enough to run its engine agents right on the async worker (a
/// SmartSimple decision takes tens of microseconds).
fn obs_len_small(body: &[u8]) -> bool {
    body.len() <= 64 * 1024
}
