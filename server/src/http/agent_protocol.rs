//! (to be written)

use crate::AppState;
use axum::Router;
use std::sync::Arc;

/// The routes of this module.
pub fn routes() -> Router<Arc<AppState>> {
    Router::new()
}

/// The agent protocol for one agent at the root path of an extra port.
pub fn root_routes(_agent: String) -> Router<Arc<AppState>> {
    Router::new()
}
