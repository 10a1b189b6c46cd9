//! `GET /agents`, `GET /healthz`, `GET /metrics`.
//!
//! `/healthz` answers `{"status": "ok"}`, or `{"status": "degraded", "reasons": [...]}`
//! while something keeps failing (match results the database refuses, kept and retried:
//! see [`crate::arena`]). Both are 200: the server still serves, and a load balancer or
//! monitor chooses what a degraded server means to it by reading the body.

use crate::AppState;
use axum::extract::State;
use axum::Json;
use std::sync::Arc;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The routes of this module.
pub fn routes() -> OpenApiRouter<Arc<AppState>> {
    OpenApiRouter::new()
        .routes(routes!(agents))
        .routes(routes!(healthz))
        .routes(routes!(metrics))
}

#[utoipa::path(
    get,
    path = "/agents",
    tag = "meta",
    operation_id = "list_agents",
    responses((status = 200, description = "The hosted agents with their versions", body = crate::http::openapi::AgentList)),
)]
async fn agents(State(s): State<Arc<AppState>>) -> Json<serde_json::Value> {
    Json(serde_json::json!({ "agents": s.agents.list() }))
}

#[utoipa::path(
    get,
    path = "/healthz",
    tag = "meta",
    operation_id = "health",
    responses((status = 200, description = "`ok`, or `degraded` with the reasons", body = crate::http::openapi::Health)),
)]
async fn healthz(State(s): State<Arc<AppState>>) -> Json<serde_json::Value> {
    let reasons: Vec<String> = s.arena.fault().into_iter().collect();
    if reasons.is_empty() {
        Json(serde_json::json!({ "status": "ok" }))
    } else {
        Json(serde_json::json!({ "status": "degraded", "reasons": reasons }))
    }
}

#[utoipa::path(
    get,
    path = "/metrics",
    tag = "meta",
    operation_id = "metrics",
    responses((status = 200, description = "Prometheus text format", content_type = "text/plain", body = String)),
)]
async fn metrics(
    State(s): State<Arc<AppState>>,
) -> ([(axum::http::HeaderName, &'static str); 1], String) {
    (
        [(
            axum::http::header::CONTENT_TYPE,
            "text/plain; version=0.0.4",
        )],
        s.metrics.render(),
    )
}
