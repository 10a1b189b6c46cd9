//! The API description: an OpenAPI 3.1 document of every HTTP route, `GET /openapi.json`,
//! a page that lists it, `GET /docs`, and the WebSocket messages' JSON Schemas,
//! `GET /schemas/ws.json` (see [`crate::ws::schema`]).
//!
//! The document cannot drift from the router: every route is registered with
//! `utoipa_axum::routes!(handler)` on an [`OpenApiRouter`], which takes the route's path
//! and method from the handler's `#[utoipa::path]` annotation and puts the same
//! annotation into the document (`server/clippy.toml` forbids registering a route any other
//! way). [`document`] is the main port's router's own document, finished by [`finish`].
//! `tests/tests/suite/openapi.rs` asks the running server for each documented route and
//! validates real answers against their schemas.
//!
//! The types below describe the bodies that the handlers read field by field or write
//! with `json!` (they are never built: the schemas are what they are for); the records the
//! handlers serialize (matches, entrants, keys, agents, errors) derive their schemas
//! where they are defined.

use crate::db::{Entrant, MatchRecord, Played};
use crate::AppState;
use axum::http::header;
use axum::response::{Html, IntoResponse, Response};
use axum::Extension;
use serde_json::Value;
use std::sync::Arc;
use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
use utoipa::openapi::OpenApi as Document;
use utoipa::{OpenApi, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The browsable page: it fetches `/openapi.json` and lists it (no external assets).
const DOCS_HTML: &str = include_str!("docs.html");

/// The routes of this module.
pub fn routes() -> OpenApiRouter<Arc<AppState>> {
    OpenApiRouter::new()
        .routes(routes!(openapi_json))
        .routes(routes!(docs_page))
        .routes(routes!(ws_schemas))
}

/// What the document says besides its routes: the title, the tags and how clients are
/// named.
#[derive(OpenApi)]
#[openapi(
    info(
        title = "Pommerman server",
        description = "Hosted Pommerman agents (`/act`), the reference's HTTP agent protocol \
            (`/agents/{name}/...`, also at the root of each `--agent-port`), matches and their \
            replays, the ladder, API keys and the admin routes. The WebSocket match protocol \
            (`GET /` upgraded) and the spectator socket are described in docs/protocol.md; \
            their messages' JSON Schemas are at `/schemas/ws.json`. Every error is \
            `{\"error\": WHY, \"field\": NAME}`.",
        license(name = "Apache-2.0", identifier = "Apache-2.0"),
    ),
    tags(
        (name = "act", description = "One action from a hosted agent for an observation"),
        (name = "agent-protocol", description = "The reference's HttpAgent/DockerAgent protocol, \
            under /agents/{name}/ and at the root of each --agent-port"),
        (name = "matches", description = "Matches made over HTTP, their records and replays"),
        (name = "ladder", description = "The rated ladder"),
        (name = "keys", description = "API keys"),
        (name = "admin", description = "Operator routes (the admin token)"),
        (name = "meta", description = "Agents, health, metrics"),
        (name = "websocket", description = "WebSocket upgrades (messages: /schemas/ws.json)"),
        (name = "viewer", description = "The web viewer's pages"),
        (name = "docs", description = "This document and its page"),
    ),
    modifiers(&Security),
    security((), ("api_key" = [])),
)]
struct Base;

/// Adds the bearer schemes: an API key (`pmk_...`) or the admin token.
struct Security;

impl utoipa::Modify for Security {
    fn modify(&self, doc: &mut Document) {
        let components = doc.components.get_or_insert_with(Default::default);
        let bearer = |what: &str| {
            SecurityScheme::Http(
                HttpBuilder::new()
                    .scheme(HttpAuthScheme::Bearer)
                    .description(Some(what))
                    .build(),
            )
        };
        components.add_security_scheme(
            "api_key",
            bearer("An API key (`pmk_...`): `Authorization: Bearer KEY`. Without one a client plays as anonymous, counted per address."),
        );
        components.add_security_scheme(
            "admin_token",
            bearer("The server's `--admin-token`: `Authorization: Bearer TOKEN`."),
        );
    }
}

