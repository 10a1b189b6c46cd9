//! The reference's HTTP agent protocol, as its `DockerAgentRunner` serves it and its
//! `HttpAgent` and `DockerAgent` call it, for any hosted agent: under `/agents/<name>/` on
//! the main port, and at the root path of an extra port (`--agent-port 10080=simple`).
//!
//! - `GET /ping` → `{"success":true}`
//! - `POST /init_agent` `{"id": "0", "game_type": "2"}` (JSON strings, as `HttpAgent` sends
//!   them) → `{"success":true}`; creates the route's agent (seeded with the id)
//! - `POST /action` `{"obs": "<observation JSON>", "action_space": "6"}` → `{"action":N}`
//!   (in radio games, action space `"[6, 8, 8]"`, an agent that talks answers
//!   `{"action":[N,W1,W2]}`)
//! - `POST /episode_end` `{"reward": "1"}` → `{"success":true}`; resets the agent
//! - `POST /shutdown` `{}` → `{"success":true}`; drops the agent
//!
//! Answers are byte for byte Flask's `jsonify`: `application/json`, compact, one trailing
//! newline. Each client (an API key, or an anonymous address) has its own agent instance
//! per route, as each user of the reference has its own container: one client's
//! `init_agent`, `episode_end` or `shutdown` never touches another's game. Each instance
//! takes a place in the client's `act_sessions` quota until `shutdown` (429 past it).
//! `/action` before `init_agent` creates it with seed 0. The reference answers malformed requests
//! with an HTML 400/500 page; this server answers 400 with `{"error": "...", "field": "..."}`
//! (see [`crate::http::api`]). Plain numbers (not JSON strings) are accepted for `id`, `game_type` and `reward`,
//! and an object for `obs`.

use crate::access::quota::{Hold, Resource};
use crate::access::Client;
use crate::batcher::Hosted;
use crate::hosted::Resolved;
use crate::http::api::{error_response, json_bytes, parse_obs, read_body, scan, ApiError};
use crate::metrics::label;
use crate::AppState;
use agents::Agent;
use axum::body::Bytes;
use axum::extract::{Path, Request, State};
use axum::http::StatusCode;
use axum::response::Response;
use axum::Extension;
use policy::Seat;
use rules::Move;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// Flask's `jsonify(success=True)`.
pub const SUCCESS: &[u8] = b"{\"success\":true}\n";

/// The routes under `/agents/<name>/` of the main port.
pub fn routes() -> OpenApiRouter<Arc<AppState>> {
    OpenApiRouter::new().nest("/agents/{name}", protocol(Arc::new(Slots::new(None))))
}

/// The agent protocol for one agent at the root path of an extra port.
pub fn root_routes(agent: String) -> OpenApiRouter<Arc<AppState>> {
    protocol(Arc::new(Slots::new(Some(agent))))
}

/// Where a route finds its agent: one slot per client and agent, made on first use.
struct Slots {
    /// An extra port's one agent; `None`: the agent named in the path.
    fixed: Option<String>,
    /// (the client's owner string, the agent) → its slot.
    map: Mutex<HashMap<(String, String), Arc<Slot>>>,
}

