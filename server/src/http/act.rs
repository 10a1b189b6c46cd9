//! (to be written)

use crate::AppState;
use axum::Router;
use std::sync::Arc;

/// The routes of this module.
pub fn routes() -> Router<Arc<AppState>> {
    Router::new()
}