/// `routes`' document with the title, tags and security schemes added. Path parameters
/// that take the rest of the path (axum's `{*page}`) are written `{page}`: OpenAPI has no
/// other way to say so, and the operation's parameter says that it may hold slashes.
pub fn finish(routes: Document) -> Document {
    let mut doc = Base::openapi();
    doc.info.version = env!("CARGO_PKG_VERSION").to_string();
    let schemes = doc.components.take();
    doc.merge(routes);
    if let (Some(mine), Some(theirs)) = (schemes, doc.components.as_mut()) {
        theirs.security_schemes.extend(mine.security_schemes);
    }
    let paths = std::mem::take(&mut doc.paths.paths);
    doc.paths.paths = paths
        .into_iter()
        .map(|(path, item)| (path.replace("{*", "{"), item))
        .collect();
    doc
}

/// The finished document as `GET /openapi.json` answers it, which the router that serves
/// it hands to the handler (it is made from that router's own routes: `crate::app`).
#[derive(Clone, Copy)]
pub struct DocumentJson(pub &'static str);

#[utoipa::path(
    get,
    path = "/openapi.json",
    tag = "docs",
    operation_id = "openapi",
    responses((status = 200, description = "This document (OpenAPI 3.1)", content_type = "application/json", body = Object)),
)]
async fn openapi_json(Extension(DocumentJson(json)): Extension<DocumentJson>) -> Response {
    ([(header::CONTENT_TYPE, "application/json")], json).into_response()
}

#[utoipa::path(
    get,
    path = "/docs",
    tag = "docs",
    operation_id = "docs_page",
    responses((status = 200, description = "A page that lists this document's routes, parameters, bodies and schemas", content_type = "text/html", body = String)),
)]
async fn docs_page() -> Html<&'static str> {
    Html(DOCS_HTML)
}

#[utoipa::path(
    get,
    path = "/schemas/ws.json",
    tag = "docs",
    operation_id = "ws_schemas",
    responses((status = 200, description = "JSON Schemas (2020-12) of the WebSocket messages: `client` (what a player sends), `server` (what it is sent) and `spectator` (the /spectate/{id} socket)", content_type = "application/json", body = Object)),
)]
async fn ws_schemas() -> Response {
    (
        [(header::CONTENT_TYPE, "application/json")],
        crate::ws::schema::document_json(),
    )
        .into_response()
}

/// An observation as the reference's agents receive it (its `json` form, what
/// `HttpAgent` sends): a JSON object, or a JSON string of one.
#[derive(ToSchema)]
#[serde(untagged)]
pub enum ObservationInput {
    /// The observation dict.
    Object(Box<Observation>),
    /// The same, as JSON text.
    Text(String),
}

/// The reference's observation dict (item ids as the reference numbers them: 0 passage,
/// 1 rigid wall, 2 wood, 3 bomb, 4 flames, 5 fog, 6-8 power-ups, 9 dummy, 10-13 agents).
#[derive(ToSchema)]
pub struct Observation {
    /// The ids (10-13) of the agents alive.
    pub alive: Vec<u8>,
    /// The board, row by row (fogged cells 5).
    pub board: Vec<Vec<u8>>,
    /// Per cell, the blast strength of the bomb there (0 where none).
    pub bomb_blast_strength: Vec<Vec<f64>>,
    /// Per cell, the steps before the bomb there explodes (0 where none).
    pub bomb_life: Vec<Vec<f64>>,
    /// Per cell, the direction the bomb there moves (0 where none).
    pub bomb_moving_direction: Option<Vec<Vec<f64>>>,
    /// Per cell, the steps the flames there still burn (0 where none).
    pub flame_life: Option<Vec<Vec<f64>>>,
    /// The game type (1 FFA, 2 Team, 3 TeamRadio, 4 OneVsOne).
    pub game_type: Option<u8>,
    /// The env id, e.g. `PommeTeamCompetition-v0`.
    pub game_env: Option<String>,
    /// `[row, col]`.
    pub position: [u8; 2],
    pub blast_strength: u8,
    pub can_kick: bool,
    /// The teammate: an item id (9-13), or its name (`"Agent2"`, `"AgentDummy"`).
    #[schema(value_type = Value)]
    pub teammate: Value,
    pub ammo: u8,
    /// The enemies: item ids or names.
    #[schema(value_type = Vec<Value>)]
    pub enemies: Vec<Value>,
    pub step_count: Option<u32>,
    /// Radio games: the two words (0-7) the teammate sent with its last action.
    pub message: Option<[u8; 2]>,
}

