//! The state every handler shares, and the server's start: the subsystems made from the
//! flags (each given what it uses), listeners, router, extra agent ports, and the
//! [`arena::Listener`] that tells the lobby and the ladder what happens to matches.

use crate::config::ServerConfig;
use crate::db::{Db, Finished};
use crate::ws::lobby::{self, Lobby};
use crate::{arena, hosted, http, ladder, metrics, viewer, ws};
use arena::{Arena, MatchSpec};
use axum::Router;
use ladder::Ladder;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::task::JoinHandle;

/// What the handlers share.
pub struct AppState {
    pub config: ServerConfig,
    pub agents: Arc<hosted::AgentHost>,
    pub db: Db,
    pub arena: Arc<Arena>,
    /// Players waiting in rooms, and matches waiting for remote players.
    pub lobby: Arc<Lobby>,
    pub ladder: Arc<Ladder>,
    pub metrics: Arc<metrics::Metrics>,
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
    let routes = Router::new()
        .merge(http::routes())
        .merge(ws::routes())
        .merge(viewer::routes());
    http::serve(routes, state)
}

/// What the arena's matches tell the rest of the server: the lobby seats the matches that
/// wait for remote players; the ladder stores its matches' rating changes with their
/// results and hears when they end.
struct ArenaListener {
    lobby: Arc<Lobby>,
    ladder: Arc<Ladder>,
}

impl arena::Listener for ArenaListener {
    fn waiting(&self, spec: MatchSpec) {
        self.lobby.add_pending(spec);
    }

    fn storing(
        &self,
        tx: &rusqlite::Transaction<'_>,
        spec: &MatchSpec,
        finished: &Finished,
    ) -> rusqlite::Result<()> {
        self.ladder.store_result(tx, &spec.id, finished)
    }

    fn ended(&self, spec: &MatchSpec) {
        self.ladder.match_ended(&spec.id);
    }
}

/// The subsystems of `config`, each made with what it uses: the database, the agents, the
/// lobby, the ladder, and the arena that tells the lobby and the ladder of its matches.
async fn subsystems(config: ServerConfig) -> anyhow::Result<AppState> {
    std::fs::create_dir_all(&config.data_dir)?;
    let db = Db::open(&config.data_dir.join("pommer.db"))?;
    let metrics = Arc::new(metrics::Metrics::default());
    let agents = Arc::new(hosted::AgentHost::new(&hosted::Settings {
        policies: config.policies.clone(),
        session_idle: Duration::from_secs(config.session_idle_s),
        batch_window: Duration::from_micros(config.batch_window_us),
        max_batch: config.max_batch,
    })?);
    let deadline = Duration::from_millis(config.deadline_ms);
    let lobby_limits = lobby::Limits {
        max_players: config.max_players,
        deadline,
        join_timeout: Duration::from_secs(config.join_timeout_s),
    };
    let lobby = Arc::new(Lobby::new(lobby_limits, db.clone()));
    let ladder_settings = ladder::Settings {
        concurrency: config.ladder_concurrency,
        pace: Duration::from_millis(config.ladder_step_ms),
        agents: config.ladder_agents.clone(),
        deadline,
    };
    let ladder = Arc::new(Ladder::load(ladder_settings, &db).await?);
    let listener = Arc::new(ArenaListener {
        lobby: lobby.clone(),
        ladder: ladder.clone(),
    });
    let arena = Arc::new(Arena::new(
        config.max_matches,
        arena::Handles {
            agents: agents.clone(),
            db: db.clone(),
            metrics: metrics.clone(),
            listener,
        },
    ));
    Ok(AppState {
        config,
        agents,
        db,
        arena,
        lobby,
        ladder,
        metrics,
    })
}

/// Opens the database, loads the agents and starts serving; returns once listening.
pub async fn start(config: ServerConfig) -> anyhow::Result<Running> {
    let state = Arc::new(subsystems(config.clone()).await?);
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
        let routes = http::agent_protocol::root_routes(agent.clone());
        let app = http::serve(routes, state.clone());
        tasks.push(tokio::spawn(async move {
            if let Err(e) = axum::serve(listener, app).await {
                tracing::error!("agent port stopped: {e}");
            }
        }));
    }
    if config.ladder_concurrency > 0 {
        let scheduler = ladder::Scheduler {
            ladder: state.ladder.clone(),
            arena: state.arena.clone(),
            lobby: state.lobby.clone(),
            agents: state.agents.clone(),
            db: state.db.clone(),
        };
        tasks.push(tokio::spawn(scheduler.run()));
    }
    if config.admin_token().is_none() {
        tracing::info!(
            "admin routes are off: no --admin-token (POMMER_ADMIN_TOKEN), or an empty one"
        );
    }
    tracing::info!(%addr, "serving");
    Ok(Running {
        addr,
        agent_addrs,
        state,
        tasks,
    })
}
