//! The HTTP routes, one module per group, and [`api`], what they share: every route
//! answers errors as `{"error": WHY, "field": NAME}`, unknown paths (404) and wrong methods
//! (405) too.

pub mod act;
pub mod admin;
pub mod agent_protocol;
pub mod api;
pub mod ladder;
pub mod matches;
pub mod meta;

use crate::AppState;
use api::{error_response, ApiError};
use axum::extract::State;
use axum::http::{Method, StatusCode, Uri};
use axum::response::Response;
use axum::Router;
use std::sync::Arc;

/// Every HTTP route of the main port.
pub fn routes() -> Router<Arc<AppState>> {
    Router::new()
        .merge(meta::routes())
        .merge(act::routes())
        .merge(agent_protocol::routes())
        .merge(matches::routes())
        .merge(admin::routes())
        .merge(ladder::routes())
}

/// `router` with unknown paths and wrong methods answered in the shape of every route's
/// errors; added last, once every route is in.
pub fn with_fallbacks(router: Router<Arc<AppState>>) -> Router<Arc<AppState>> {
    router
        .fallback(no_route)
        .method_not_allowed_fallback(wrong_method)
}

/// The metrics label of requests that no route takes (their paths are not labels: there
/// are as many as clients make up).
const UNROUTED: &str = "unrouted";

async fn no_route(State(s): State<Arc<AppState>>, method: Method, uri: Uri) -> Response {
    let e = ApiError::new(
        StatusCode::NOT_FOUND,
        format!("no route for {method} {}", uri.path()),
    );
    error_response(&s.metrics, UNROUTED, e)
}

async fn wrong_method(State(s): State<Arc<AppState>>, method: Method, uri: Uri) -> Response {
    let e = ApiError::new(
        StatusCode::METHOD_NOT_ALLOWED,
        format!("{} does not take {method}", uri.path()),
    );
    error_response(&s.metrics, UNROUTED, e)
}
