//! The admin routes, for the trainer: `PUT /admin/policies/<name>` with an ONNX file as
//! the body and `Authorization: Bearer <--admin-token>` checks the model (it must load and
//! play sample observations), saves it as `<name>.onnx` in the policies directory and swaps
//! it in as `ppo:<name>` without dropping a request: requests already answering finish on
//! the previous version, later ones get the new one. A refused model leaves the previous
//! version serving. Matches and agent-protocol routes already playing keep the version
//! they started with until their game ends. With replicas (PostgreSQL), the model is also
//! stored in the database, and every other replica checks it and swaps it in within
//! seconds (see [`crate::policy_sync`]); 503 if it could not be stored.
//!
//! Answers: 200 `{"agent", "version", "previous"}`; 401 without the right token, before
//! any of the body is read; 403 when the server has no admin token (or an empty one); 400
//! for a bad name; 413 for a file over `--max-policy-bytes` (at once when `Content-Length`
//! says so); 422 for a model that does not load or play. Errors are
//! `{"error": WHY, "field": NAME}` (see [`crate::http::api`]).

use crate::access::same_secret;
use crate::db::StoredPolicy;
use crate::hosted::SwapError;
use crate::http::api::{discard_body, error_response, json_bytes, read_body, ApiError};
use crate::metrics::label;
use crate::AppState;
use axum::extract::{Path, Request, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::Response;
use std::sync::Arc;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The routes of this module.
pub fn routes() -> OpenApiRouter<Arc<AppState>> {
    OpenApiRouter::new().routes(routes!(put_policy))
}

const ROUTE: &str = "/admin/policies/{name}";

#[utoipa::path(
    put,
    path = "/admin/policies/{name}",
    tag = "admin",
    operation_id = "put_policy",
    description = "Checks an ONNX policy on sample observations, saves it as `NAME.onnx` and swaps it in as `ppo:NAME` without failing a request.",
    params(("name" = String, Path, description = "The policy's name: it is hosted as `ppo:NAME`")),
    request_body(content = Vec<u8>, content_type = "application/octet-stream", description = "The ONNX file"),
    security(("admin_token" = [])),
    responses(
        (status = 200, description = "Swapped in", body = crate::hosted::Swapped),
        (status = 400, description = "A bad name", body = crate::http::api::ApiError),
        (status = 401, description = "Without the admin token", body = crate::http::api::ApiError),
        (status = 403, description = "The admin routes are off (no --admin-token)", body = crate::http::api::ApiError),
        (status = 413, description = "Over --max-policy-bytes", body = crate::http::api::ApiError),
        (status = 422, description = "The model does not load or play; the previous version keeps serving", body = crate::http::api::ApiError),
        (status = 503, description = "Replicas: it could not be stored", body = crate::http::api::ApiError),
    ),
)]
async fn put_policy(
    State(s): State<Arc<AppState>>,
    Path(name): Path<String>,
    request: Request,
) -> Response {
    s.metrics.inc("http_requests_total", label("route", ROUTE));
    match swap(&s, &name, request).await {
        Ok(body) => json_bytes(StatusCode::OK, body),
        Err(e) => error_response(&s.metrics, ROUTE, e),
    }
}

async fn swap(s: &Arc<AppState>, name: &str, request: Request) -> Result<Vec<u8>, ApiError> {
    // The token is checked before any of the body is read: a client without it is
    // answered at once, and what it goes on sending is dropped, never held.
    if let Err(refused) = authorize(s.config.admin_token(), request.headers()) {
        discard_body(request, s.config.max_policy_bytes);
        return Err(refused);
    }
    let bytes = read_body(
        request,
        s.config.max_policy_bytes,
        s.config.body_read_timeout(),
    )
    .await?;
    let (state, name) = (s.clone(), name.to_string());
    let kept = s.db.replicated().then(|| (name.clone(), bytes.to_vec()));
    // Loading and checking a model takes tens of milliseconds: off the async workers.
    let swapped = tokio::task::spawn_blocking(move || {
        state
            .agents
            .swap_policy(&state.config.policies, &name, &bytes)
    })
    .await
    .map_err(|e| ApiError::internal(e.to_string()))?
    .map_err(|e| match e {
        SwapError::BadName(_) => ApiError::bad(e.to_string()).at("name"),
        SwapError::BadModel(_) => ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, e.to_string()),
        SwapError::Io(_) => ApiError::internal(e.to_string()),
    })?;
    if let Some((name, onnx)) = kept {
        // For the other replicas, which check it again before their swap.
        let stored = StoredPolicy {
            name,
            version: swapped.version.clone(),
            onnx,
        };
        s.db.put_policy(stored).await.map_err(|e| {
            ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                format!("swapped in on this replica, but not stored for the others (upload it again): {e:#}"),
            )
        })?;
    }
    s.metrics
        .inc("policy_swaps_total", label("agent", &swapped.agent));
    Ok(serde_json::to_vec(&swapped).expect("a swap serializes"))
}

/// Checks the bearer token against the server's admin token: 403 when there is none
/// (the admin routes are off), 401 when the request does not carry it.
pub fn authorize(token: Option<&str>, headers: &HeaderMap) -> Result<(), ApiError> {
    let Some(want) = token else {
        return Err(ApiError::new(
            StatusCode::FORBIDDEN,
            "the admin routes are off: start the server with a non-empty --admin-token (POMMER_ADMIN_TOKEN)",
        ));
    };
    let given = headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .unwrap_or("");
    if same_secret(given, want) {
        Ok(())
    } else {
        Err(ApiError::new(
            StatusCode::UNAUTHORIZED,
            "Authorization: expected 'Bearer <the server's admin token>'",
        ))
    }
}
