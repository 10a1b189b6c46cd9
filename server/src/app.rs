//! The state every handler shares, and the server's start: listeners, router, extra
//! agent ports.

use crate::config::ServerConfig;
use crate::{arena, db, hosted, http, ladder, metrics, viewer, ws};
use axum::Router;
use std::net::SocketAddr;
use std::sync::Arc;
use tokio::task::JoinHandle;

/// What the handlers share.
pub struct AppState {
    pub config: ServerConfig,
    pub agents: hosted::AgentHost,
    pub db: db::Db,
    pub arena: arena::Arena,
    pub ladder: ladder::Ladder,
    pub metrics: metrics::Metrics,
}

/// A started server: where it listens and the tasks serving it.
pub struct Running {
    pub addr: SocketAddr,
    /// The extra agent-protocol ports, as (port asked for, address bound).
    pub agent_addrs: Vec<(String, SocketAddr)>,
    pub state: Arc<AppState>,
    tasks: Vec<JoinHandle<()>>,
}

impl Running {
    /// Stops serving (the tasks are aborted).
    pub fn shutdown(self) {
        for t in self.tasks {
            t.abort();
        }
    }
}

/// The main router: every HTTP route and the WebSocket endpoint at `/`.
pub fn router(state: Arc<AppState>) -> Router {
    Router::new()
        .merge(http::routes())
        .merge(ws::routes())
        .merge(viewer::routes())
        .with_state(state)
}

/// Opens the database, loads the agents and starts serving; returns once listening.
pub async fn start(config: ServerConfig) -> anyhow::Result<Running> {
    std::fs::create_dir_all(&config.data_dir)?;
    let db = db::Db::open(&config.data_dir.join("pommer.db"))?;
    let agents = hosted::AgentHost::new(&config)?;
    let arena = arena::Arena::new(&config);
    let ladder = ladder::Ladder::load(&config, &db).await?;
    let state = Arc::new(AppState {
        config: config.clone(),
        agents,
        db,
        arena,
        ladder,
        metrics: metrics::Metrics::default(),
    });

    let listener = tokio::net::TcpListener::bind(config.bind).await?;
    let addr = listener.local_addr()?;
    let mut tasks = Vec::new();
    let app = router(state.clone());
    // TCP_NODELAY: small WebSocket frames (one per step) must not wait for ACKs (Nagle).
    let listener = axum::serve::ListenerExt::tap_io(listener, |tcp| {
        let _ = tcp.set_nodelay(true);
    });
    tasks.push(tokio::spawn(async move {
        if let Err(e) = axum::serve(listener, app).await {
            tracing::error!("server stopped: {e}");
        }
    }));
    let mut agent_addrs = Vec::new();
    for (port, agent) in &config.agent_ports {
        state.agents.check(agent).map_err(anyhow::Error::msg)?;
        let listener = tokio::net::TcpListener::bind((config.bind.ip(), *port)).await?;
        agent_addrs.push((agent.clone(), listener.local_addr()?));
        let app = http::agent_protocol::root_routes(agent.clone()).with_state(state.clone());
        tasks.push(tokio::spawn(async move {
            if let Err(e) = axum::serve(listener, app).await {
                tracing::error!("agent port stopped: {e}");
            }
        }));
    }
    if config.ladder_concurrency > 0 {
        tasks.push(tokio::spawn(ladder::run(state.clone())));
    }
    tracing::info!(%addr, "serving");
    Ok(Running {
        addr,
        agent_addrs,
        state,
        tasks,
    })
}
