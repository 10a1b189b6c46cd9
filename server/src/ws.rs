//! (to be written) The reference's WebSocket match protocol.

use crate::AppState;
use axum::Router;
use std::sync::Arc;

/// The WebSocket endpoint at `/`.
pub fn routes() -> Router<Arc<AppState>> {
    Router::new()
}
