//! Retention: the rows of expired matches (made with `POST /matches`, never filled, never
//! played) are deleted once older than `--retain-days`, at start and then hourly, so that
//! abandoned requests do not pile up. Finished and aborted matches, and every row that a
//! replay or a ladder result refers to, are never deleted (see [`Db::purge_expired`]).

use crate::db::{self, Db};
use crate::error_throttled;
use crate::faults::{LogThrottle, LOG_INTERVAL};
use std::time::Duration;

/// How often the purge runs.
pub const PURGE_EVERY: Duration = Duration::from_secs(3600);

/// Deletes the expired matches created more than `retain_days` days ago; how many.
pub async fn purge(db: &Db, retain_days: u64) -> anyhow::Result<usize> {
    let retain_ms = i64::try_from(retain_days.saturating_mul(86_400_000)).unwrap_or(i64::MAX);
    db.purge_expired(db::now_ms().saturating_sub(retain_ms))
        .await
}

/// Purges now and then every [`PURGE_EVERY`], for as long as the server runs.
pub async fn run(db: Db, retain_days: u64) {
    static FAILED: LogThrottle = LogThrottle::new(LOG_INTERVAL);
    let mut every = tokio::time::interval(PURGE_EVERY);
    loop {
        every.tick().await;
        match purge(&db, retain_days).await {
            Ok(0) => {}
            Ok(n) => tracing::info!(retain_days, "deleted {n} expired matches"),
            Err(e) => error_throttled!(FAILED, "purging expired matches: {e:#}"),
        }
    }
}
