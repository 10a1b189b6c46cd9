//! The state every handler shares, and the server's start: the subsystems made from the
//! flags (each given what it uses), listeners, router, extra agent ports, and the
//! [`arena::Listener`] that tells the lobby and the ladder what happens to matches.

use crate::config::ServerConfig;
use crate::db::{Db, Finished, Rated};
use crate::ws::lobby::{self, Lobby};
use crate::{
    access, arena, hosted, http, http_seat, ladder, listen, metrics, retention, viewer, ws,
};
use arena::{Arena, MatchSpec};
use axum::Router;
use ladder::Ladder;
use std::net::SocketAddr;
use std::sync::{Arc, OnceLock};
use std::time::Duration;
use tokio::task::JoinHandle;
use utoipa_axum::router::OpenApiRouter;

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
    /// The API keys.
    pub keys: Arc<access::keys::Keys>,
    /// Every client's rate and holdings.
    pub quotas: Arc<access::quota::Quotas>,
    /// Where HTTP seats may go, and who may name them.
    pub http_seats: Arc<http_seat::HttpSeats>,
}

/// A started server: where it listens and the tasks serving it.
pub struct Running {
    pub addr: SocketAddr,
    /// The extra agent-protocol ports, as (port asked for, address bound).
    pub agent_addrs: Vec<(String, SocketAddr)>,
    pub state: Arc<AppState>,
    /// The listening sockets and their connections.
    pub listen: listen::Listen,
    tasks: Vec<JoinHandle<()>>,
}

/// What [`Running::drain`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DrainReport {
    /// Matches that were running and finished within the grace.
    pub finished: usize,
    /// Matches still running after the grace, recorded `aborted`.
    pub aborted: usize,
    /// How long the drain took.
    pub took: Duration,
}

impl Running {
    /// Stops serving (the listeners close, HTTP connections close as they go idle, the
    /// tasks are aborted).
    pub fn shutdown(self) {
        self.listen.signal_stop();
        for t in self.tasks {
            t.abort();
        }
    }

    /// Stops as on SIGTERM: no new match starts and the listeners close (new connections
    /// are refused) at once; HTTP requests in flight finish; running matches may finish
    /// for `grace`, then those still running are recorded `aborted` (their players told);
    /// then the background tasks stop and the database is closed.
    pub async fn drain(self, grace: Duration) -> DrainReport {
        let started = std::time::Instant::now();
        let arena = self.state.arena.clone();
        let (drained, idle) = tokio::join!(arena.drain(grace), self.listen.stop(grace));
        if !idle {
            tracing::warn!("drain: HTTP connections still busy after the grace");
        }
        for t in self.tasks {
            t.abort();
        }
        // Results kept while the database refused them get a last try (the arena logs
        // those it loses).
        self.state.arena.write_unwritten_now().await;
        if let Err(e) = self.state.db.close().await {
            tracing::error!("drain: closing the database: {e:#}");
        }
        DrainReport {
            finished: drained.finished,
            aborted: drained.aborted,
            took: started.elapsed(),
        }
    }
}

/// Every route of the main port: the HTTP routes, the WebSocket endpoint at `/` and the
/// viewer, each registered with its annotation, so that this is also the document
/// [`openapi_json`] writes.
pub fn routes() -> OpenApiRouter<Arc<AppState>> {
    OpenApiRouter::new()
        .merge(http::routes())
        .merge(ws::routes())
        .merge(viewer::routes())
}

/// The main router: [`routes`] behind the layers of every port.
pub fn router(state: Arc<AppState>) -> Router {
    let (routes, _document) = routes().split_for_parts();
    let routes = routes.layer(axum::Extension(http::openapi::DocumentJson(openapi_json())));
    http::serve(routes, state)
}

/// The main port's OpenAPI 3.1 document ([`routes`]' annotations, finished by
/// [`http::openapi::finish`]) as `GET /openapi.json` answers it, made once.
pub fn openapi_json() -> &'static str {
    static JSON: OnceLock<String> = OnceLock::new();
    JSON.get_or_init(|| {
        http::openapi::finish(routes().into_openapi())
            .to_pretty_json()
            .expect("the document serializes")
    })
}

/// What the arena's matches tell the rest of the server: the lobby seats the matches that
/// wait for remote players; the ladder stores its matches' rating changes with their
/// results and hears when they end.
struct ArenaListener {
    lobby: Arc<Lobby>,
    ladder: Arc<Ladder>,
}

impl arena::Listener for ArenaListener {
    fn waiting(&self, waiting: arena::Waiting) {
        self.lobby.add_pending(waiting);
    }

    fn rated(&self, spec: &MatchSpec, finished: &Finished) -> Option<Rated> {
        self.ladder.rated(&spec.id, finished)
    }

    fn ended(&self, spec: &MatchSpec) {
        self.ladder.match_ended(&spec.id);
    }
}