impl Slots {
    fn new(fixed: Option<String>) -> Slots {
        Slots {
            fixed,
            map: Mutex::default(),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<(String, String), Arc<Slot>>> {
        self.map.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The agent a request is for: the port's, or the hosted one its path names.
    fn agent(&self, s: &AppState, name: Option<String>) -> Result<String, ApiError> {
        match (&self.fixed, name) {
            (Some(agent), _) => Ok(agent.clone()),
            (None, Some(name)) => {
                s.agents
                    .check(&name)
                    .map_err(|e| ApiError::new(StatusCode::NOT_FOUND, e).at("name"))?;
                Ok(name)
            }
            (None, None) => Err(ApiError::new(
                StatusCode::NOT_FOUND,
                "no agent named in the path",
            )),
        }
    }

    /// `client`'s slot of `agent`, made (taking a place in its quota) if it has none.
    fn get(&self, s: &AppState, client: &Client, agent: String) -> Result<Arc<Slot>, ApiError> {
        let key = (client.owner(), agent);
        let mut map = self.lock();
        if let Some(slot) = map.get(&key) {
            return Ok(slot.clone());
        }
        let place = s.quotas.hold(client, Resource::ActSessions)?;
        let slot = Arc::new(Slot::new(key.1.clone(), place));
        map.insert(key, slot.clone());
        Ok(slot)
    }

    /// Drops `client`'s slot of `agent` (after `shutdown`), giving back its place.
    fn forget(&self, client: &Client, agent: &str) {
        self.lock().remove(&(client.owner(), agent.to_string()));
    }

    /// The metrics label of a route.
    fn route(&self, op: Op) -> String {
        let prefix = match self.fixed {
            Some(_) => "agent_port",
            None => "/agents/{name}",
        };
        format!("{prefix}/{}", op.path())
    }
}

/// The protocol's five routes.
#[derive(Clone, Copy)]
enum Op {
    Ping,
    InitAgent,
    Action,
    EpisodeEnd,
    Shutdown,
}

impl Op {
    fn path(self) -> &'static str {
        match self {
            Op::Ping => "ping",
            Op::InitAgent => "init_agent",
            Op::Action => "action",
            Op::EpisodeEnd => "episode_end",
            Op::Shutdown => "shutdown",
        }
    }
}

/// The five routes over `slots` (handed to each handler as an extension, so that each
/// route is a function its annotation documents).
fn protocol(slots: Arc<Slots>) -> OpenApiRouter<Arc<AppState>> {
    OpenApiRouter::new()
        .routes(routes!(ping_route))
        .routes(routes!(init_agent_route))
        .routes(routes!(action_route))
        .routes(routes!(episode_end_route))
        .routes(routes!(shutdown_route))
        .layer(Extension(slots))
}

#[utoipa::path(
    get,
    path = "/ping",
    tag = "agent-protocol",
    operation_id = "agent_ping",
    description = "Whether the agent is up; makes no agent. Also at `/ping` on each `--agent-port`.",
    params(("name" = String, Path, description = "A hosted agent (`GET /agents`)")),
    responses(
        (status = 200, description = "As the reference's Flask answers it (compact JSON, one trailing newline)", body = crate::http::openapi::Success),
        (status = 400, description = "A malformed request, naming the field", body = crate::http::api::ApiError),
        (status = 404, description = "No such agent", body = crate::http::api::ApiError),
        (status = 429, description = "Over the act_sessions quota", body = crate::http::api::ApiError),
    ),
)]
async fn ping_route(
    State(s): State<Arc<AppState>>,
    Extension(slots): Extension<Arc<Slots>>,
    Extension(client): Extension<Client>,
    name: Option<Path<String>>,
    body: Request,
) -> Response {
    serve(Op::Ping, s, slots, client, name, body).await
}

#[utoipa::path(
    post,
    path = "/init_agent",
    tag = "agent-protocol",
    operation_id = "agent_init",
    description = "Creates the client's agent of this route, seeded with the id. Also at `/init_agent` on each `--agent-port`.",
    params(("name" = String, Path, description = "A hosted agent (`GET /agents`)")),
    request_body(content = crate::http::openapi::InitAgentRequest, content_type = "application/json", description = "Any content type is read as JSON (the reference's clients are not ours to change)"),
    responses(
        (status = 200, description = "As the reference's Flask answers it (compact JSON, one trailing newline)", body = crate::http::openapi::Success),
        (status = 400, description = "A malformed request, naming the field", body = crate::http::api::ApiError),
        (status = 404, description = "No such agent", body = crate::http::api::ApiError),
        (status = 429, description = "Over the act_sessions quota", body = crate::http::api::ApiError),
    ),
)]
async fn init_agent_route(
    State(s): State<Arc<AppState>>,
    Extension(slots): Extension<Arc<Slots>>,
    Extension(client): Extension<Client>,
    name: Option<Path<String>>,
    body: Request,
) -> Response {
    serve(Op::InitAgent, s, slots, client, name, body).await
}

