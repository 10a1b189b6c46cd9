//! The HTTP routes, one module per group, [`api`], what they share, and [`guard`], what
//! every request passes through: every route answers errors as
//! `{"error": WHY, "field": NAME}`, unknown paths (404), wrong methods (405) and requests
//! that axum's extractors refuse too.

pub mod act;
pub mod admin;
pub mod agent_protocol;
pub mod api;
pub mod guard;
pub mod identify;
pub mod keys;
pub mod ladder;
pub mod matches;
pub mod meta;
pub mod openapi;

use crate::AppState;
use api::{error_response, ApiError};
use axum::extract::State;
use axum::http::{Method, StatusCode, Uri};
use axum::response::Response;
use axum::Router;
use guard::UNROUTED;
use std::sync::Arc;
use utoipa_axum::router::OpenApiRouter;

/// Every HTTP route of the main port, each documented ([`openapi`]).
pub fn routes() -> OpenApiRouter<Arc<AppState>> {
    OpenApiRouter::new()
        .merge(meta::routes())
        .merge(act::routes())
        .merge(agent_protocol::routes())
        .merge(matches::routes())
        .merge(admin::routes())
        .merge(keys::routes())
        .merge(ladder::routes())
        .merge(openapi::routes())
}

/// The service of a port serving `routes`: unknown paths and wrong methods answered in the
/// shape of every route's errors, behind [`guard`]'s layers; made last, once every route is
/// in.
pub fn serve(routes: Router<Arc<AppState>>, state: Arc<AppState>) -> Router {
    let routes = routes
        .fallback(no_route)
        .method_not_allowed_fallback(wrong_method);
    guard::layered(routes, &state).with_state(state)
}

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