/// `POST /act`'s body.
#[derive(ToSchema)]
pub struct ActRequest {
    /// A hosted agent (`GET /agents`); `ppo:NAME+sample` samples, `@VERSION` pins one.
    pub agent: String,
    pub obs: ObservationInput,
    /// Keeps a stateful agent across the requests of one game (the client's own ids).
    pub session: Option<String>,
    /// Draws a policy's action from its distribution instead of taking the likeliest.
    pub sample: Option<bool>,
    /// Seeds a fresh agent (a session's when it opens); random when absent.
    pub seed: Option<u64>,
}

/// `POST /act/batch`'s body.
#[derive(ToSchema)]
pub struct ActBatchRequest {
    pub agent: String,
    /// At most 4096 observations.
    pub obs: Vec<ObservationInput>,
    /// One session id (or null) per observation.
    pub sessions: Option<Vec<Option<String>>>,
    pub sample: Option<bool>,
    /// Observation `i`'s fresh agent is seeded `seed + i`.
    pub seed: Option<u64>,
}

/// `GET /agents`' answer.
#[derive(ToSchema)]
pub struct AgentList {
    pub agents: Vec<crate::hosted::AgentInfo>,
}

/// `GET /healthz`' answer (200 either way: the server still serves).
#[derive(ToSchema)]
pub struct Health {
    /// `ok`, or `degraded` while something keeps failing.
    pub status: HealthStatus,
    /// What fails (only when `degraded`).
    pub reasons: Option<Vec<String>>,
}

/// Whether everything works.
#[derive(ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum HealthStatus {
    Ok,
    Degraded,
}

/// `{"success": true}`, Flask's `jsonify(success=True)`.
#[derive(ToSchema)]
pub struct Success {
    pub success: bool,
}

/// `POST .../init_agent`'s body (the reference's `HttpAgent` sends JSON strings; plain
/// numbers are accepted too).
#[derive(ToSchema)]
pub struct InitAgentRequest {
    /// The agent's seat, e.g. `"0"`.
    #[schema(value_type = Value)]
    pub id: Value,
    /// The game type, e.g. `"2"`.
    #[schema(value_type = Value)]
    pub game_type: Value,
}

/// `POST .../action`'s body.
#[derive(ToSchema)]
pub struct ActionRequest {
    pub obs: ObservationInput,
    /// The action space as the reference writes it, e.g. `"6"` (not read).
    #[schema(value_type = Value)]
    pub action_space: Option<Value>,
}

/// `POST .../action`'s answer: `{"action": N}`, or in radio games `{"action": [N, W1, W2]}`.
#[derive(ToSchema)]
pub struct ActionReply {
    #[schema(value_type = Value)]
    pub action: Value,
}

/// `POST .../episode_end`'s body.
#[derive(ToSchema)]
pub struct EpisodeEndRequest {
    /// The seat's reward, e.g. `"1"`.
    #[schema(value_type = Value)]
    pub reward: Option<Value>,
}