#[utoipa::path(
    post,
    path = "/action",
    tag = "agent-protocol",
    operation_id = "agent_action",
    description = "The agent's action for an observation (created with seed 0 if `init_agent` was not called). Also at `/action` on each `--agent-port`.",
    params(("name" = String, Path, description = "A hosted agent (`GET /agents`)")),
    request_body(content = crate::http::openapi::ActionRequest, content_type = "application/json", description = "Any content type is read as JSON (the reference's clients are not ours to change)"),
    responses(
        (status = 200, description = "As the reference's Flask answers it (compact JSON, one trailing newline)", body = crate::http::openapi::ActionReply),
        (status = 400, description = "A malformed request, naming the field", body = crate::http::api::ApiError),
        (status = 404, description = "No such agent", body = crate::http::api::ApiError),
        (status = 429, description = "Over the act_sessions quota", body = crate::http::api::ApiError),
    ),
)]
async fn action_route(
    State(s): State<Arc<AppState>>,
    Extension(slots): Extension<Arc<Slots>>,
    Extension(client): Extension<Client>,
    name: Option<Path<String>>,
    body: Request,
) -> Response {
    serve(Op::Action, s, slots, client, name, body).await
}

#[utoipa::path(
    post,
    path = "/episode_end",
    tag = "agent-protocol",
    operation_id = "agent_episode_end",
    description = "Resets the agent for the next game. Also at `/episode_end` on each `--agent-port`.",
    params(("name" = String, Path, description = "A hosted agent (`GET /agents`)")),
    request_body(content = crate::http::openapi::EpisodeEndRequest, content_type = "application/json", description = "Any content type is read as JSON (the reference's clients are not ours to change)"),
    responses(
        (status = 200, description = "As the reference's Flask answers it (compact JSON, one trailing newline)", body = crate::http::openapi::Success),
        (status = 400, description = "A malformed request, naming the field", body = crate::http::api::ApiError),
        (status = 404, description = "No such agent", body = crate::http::api::ApiError),
        (status = 429, description = "Over the act_sessions quota", body = crate::http::api::ApiError),
    ),
)]
async fn episode_end_route(
    State(s): State<Arc<AppState>>,
    Extension(slots): Extension<Arc<Slots>>,
    Extension(client): Extension<Client>,
    name: Option<Path<String>>,
    body: Request,
) -> Response {
    serve(Op::EpisodeEnd, s, slots, client, name, body).await
}

#[utoipa::path(
    post,
    path = "/shutdown",
    tag = "agent-protocol",
    operation_id = "agent_shutdown",
    description = "Drops the agent, giving back its place in the client's quota. Also at `/shutdown` on each `--agent-port`.",
    params(("name" = String, Path, description = "A hosted agent (`GET /agents`)")),
    request_body(content = Object, content_type = "application/json", description = "Any content type is read as JSON (the reference's clients are not ours to change)"),
    responses(
        (status = 200, description = "As the reference's Flask answers it (compact JSON, one trailing newline)", body = crate::http::openapi::Success),
        (status = 400, description = "A malformed request, naming the field", body = crate::http::api::ApiError),
        (status = 404, description = "No such agent", body = crate::http::api::ApiError),
        (status = 429, description = "Over the act_sessions quota", body = crate::http::api::ApiError),
    ),
)]
async fn shutdown_route(
    State(s): State<Arc<AppState>>,
    Extension(slots): Extension<Arc<Slots>>,
    Extension(client): Extension<Client>,
    name: Option<Path<String>>,
    body: Request,
) -> Response {
    serve(Op::Shutdown, s, slots, client, name, body).await
}

/// Answers one protocol request: `op` for `client`'s agent of the route.
async fn serve(
    op: Op,
    s: Arc<AppState>,
    slots: Arc<Slots>,
    client: Client,
    name: Option<Path<String>>,
    body: Request,
) -> Response {
    let route = slots.route(op);
    s.metrics.inc("http_requests_total", label("route", &route));
    let response = async {
        let agent = slots.agent(&s, name.map(|p| p.0))?;
        let slot = match op {
            // A ping makes no agent.
            Op::Ping => return Ok(flask(SUCCESS.to_vec())),
            _ => slots.get(&s, &client, agent)?,
        };
        match op {
            Op::Ping => Ok(flask(SUCCESS.to_vec())),
            Op::InitAgent => init_agent(&s, &slot, body).await,
            Op::Action => action(&s, &slot, body).await,
            Op::EpisodeEnd => episode_end(&s, &slot, body).await,
            Op::Shutdown => {
                let done = shutdown(&s, &slot, body).await;
                slots.forget(&client, &slot.name);
                done
            }
        }
    }
    .await;
    response.unwrap_or_else(|e| error_response(&s.metrics, &route, e))
}

