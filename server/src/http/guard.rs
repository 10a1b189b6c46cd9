//! What every request of a port passes through around its route: browsers' CORS answers
//! for the `--allowed-origin`s, the refusal of requests that change anything from other
//! origins, the naming of its client and the count of its rate
//! ([`crate::http::identify`]), and errors that axum's extractors answer in plain text (a path that is not
//! UTF-8, a bad query, a failed WebSocket upgrade) answered in the shape of every route's.

use crate::http::api::{error_response, is_json, ApiError};
use crate::AppState;
use axum::extract::{MatchedPath, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, Method, StatusCode};
use axum::middleware::{self, Next};
use axum::response::Response;
use axum::Router;
use std::sync::Arc;
use tower_http::cors::{AllowOrigin, CorsLayer};

/// The metrics label of requests that no route takes (their paths are not labels: there
/// are as many as clients make up).
pub const UNROUTED: &str = "unrouted";

/// Most bytes of a plain-text error kept as the JSON error's message.
const MAX_PLAIN_ERROR: usize = 4096;

/// `router` behind this module's layers; its routes and fallbacks already in.
pub fn layered(router: Router<Arc<AppState>>, state: &Arc<AppState>) -> Router<Arc<AppState>> {
    router
        .layer(middleware::from_fn_with_state(
            state.clone(),
            super::identify::identify,
        ))
        .layer(middleware::from_fn_with_state(state.clone(), json_errors))
        .layer(middleware::from_fn_with_state(state.clone(), same_origin))
        .layer(cors(&state.config.allowed_origins))
}

/// CORS answers for pages of `origins`: they may call every route (other origins get no
/// CORS headers, so browsers keep the answers from their pages).
fn cors(origins: &[String]) -> CorsLayer {
    let origins = origins
        .iter()
        .filter_map(|o| HeaderValue::from_str(o).ok())
        .collect::<Vec<_>>();
    CorsLayer::new()
        .allow_origin(AllowOrigin::list(origins))
        .allow_methods([Method::GET, Method::POST, Method::PUT, Method::DELETE])
        .allow_headers([header::CONTENT_TYPE, header::AUTHORIZATION, header::ACCEPT])
}

/// The metrics label of a request's route.
fn route_of(request: &Request) -> Option<MatchedPath> {
    request.extensions().get::<MatchedPath>().cloned()
}

fn label(route: &Option<MatchedPath>) -> &str {
    route.as_ref().map_or(UNROUTED, |m| m.as_str())
}

/// Refuses (403) a request that may change something (any method but GET, HEAD and
/// OPTIONS, and a WebSocket upgrade) from a web page of another origin than the server's own or an allowed one: a
/// page of any site a user visits could otherwise create matches on, or play through, a
/// server on their machine. Clients that are not browsers send no `Origin` and pass.
async fn same_origin(State(s): State<Arc<AppState>>, request: Request, next: Next) -> Response {
    // A WebSocket upgrade is a GET, but it plays: a page of another site must not open a
    // socket to a server on its visitor's machine (browsers send `Origin` with it).
    let safe = matches!(
        *request.method(),
        Method::GET | Method::HEAD | Method::OPTIONS
    ) && !request.headers().contains_key(header::UPGRADE);
    match request.headers().get(header::ORIGIN) {
        Some(origin) if !safe && !origin_allowed(&s, origin, request.headers()) => {
            let e = ApiError::new(
                StatusCode::FORBIDDEN,
                format!(
                    "Origin '{}': requests that change anything are taken only from the \
                     server's own origin or an --allowed-origin",
                    String::from_utf8_lossy(origin.as_bytes())
                ),
            );
            error_response(&s.metrics, label(&route_of(&request)), e)
        }
        _ => next.run(request).await,
    }
}

/// Whether `origin` is the server's own (its host is the request's `Host`, whichever
/// scheme a proxy in front serves) or one of `--allowed-origin`.
fn origin_allowed(s: &AppState, origin: &HeaderValue, headers: &HeaderMap) -> bool {
    let Ok(origin) = origin.to_str() else {
        return false;
    };
    let own = origin
        .strip_prefix("http://")
        .or_else(|| origin.strip_prefix("https://"))
        .zip(headers.get(header::HOST).and_then(|h| h.to_str().ok()))
        .is_some_and(|(host, want)| host.eq_ignore_ascii_case(want));
    own || s
        .config
        .allowed_origins
        .iter()
        .any(|o| o.eq_ignore_ascii_case(origin))
}

/// Answers an error that is not JSON (axum's extractors answer theirs in plain text) as
/// `{"error": TEXT}` with its status, counted as every route's errors are.
async fn json_errors(State(s): State<Arc<AppState>>, request: Request, next: Next) -> Response {
    let route = route_of(&request);
    let response = next.run(request).await;
    let status = response.status();
    let json = response
        .headers()
        .get(header::CONTENT_TYPE)
        .is_some_and(is_json);
    if !(status.is_client_error() || status.is_server_error()) || json {
        return response;
    }
    let text = axum::body::to_bytes(response.into_body(), MAX_PLAIN_ERROR)
        .await
        .unwrap_or_default();
    let text = String::from_utf8_lossy(&text);
    let message = match text.trim() {
        "" => status.canonical_reason().unwrap_or("error").to_string(),
        t => t.to_string(),
    };
    error_response(&s.metrics, label(&route), ApiError::new(status, message))
}