/// `POST /matches`' body.
#[derive(ToSchema)]
pub struct NewMatchRequest {
    /// `team` (default), `ffa`, `1v1`, `radio` or a reference env id.
    pub env: Option<String>,
    /// One per seat.
    pub seats: Vec<SeatSpec>,
    /// Random when absent.
    pub seed: Option<u64>,
    /// The per-move deadline, 1..=60000 (default `--deadline-ms`).
    pub deadline_ms: Option<u64>,
    /// The least time per step, 0..=5000 (default 0), to watch it live.
    pub step_ms: Option<u64>,
}

/// One seat of a new match.
#[derive(ToSchema)]
#[serde(untagged)]
pub enum SeatSpec {
    /// A hosted agent's name (`GET /agents`), or `remote` for a WebSocket player (its
    /// room is in the answer's `join`).
    Named(String),
    /// An agent server this server calls (the reference's docker-agent protocol).
    Http(HttpSeat),
}

/// `{"http": URL}`: a seat played by the agent server at `URL` (only with the admin token
/// or a key with the `http_seats` permission, to a host of `--http-seat-hosts`).
#[derive(ToSchema)]
pub struct HttpSeat {
    /// e.g. `http://127.0.0.1:10080`.
    pub http: String,
}

/// `POST /matches`' answer: the record, and for a match that waits how each remote seat
/// joins (the tokens are shown here only).
#[derive(ToSchema)]
pub struct CreatedMatch {
    #[schema(inline)]
    #[serde(flatten)]
    pub record: MatchRecord,
    /// One per remote seat.
    pub join: Option<Vec<JoinSeat>>,
}

/// How one remote seat joins: WebSocket intent 3 with `room`.
#[derive(ToSchema)]
pub struct JoinSeat {
    pub seat: u8,
    pub token: String,
    /// `match:<id>:<token>`.
    pub room: String,
}

/// `GET /matches`' answer, most recent first.
#[derive(ToSchema)]
pub struct MatchList {
    /// Each with `step` while it runs.
    pub matches: Vec<MatchRecord>,
}

/// A finished match's replay: the reference's replay fields plus ours.
#[derive(ToSchema)]
pub struct Replay {
    /// The initial board.
    #[schema(value_type = Value)]
    pub board: Value,
    /// One list of the four actions per step.
    #[schema(value_type = Value)]
    pub actions: Value,
    /// The env id.
    pub mode: String,
    #[schema(value_type = Value)]
    pub reward: Value,
    /// The reference's `get_json_info()` of the first state.
    #[schema(value_type = Object)]
    pub initial_state: Value,
    #[schema(value_type = Value)]
    pub agents: Value,
    #[schema(value_type = Value)]
    pub result: Value,
    #[schema(value_type = Value)]
    pub winners: Value,
    pub steps: Option<u32>,
}

/// `GET /replays/{id}/states`' answer: the replay played again.
#[derive(ToSchema)]
pub struct ReplayStates {
    pub match_id: String,
    #[schema(value_type = Value)]
    pub agents: Value,
    pub mode: String,
    #[schema(value_type = Value)]
    pub result: Value,
    #[schema(value_type = Value)]
    pub winners: Value,
    /// Every state as the viewer draws it.
    pub states: Vec<View>,
}

/// A whole board, unfogged, as the viewer draws it (see `crate::viewer::view`).
#[derive(ToSchema)]
pub struct View {
    pub step: u32,
    pub size: u8,
    /// `size * size` item ids, row by row.
    pub board: Vec<u8>,
    pub agents: Vec<ViewAgent>,
    pub bombs: Vec<ViewBomb>,
    pub flames: Vec<ViewFlame>,
    /// Radio games: the words each seat sent with its last action.
    pub radio: Option<Vec<[u8; 2]>>,
}

/// One agent of a [`View`].
#[derive(ToSchema)]
pub struct ViewAgent {
    pub seat: u8,
    pub alive: bool,
    pub row: u8,
    pub col: u8,
    pub ammo: u8,
    pub blast: u8,
    pub kick: bool,
}