/// The subsystems of `config`, each made with what it uses: the database, the agents, the
/// lobby, the ladder, and the arena that tells the lobby and the ladder of its matches.
async fn subsystems(config: ServerConfig) -> anyhow::Result<AppState> {
    std::fs::create_dir_all(&config.data_dir)?;
    let at = config.location();
    let db = Db::open(&at, &config.replica_name())
        .await
        .map_err(|e| e.context(format!("opening the database {at}")))?;
    tracing::info!(database = %at, replica = db.replica(), "database open");
    if let Some(mb) = config.db_max_mb {
        db.set_max_bytes(Some(mb.saturating_mul(1 << 20))).await?;
    }
    let metrics = Arc::new(metrics::Metrics::default());
    let agents = Arc::new(hosted::AgentHost::new(&hosted::Settings {
        policies: config.policies.clone(),
        session_idle: Duration::from_secs(config.session_idle_s),
        batch_window: Duration::from_micros(config.batch_window_us),
        max_batch: config.max_batch,
        options: agents::registry::Options {
            search_ms: config.search_ms,
        },
        planner_seats: config.search_seats,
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
    let http_seats = Arc::new(http_seat::HttpSeats::new(
        http_seat::hosts::HostList::parse(&config.http_seat_hosts)
            .map_err(|e| anyhow::anyhow!("--http-seat-hosts: {e}"))?,
        Duration::from_secs(config.http_seat_wait_s),
        metrics.clone(),
    ));
    let arena = Arc::new(Arena::new(
        config.max_matches,
        arena::Handles {
            agents: agents.clone(),
            db: db.clone(),
            metrics: metrics.clone(),
            listener,
            max_unwritten: config.max_unwritten_results,
            dialer: http_seats.clone(),
        },
    ));
    let keys = Arc::new(access::keys::Keys::new(db.clone()));
    let quotas = Arc::new(
        access::quota::Quotas::new(
            config.key_quotas.limits(),
            config.anonymous_quotas.limits(),
            config.registrations_per_hour,
        )
        .shared_in(&db),
    );
    Ok(AppState {
        config,
        agents,
        db,
        arena,
        lobby,
        ladder,
        metrics,
        keys,
        quotas,
        http_seats,
    })
}

/// Writes this replica's heartbeat every [`crate::db::HEARTBEAT_MS`], frees what dead
/// replicas left, and keeps the claims of the `/act` sessions alive here (dropping the
/// others'). With SQLite, nothing to do.
async fn heartbeat(db: Db, agents: Arc<hosted::AgentHost>) {
    static FAILED: crate::faults::LogThrottle =
        crate::faults::LogThrottle::new(crate::faults::LOG_INTERVAL);
    if !db.replicated() {
        return;
    }
    let mut every = tokio::time::interval(Duration::from_millis(crate::db::HEARTBEAT_MS));
    loop {
        every.tick().await;
        let beat = async {
            db.reap(false).await?;
            db.keep_sessions(agents.session_keys()).await
        };
        if let Err(e) = beat.await {
            crate::error_throttled!(FAILED, "replica heartbeat: {e:#}");
        }
    }
}

/// Opens the database, loads the agents and starts serving; returns once listening.
pub async fn start(config: ServerConfig) -> anyhow::Result<Running> {
    let state = Arc::new(subsystems(config.clone()).await?);
    let listen = listen::Listen::new(
        listen::Settings {
            header_read_timeout: Duration::from_millis(config.header_read_timeout_ms),
            max_connections: config.max_connections,
            max_connections_per_ip: config.max_connections_per_ip,
            tls: listen::TlsFiles::from_flags(
                config.tls_cert.as_deref(),
                config.tls_key.as_deref(),
            )?,
        },
        state.metrics.clone(),
    )?;
    let listener = tokio::net::TcpListener::bind(config.bind).await?;
    let addr = listener.local_addr()?;
    let mut tasks = vec![listen.serve(listener, router(state.clone()))];
    let mut agent_addrs = Vec::new();
    for (port, agent) in &config.agent_ports {
        state.agents.check(agent).map_err(anyhow::Error::msg)?;
        let listener = tokio::net::TcpListener::bind((config.bind.ip(), *port)).await?;
        agent_addrs.push((agent.clone(), listener.local_addr()?));
        let (routes, _document) =
            http::agent_protocol::root_routes(agent.clone()).split_for_parts();
        tasks.push(listen.serve(listener, http::serve(routes, state.clone())));
    }
    tasks.push(tokio::spawn(access::quota::forget_quiet_clients(
        state.quotas.clone(),
    )));
    tasks.push(tokio::spawn(heartbeat(
        state.db.clone(),
        state.agents.clone(),
    )));
    tasks.push(tokio::spawn(crate::policy_sync::run(
        state.db.clone(),
        state.agents.clone(),
        config.policies.clone(),
    )));
    tasks.push(tokio::spawn(retention::run(
        state.db.clone(),
        config.retain_days,
    )));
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
        listen,
        tasks,
    })
}
