//! The HTTP routes, one module per group.

pub mod act;
pub mod admin;
pub mod agent_protocol;
pub mod ladder;
pub mod matches;
pub mod meta;

use crate::AppState;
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