/// One bomb of a [`View`].
#[derive(ToSchema)]
pub struct ViewBomb {
    pub row: u8,
    pub col: u8,
    pub life: u8,
    pub blast: u8,
    pub bomber: u8,
}

/// One flame cell of a [`View`].
#[derive(ToSchema)]
pub struct ViewFlame {
    pub row: u8,
    pub col: u8,
    pub life: u8,
}

/// `{"name": NAME}`: a key's or a ladder entrant's name.
#[derive(ToSchema)]
pub struct NameRequest {
    pub name: String,
}

/// `POST /ladder/entrants`' body.
#[derive(ToSchema)]
pub struct EntrantRequest {
    pub name: String,
    /// An HTTP entrant: the URLs of the agent servers that play its two seats (the same
    /// rights as HTTP seats); absent for a remote entrant that plays over WebSocket.
    pub http: Option<[String; 2]>,
}

/// `POST /ladder/entrants`' answer.
#[derive(ToSchema)]
#[serde(untagged)]
pub enum EntrantRegistered {
    /// A remote entrant: its token (shown this once) and its WebSocket room.
    Remote(crate::ladder::Registered),
    /// An HTTP entrant.
    Http(RegisteredHttp),
}

/// An HTTP entrant registered.
#[derive(ToSchema)]
pub struct RegisteredHttp {
    pub name: String,
    /// The agent servers of its two seats.
    pub http: [String; 2],
}

/// A key made: the only time it is shown.
#[derive(ToSchema)]
pub struct MadeKey {
    pub name: String,
    /// `pmk_...`: send it as `Authorization: Bearer KEY`.
    pub key: String,
}

/// `GET /admin/keys`' answer.
#[derive(ToSchema)]
pub struct KeyList {
    pub keys: Vec<crate::db::KeyInfo>,
}

/// A key revoked.
#[derive(ToSchema)]
pub struct Revoked {
    pub name: String,
    pub revoked: bool,
}

/// `GET /ladder`'s answer.
#[derive(ToSchema)]
pub struct Leaderboard {
    /// Best conservative score first.
    pub entrants: Vec<LadderEntrant>,
    /// Most recent first.
    pub recent: Vec<crate::db::RecentMatch>,
    /// Ladder matches recorded.
    pub matches: u64,
    /// Ladder matches running now.
    pub running: usize,
    /// Ladder matches run at once (`--ladder-concurrency`).
    pub concurrency: usize,
    /// The rating system, `weng-lin`.
    pub rating: String,
}

/// An entrant as the ladder lists it, with whether it can play now.
#[derive(ToSchema)]
pub struct LadderEntrant {
    #[schema(inline)]
    #[serde(flatten)]
    pub entrant: Entrant,
    /// A hosted agent at that version is hosted, or a remote entrant's two seats wait.
    pub active: bool,
    /// A remote entrant's two seats wait (remote entrants only).
    pub connected: Option<bool>,
}

/// `GET /ladder/entrants/{name}`'s answer.
#[derive(ToSchema)]
pub struct EntrantDetail {
    #[schema(inline)]
    #[serde(flatten)]
    pub entrant: LadderEntrant,
    /// Most recent first.
    pub history: Vec<Played>,
}

/// `POST /act`'s answer.
#[derive(ToSchema)]
pub struct ActAnswer {
    /// 0-5: Stop, Up, Down, Left, Right, Bomb.
    pub action: u8,
    /// In radio games, the two words (0-7) an agent that talks sends with its action.
    pub message: Option<[u8; 2]>,
    pub agent: String,
    /// The agent's version (a hash of a policy's file).
    pub version: String,
}

/// `POST /act/batch`'s answer.
#[derive(ToSchema)]
pub struct ActBatchAnswer {
    pub actions: Vec<u8>,
    /// In radio games, when an agent that talks answered: the words sent with each action
    /// (`null`: silence).
    pub messages: Option<Vec<Option<[u8; 2]>>>,
    pub agent: String,
    pub version: String,
}