/// One route's agent: what a reference agent container holds.
struct Slot {
    name: String,
    state: Mutex<SlotState>,
    /// Its place in its client's quota.
    _place: Hold,
}

#[derive(Default)]
struct SlotState {
    agent: Option<SlotAgent>,
    /// From `init_agent`.
    id: Option<u8>,
    game_type: Option<u8>,
    episodes: u64,
}

enum SlotAgent {
    /// An engine agent, stateful across the steps of a game.
    Builtin(Box<dyn Agent>),
    /// A policy, through its batcher, on a seat (greedy or sampling as its name says,
    /// with the memory of the game its feature layout may read).
    Policy(Arc<Hosted>, Seat),
}

impl Slot {
    fn new(name: String, place: Hold) -> Slot {
        Slot {
            name,
            state: Mutex::new(SlotState::default()),
            _place: place,
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, SlotState> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
}

fn new_agent(s: &AppState, name: &str, seed: u64) -> Result<SlotAgent, ApiError> {
    if crate::hosted::is_planner(name) {
        return Err(ApiError::bad(crate::http::act::planner_per_request(name)));
    }
    match s.agents.resolve(name) {
        Ok(Resolved::Policy(h, pick)) => {
            let seat = h.policy.seat(pick, seed);
            Ok(SlotAgent::Policy(h, seat))
        }
        Ok(Resolved::Builtin(_)) => s
            .agents
            .create(name, seed)
            .map(SlotAgent::Builtin)
            .map_err(|e| ApiError::new(StatusCode::NOT_FOUND, e)),
        Err(e) => Err(ApiError::new(StatusCode::NOT_FOUND, e)),
    }
}

/// A Flask `jsonify` answer: the bytes given, `application/json`.
fn flask(body: Vec<u8>) -> Response {
    json_bytes(StatusCode::OK, body)
}

struct Fields<'a> {
    obs: Option<&'a str>,
    id: Option<&'a str>,
    game_type: Option<&'a str>,
    reward: Option<&'a str>,
}

/// The body of a protocol request, whatever its `Content-Type`: the reference's
/// `HttpAgent` sends `application/json`, but the clients of agent containers are not ours
/// to change, so these routes take the body as it comes.
async fn fields_of(s: &AppState, body: Request) -> Result<Bytes, ApiError> {
    read_body(body, s.config.max_frame_bytes, s.config.body_read_timeout()).await
}

fn parse_fields(body: &[u8]) -> Result<Fields<'_>, ApiError> {
    let text = std::str::from_utf8(body)
        .map_err(|e| ApiError::bad(format!("the body is not UTF-8: {e}")))?;
    if text.trim().is_empty() {
        return Err(ApiError::bad("empty body: expected a JSON object"));
    }
    if !text.trim_start().starts_with('{') {
        return Err(ApiError::bad(format!(
            "expected a JSON object, found {}",
            scan::kind_of(text)
        )));
    }
    // Other members (`action_space`) are not needed.
    let [obs, id, game_type, reward] =
        scan::object_fields(text, ["obs", "id", "game_type", "reward"], false)
            .map_err(ApiError::bad)?;
    Ok(Fields {
        obs,
        id,
        game_type,
        reward,
    })
}

/// A whole number sent as `HttpAgent` sends it: a JSON string of JSON (`"2"`), or plainly.
fn json_int(text: &str, name: &str) -> Result<i64, ApiError> {
    let inner: std::borrow::Cow<str> = if text.starts_with('"') {
        serde_json::from_str(text).map_err(|e| ApiError::bad(format!("{name}: {e}")).at(name))?
    } else {
        text.into()
    };
    let v: serde_json::Value = serde_json::from_str(inner.trim()).map_err(|_| {
        ApiError::bad(format!(
            "{name}: expected a number (as a JSON string, e.g. \"1\"), found {text}"
        ))
        .at(name)
    })?;
    v.as_i64()
        .or_else(|| v.as_f64().filter(|f| f.fract() == 0.0).map(|f| f as i64))
        .ok_or_else(|| {
            ApiError::bad(format!(
                "{name}: expected a whole number, found {}",
                scan::kind_of(&inner)
            ))
            .at(name)
        })
}

