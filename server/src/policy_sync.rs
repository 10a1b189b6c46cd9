//! Policies on every replica: a checkpoint uploaded to one replica (`PUT
//! /admin/policies/NAME`) is stored in the shared database with its version
//! ([`crate::db::Db::put_policy`], which notifies the others), and each replica's follower
//! ([`run`]) loads the versions it does not host yet, checking each model before the swap
//! exactly as an upload is checked. A model that fails the check is logged and left out
//! (the previous version keeps serving). With SQLite there is one process: nothing to do.

use crate::db::Db;
use crate::error_throttled;
use crate::faults::{LogThrottle, LOG_INTERVAL};
use crate::hosted::{AgentHost, POLICY_PREFIX};
use std::collections::HashSet;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

/// How often the follower looks without a notification (a lost `NOTIFY`, a reconnect).
pub const POLL: Duration = Duration::from_secs(5);

/// Follows the stored policies for as long as the server runs.
pub async fn run(db: Db, agents: Arc<AgentHost>, dir: PathBuf) {
    static FAILED: LogThrottle = LogThrottle::new(LOG_INTERVAL);
    if !db.replicated() {
        return;
    }
    let mut changes = match db.policy_changes().await {
        Ok(c) => c,
        Err(e) => {
            error_throttled!(
                FAILED,
                "policy notifications: {e:#}; polling every {POLL:?}"
            );
            None
        }
    };
    // Versions that failed the check here, not tried again until another is stored.
    let mut refused: HashSet<(String, String)> = HashSet::new();
    loop {
        if let Err(e) = follow(&db, &agents, &dir, &mut refused).await {
            error_throttled!(FAILED, "following the stored policies: {e:#}");
        }
        match changes.as_mut() {
            Some(rx) => {
                if let Ok(None) = tokio::time::timeout(POLL, rx.recv()).await {
                    changes = None;
                }
            }
            None => tokio::time::sleep(POLL).await,
        }
    }
}

/// Loads every stored policy whose version this replica does not host.
async fn follow(
    db: &Db,
    agents: &Arc<AgentHost>,
    dir: &std::path::Path,
    refused: &mut HashSet<(String, String)>,
) -> anyhow::Result<()> {
    for (name, version) in db.policy_versions().await? {
        let agent = format!("{POLICY_PREFIX}{name}");
        if agents.version(&agent).as_deref() == Some(version.as_str())
            || refused.contains(&(name.clone(), version.clone()))
        {
            continue;
        }
        let Some(stored) = db.policy(&name).await? else {
            continue;
        };
        let (agents, dir) = (agents.clone(), dir.to_path_buf());
        let swapped = tokio::task::spawn_blocking(move || {
            agents.swap_policy(&dir, &stored.name, &stored.onnx)
        })
        .await?;
        match swapped {
            Ok(s) if s.version == version => {
                tracing::info!(%agent, %version, "policy from another replica swapped in");
            }
            Ok(s) => {
                // Stored again meanwhile: the next look loads the newer one.
                tracing::info!(%agent, version = %s.version, "policy swapped in");
            }
            Err(e) => {
                tracing::error!(%agent, %version, "a stored policy failed the check: {e}");
                refused.insert((name, version));
            }
        }
    }
    Ok(())
}
