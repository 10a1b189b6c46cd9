//! `GET /agents`, `GET /healthz`, `GET /metrics`.
//!
//! `/healthz` answers `{"status": "ok"}`, or `{"status": "degraded", "reasons": [...]}`
//! while something keeps failing (match results the database refuses, kept and retried:
//! see [`crate::arena`]). Both are 200: the server still serves, and a load balancer or
//! monitor chooses what a degraded server means to it by reading the body.

use crate::AppState;
use axum::extract::State;
use axum::routing::get;
use axum::{Json, Router};
use std::sync::Arc;

/// The routes of this module.
pub fn routes() -> Router<Arc<AppState>> {
    Router::new()
        .route("/agents", get(agents))
        .route("/healthz", get(healthz))
        .route("/metrics", get(metrics))
}

async fn agents(State(s): State<Arc<AppState>>) -> Json<serde_json::Value> {
    Json(serde_json::json!({ "agents": s.agents.list() }))
}

async fn healthz(State(s): State<Arc<AppState>>) -> Json<serde_json::Value> {
    let reasons: Vec<String> = s.arena.fault().into_iter().collect();
    if reasons.is_empty() {
        Json(serde_json::json!({ "status": "ok" }))
    } else {
        Json(serde_json::json!({ "status": "degraded", "reasons": reasons }))
    }
}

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
