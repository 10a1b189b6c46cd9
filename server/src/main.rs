//! `server`: start the Pommerman server (see `server --help`).

use clap::Parser;
use server::access::keys::{Keys, Origin};
use server::config::{Command, KeysCommand};
use server::db::{Db, Location};
use server::ServerConfig;

#[tokio::main]
async fn main() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .init();
    let config = ServerConfig::parse();
    if let Some(command) = &config.command {
        let done = match command {
            Command::Keys { action } => keys(&config, action).await,
            Command::Backup { path } => backup(&config, path).await,
            Command::CheckLadder => check_ladder(&config).await,
        };
        if let Err(e) = done {
            eprintln!("error: {e:#}");
            std::process::exit(2);
        }
        return;
    }
    let grace = std::time::Duration::from_secs(config.drain_grace_s);
    trim_after_closes();
    match server::app::start(config).await {
        Ok(running) => {
            let (http, ws) = if running.listen.is_tls() {
                ("https", "wss")
            } else {
                ("http", "ws")
            };
            let addr = running.addr;
            println!("listening on {http}://{addr} (WebSocket {ws}://{addr}/)");
            for (agent, addr) in &running.agent_addrs {
                println!("agent {agent} on {http}://{addr}/ (reference HTTP agent protocol)");
            }
            stop_signal().await;
            tracing::info!(grace_s = grace.as_secs(), "stopping: draining");
            let report = running.drain(grace).await;
            tracing::info!(
                finished = report.finished,
                aborted = report.aborted,
                took_ms = report.took.as_millis() as u64,
                "drained"
            );
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::exit(2);
        }
    }
}

/// `server backup PATH`: a consistent copy of the SQLite database, while the server may run.
async fn backup(config: &ServerConfig, to: &std::path::Path) -> anyhow::Result<()> {
    let at = config.location();
    if let Location::Sqlite(from) = &at {
        if !from.exists() {
            anyhow::bail!("no database at {}", from.display());
        }
    }
    let db = Db::open_beside_server(&at).await?;
    let done = db.backup(to).await;
    db.close().await?;
    done?;
    println!("{} written from {at}", to.display());
    Ok(())
}

/// `server check-ladder`: the ladder's consistency check, printed.
async fn check_ladder(config: &ServerConfig) -> anyhow::Result<()> {
    match server::ladder::check::check_database(&config.location()).await {
        Ok(c) => {
            println!(
                "consistent: {} entrants, {} ladder matches",
                c.entrants, c.matches
            );
            Ok(())
        }
        Err(e) => {
            eprintln!("inconsistent: {e}");
            std::process::exit(1);
        }
    }
}

/// `server keys ...`: works on the database directly, so it needs no running server (and
/// no admin token) and may run beside one.
async fn keys(config: &ServerConfig, action: &KeysCommand) -> anyhow::Result<()> {
    let keys = Keys::new(Db::open_beside_server(&config.location()).await?);
    match action {
        KeysCommand::Create { name } => {
            let key = keys.create(name, Origin::Cli).await?;
            eprintln!("key '{name}' made; it is shown only now:");
            println!("{key}");
        }
        KeysCommand::List => {
            for k in keys.list().await? {
                let state = match k.revoked_at_ms {
                    Some(ms) => format!("revoked at {ms}"),
                    None => "active".to_string(),
                };
                let rights = match k.permissions.join(",") {
                    none if none.is_empty() => "-".to_string(),
                    some => some,
                };
                println!(
                    "{}\t{}\t{}\t{rights}\t{state}",
                    k.name, k.origin, k.created_at_ms
                );
            }
        }
        KeysCommand::Revoke { name } => {
            keys.revoke(name).await?;
            println!("key '{name}' revoked");
        }
        KeysCommand::Permit { name, permissions } => {
            let set = keys.set_permissions(name, permissions).await?;
            println!("key '{name}' may: {}", set.join(", "));
        }
    }
    keys.close().await
}

/// WebSocket connections closed since the last trim that make [`trim_after_closes`] trim.
#[cfg(target_env = "gnu")]
const TRIM_AFTER_CLOSES: u64 = 256;

/// Gives the memory of closed connections back to the system, every few seconds after
/// [`TRIM_AFTER_CLOSES`] of them closed. glibc's malloc keeps what they freed: 10,000 idle
/// WebSockets took RSS from 15 to 103 MB, and 3 s or 15 s after they closed it was still
/// 100 MB; `malloc_trim(0)` brought it to 16 MB. (mimalloc kept 92 MB 15 s after, jemalloc
/// 75 MB, 20 MB only with its background thread on: no reason to change allocators.)
/// Measured with `tests/examples/ws_idle.rs`.
fn trim_after_closes() {
    #[cfg(target_env = "gnu")]
    std::thread::spawn(|| {
        let mut trimmed_at = 0;
        loop {
            std::thread::sleep(std::time::Duration::from_secs(5));
            let closed = server::ws::closed_total();
            if closed - trimmed_at >= TRIM_AFTER_CLOSES {
                trimmed_at = closed;
                // SAFETY: malloc_trim only returns free pages of malloc's heaps to the
                // system; it is safe to call from any thread at any time.
                unsafe { libc::malloc_trim(0) };
            }
        }
    });
}

/// Resolves on SIGTERM (what service managers and `docker stop` send) or Ctrl-C.
async fn stop_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = term.recv() => {}
                    _ = tokio::signal::ctrl_c() => {}
                }
                return;
            }
            Err(e) => tracing::warn!("cannot listen for SIGTERM: {e}"),
        }
    }
    let _ = tokio::signal::ctrl_c().await;
}