async fn init_agent(s: &AppState, slot: &Slot, body: Request) -> Result<Response, ApiError> {
    let r: Result<(), ApiError> = async {
        let bytes = fields_of(s, body).await?;
        let f = parse_fields(&bytes)?;
        let id = match f.id {
            Some(raw) => {
                let id = json_int(raw, "id")?;
                if !(0..=3).contains(&id) {
                    return Err(ApiError::bad(format!("id: {id} is not a seat 0-3")).at("id"));
                }
                Some(id as u8)
            }
            None => {
                return Err(ApiError::bad("id: missing (the agent's seat, e.g. \"0\")").at("id"))
            }
        };
        let game_type = match f.game_type {
            Some(raw) => {
                let g = json_int(raw, "game_type")?;
                if !(1..=4).contains(&g) {
                    return Err(ApiError::bad(format!(
                        "game_type: unknown game type {g} (1 FFA, 2 Team, 3 TeamRadio, 4 OneVsOne)"
                    ))
                    .at("game_type"));
                }
                Some(g as u8)
            }
            None => None,
        };
        let agent = new_agent(s, &slot.name, id.unwrap_or(0) as u64)?;
        let mut st = slot.lock();
        st.agent = Some(agent);
        st.id = id;
        st.game_type = game_type;
        Ok(())
    }
    .await;
    r.map(|()| flask(SUCCESS.to_vec()))
}

async fn action(s: &AppState, slot: &Slot, body: Request) -> Result<Response, ApiError> {
    let r: Result<Move, ApiError> = async {
        let bytes = fields_of(s, body).await?;
        let f = parse_fields(&bytes)?;
        let raw = f.obs.ok_or_else(|| {
            ApiError::bad("obs: missing (the observation as a JSON string, as HttpAgent sends it)")
                .at("obs")
        })?;
        let obs = parse_obs(raw, "obs")?;
        let (hosted, row) = {
            let mut st = slot.lock();
            if st.agent.is_none() {
                st.agent = Some(new_agent(s, &slot.name, 0)?);
            }
            match st.agent.as_mut().expect("created above") {
                SlotAgent::Builtin(a) => return Ok(a.play(&obs)),
                SlotAgent::Policy(h, seat) => {
                    let mut row = vec![0.0; seat.layout().row_len()].into_boxed_slice();
                    seat.featurize(&obs, &mut row);
                    (h.clone(), row)
                }
            }
        };
        let logits = hosted.logits(None, row).await.map_err(ApiError::internal)?;
        let mut st = slot.lock();
        let Some(SlotAgent::Policy(_, seat)) = st.agent.as_mut() else {
            return Err(ApiError::new(
                StatusCode::CONFLICT,
                "the agent was shut down or re-initialised during this action",
            ));
        };
        seat.choose(&obs, logits)
            .map(|c| Move::silent(c.action))
            .map_err(|e| ApiError::internal(e.to_string()))
    }
    .await;
    // `jsonify(action=…)`: the bare id, or `[action, word, word]` from an agent that talks.
    r.map(|m| flask(format!("{{\"action\":{}}}\n", m.to_json()).into_bytes()))
}

async fn episode_end(s: &AppState, slot: &Slot, body: Request) -> Result<Response, ApiError> {
    let r: Result<(), ApiError> = async {
        let bytes = fields_of(s, body).await?;
        let f = parse_fields(&bytes)?;
        if let Some(raw) = f.reward {
            json_int(raw, "reward")?;
        }
        let mut st = slot.lock();
        match st.agent.as_mut() {
            Some(SlotAgent::Builtin(a)) => a.reset(),
            Some(SlotAgent::Policy(_, seat)) => seat.reset(),
            None => {}
        }
        st.episodes += 1;
        Ok(())
    }
    .await;
    r.map(|()| flask(SUCCESS.to_vec()))
}

async fn shutdown(s: &AppState, slot: &Slot, body: Request) -> Result<Response, ApiError> {
    // The reference ignores the body (`HttpAgent` sends `{}`).
    fields_of(s, body).await?;
    let mut st = slot.lock();
    st.agent = None;
    st.id = None;
    st.game_type = None;
    Ok(flask(SUCCESS.to_vec()))
}
