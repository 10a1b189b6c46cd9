//! The server's settings: command-line flags, each also read from an environment variable.

use crate::db::Location;
use clap::Parser;
use std::net::SocketAddr;
use std::path::PathBuf;

/// Hosts Pommerman agents and matches over HTTP and WebSocket.
#[derive(Parser, Debug, Clone)]
#[command(name = "server", version, about)]
pub struct ServerConfig {
    /// Address to listen on for HTTP and WebSocket (the reference's clients connect to
    /// `ws://ADDR/`).
    #[arg(long, env = "POMMER_BIND", default_value = "127.0.0.1:5050")]
    pub bind: SocketAddr,

    /// Directory for the server's data: the SQLite database `pommer.db` unless
    /// `--database` says otherwise.
    #[arg(long, env = "POMMER_DATA_DIR", default_value = "./data", global = true)]
    pub data_dir: PathBuf,

    /// The database: `sqlite://PATH` (default `sqlite://DATA_DIR/pommer.db`; one server
    /// process) or `postgres://USER@HOST/DB` (several replicas may share it; see
    /// docs/deploy.md). Created with its schema on first start.
    #[arg(long, env = "POMMER_DATABASE", global = true, value_parser = parse_location)]
    pub database: Option<Location>,

    /// This server process's name among the replicas of one PostgreSQL database (default:
    /// the host's name). Two processes running at once need two names: what a replica
    /// left running is marked aborted when a replica of its name starts.
    #[arg(long, env = "POMMER_REPLICA")]
    pub replica: Option<String>,

    /// Directory of ONNX policy files; each `NAME.onnx` is hosted as agent `ppo:NAME`.
    #[arg(long, env = "POMMER_POLICIES", default_value = "./policies")]
    pub policies: PathBuf,

    /// Extra port serving one hosted agent with the reference's HTTP agent protocol at its
    /// root path, e.g. `10080=simple` (repeatable), for the reference's `HttpAgent(port=10080)`.
    #[arg(long = "agent-port", env = "POMMER_AGENT_PORTS", value_delimiter = ',', value_parser = parse_agent_port)]
    pub agent_ports: Vec<(u16, String)>,

    /// Milliseconds a remote player has to answer each step before its seat plays Stop.
    #[arg(long, env = "POMMER_DEADLINE_MS", default_value_t = 100)]
    pub deadline_ms: u64,

    /// Most WebSocket players connected at once; later ones are answered `full`.
    #[arg(long, env = "POMMER_MAX_PLAYERS", default_value_t = 256)]
    pub max_players: usize,

    /// Most matches running at once; further match requests are answered `full`.
    #[arg(long, env = "POMMER_MAX_MATCHES", default_value_t = 64)]
    pub max_matches: usize,

    /// Largest WebSocket frame or HTTP body accepted, in bytes.
    #[arg(long, env = "POMMER_MAX_FRAME_BYTES", default_value_t = 1 << 20)]
    pub max_frame_bytes: usize,

    /// Seconds a match made with `POST /matches` waits for its remote players; then it is
    /// dropped (status `expired`) and the players who joined are told `fail`.
    #[arg(long, env = "POMMER_JOIN_TIMEOUT_S", default_value_t = 600)]
    pub join_timeout_s: u64,

    /// Seconds a stateful agent's session (`/act` with a `session` id) lives without use.
    #[arg(long, env = "POMMER_SESSION_IDLE_S", default_value_t = 300)]
    pub session_idle_s: u64,

    /// Microseconds `/act` waits to gather concurrent requests for one ONNX inference
    /// (0 turns dynamic batching off). Only files that run on tract are batched: a plain
    /// MLP, evaluated by skipping zero inputs, costs the same per row alone.
    #[arg(long, env = "POMMER_BATCH_WINDOW_US", default_value_t = 500)]
    pub batch_window_us: u64,

    /// Token that `PUT /admin/policies/<name>` must carry (`Authorization: Bearer TOKEN`);
    /// without one, or with an empty one, the admin routes are off.
    #[arg(long, env = "POMMER_ADMIN_TOKEN", hide_env_values = true)]
    pub admin_token: Option<String>,

    /// An origin other than the server's own (`https://viewer.example`) whose web pages may
    /// call the HTTP routes (CORS); repeatable. Requests that create or change anything
    /// (POST, PUT, DELETE) from any other origin are refused.
    #[arg(long = "allowed-origin", env = "POMMER_ALLOWED_ORIGINS", value_delimiter = ',', value_parser = parse_origin)]
    pub allowed_origins: Vec<String>,

    /// Largest policy file accepted by `PUT /admin/policies/<name>`, in bytes.
    #[arg(long, env = "POMMER_MAX_POLICY_BYTES", default_value_t = 64 << 20)]
    pub max_policy_bytes: usize,

    /// Largest batch of one ONNX inference.
    #[arg(long, env = "POMMER_MAX_BATCH", default_value_t = 64)]
    pub max_batch: usize,

    /// The `search` agent's budget per move, in milliseconds (1 to 90: under the 100 ms
    /// deadline).
    #[arg(long, env = "POMMER_SEARCH_MS", default_value_t = agents::search::DEFAULT_SEARCH_MS,
          value_parser = clap::value_parser!(u32).range(1..=agents::search::MAX_SEARCH_MS as i64))]
    pub search_ms: u32,

    /// Most `search` seats playing at once, over all matches (each spends up to
    /// --search-ms of CPU per step); a match that would seat one more is refused, naming
    /// this flag. 0 hosts no `search` agent.
    #[arg(long, env = "POMMER_SEARCH_SEATS", default_value_t = 4)]
    pub search_seats: usize,

    /// Ladder matches run at once (0 turns the ladder off). Off by default: hosted ladder
    /// matches run back to back at full speed (hundreds a minute per core), each keeping
    /// its replay in the database, so a server should take that CPU and disk only when
    /// asked; 1 or 2 suit this 2-core machine.
    #[arg(long, env = "POMMER_LADDER_CONCURRENCY", default_value_t = 0)]
    pub ladder_concurrency: usize,

    /// Hosted agents that enter the ladder (default: every hosted agent; `ppo:*` stands
    /// for every policy). Each version of a `ppo:NAME` policy is its own entrant.
    #[arg(long, env = "POMMER_LADDER_AGENTS", value_delimiter = ',')]
    pub ladder_agents: Vec<String>,

    /// Least milliseconds per step of a ladder match (0: full speed), to watch them live.
    #[arg(long, env = "POMMER_LADDER_STEP_MS", default_value_t = 0)]
    pub ladder_step_ms: u64,

    /// Hosts that HTTP seats may call, `host` or `host:port`, comma-separated (none by
    /// default: every HTTP seat is refused). Loopback and private addresses are called
    /// only when listed as addresses themselves, e.g. `127.0.0.1:10080` (docs/security.md).
    #[arg(long = "http-seat-hosts", env = "POMMER_HTTP_SEAT_HOSTS", value_delimiter = ',', value_parser = parse_seat_host)]
    pub http_seat_hosts: Vec<String>,

    /// Longest wait, in seconds, for an HTTP seat's agent server to answer `GET /ping`
    /// before its match's first step (the reference's DockerAgent waits 32 s).
    #[arg(long, env = "POMMER_HTTP_SEAT_WAIT_S", default_value_t = 32)]
    pub http_seat_wait_s: u64,

    // Connections (listen.rs).
    /// Milliseconds a client has to send a whole request head, on a new connection and
    /// between the requests of a kept-alive one (and for a TLS handshake); then the
    /// connection is closed.
    #[arg(long, env = "POMMER_HEADER_READ_TIMEOUT_MS", default_value_t = 10_000,
          value_parser = clap::value_parser!(u64).range(1..))]
    pub header_read_timeout_ms: u64,

    /// Most milliseconds a request's whole body may take to arrive once its head has
    /// (a body trickled in slowly holds its connection); past it, 408.
    #[arg(long, env = "POMMER_BODY_READ_TIMEOUT_MS", default_value_t = 60_000,
          value_parser = clap::value_parser!(u64).range(1..))]
    pub body_read_timeout_ms: u64,

    /// Most TCP connections open at once on all ports (WebSockets included); a connection
    /// over it is answered 503 and closed.
    #[arg(long, env = "POMMER_MAX_CONNECTIONS", default_value_t = 20_000)]
    pub max_connections: usize,

    /// Most TCP connections open at once from one IP address (an IPv6 address counts by its
    /// /64 network); a connection over it is answered 429 and closed.
    #[arg(long, env = "POMMER_MAX_CONNECTIONS_PER_IP", default_value_t = 512)]
    pub max_connections_per_ip: usize,

    /// PEM certificate chain to serve HTTPS and `wss://` with (needs `--tls-key`).
    #[arg(long, env = "POMMER_TLS_CERT", requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,

    /// PEM private key of `--tls-cert`.
    #[arg(long, env = "POMMER_TLS_KEY", requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,

    /// Seconds running matches may take to finish after SIGTERM or Ctrl-C; those still
    /// running then are recorded `aborted`.
    #[arg(long, env = "POMMER_DRAIN_GRACE_S", default_value_t = 30)]
    pub drain_grace_s: u64,

    // WebSocket connections (ws).
    /// Seconds a connection to `ws://ADDR/` may go without a request while it neither
    /// waits in a room nor plays; then it is told `fail` and closed (0: never).
    #[arg(long, env = "POMMER_WS_JOIN_TIMEOUT_S", default_value_t = 5)]
    pub ws_join_timeout_s: u64,

    // Identity and quotas (access/).
    /// Whether clients without an API key may play (the reference's own clients send
    /// none): `allow` (under the anonymous quotas, counted per IP address) or `deny`
    /// (they may only read: GET routes other than the WebSocket upgrade).
    #[arg(long, env = "POMMER_ANONYMOUS", value_enum, default_value_t = Anonymous::Allow)]
    pub anonymous: Anonymous,

    /// Lets anyone make an API key with `POST /keys` `{"name": NAME}` (at most
    /// `--registrations-per-hour` per IP address, and ten times that in all).
    #[arg(long, env = "POMMER_OPEN_REGISTRATION")]
    pub open_registration: bool,

    /// Keys one IP address may register per hour with `--open-registration`.
    #[arg(long, env = "POMMER_REGISTRATIONS_PER_HOUR", default_value_t = 3)]
    pub registrations_per_hour: u32,

    /// Addresses of reverse proxies in front of the server (repeatable): a request from one
    /// of them is counted against the client address its `X-Forwarded-For` ends with.
    #[arg(
        long = "trusted-proxy",
        env = "POMMER_TRUSTED_PROXIES",
        value_delimiter = ','
    )]
    pub trusted_proxies: Vec<std::net::IpAddr>,

    // Faults (results, retention).
    /// Most finished matches' results kept in memory while the database refuses them (a
    /// full disk, a locked file); they are retried with back-off, and past this many new
    /// matches are refused (503) rather than results dropped.
    #[arg(long, env = "POMMER_MAX_UNWRITTEN_RESULTS", default_value_t = 10_000)]
    pub max_unwritten_results: usize,

    /// Days the rows of expired matches (made with `POST /matches`, never filled) are kept;
    /// older ones are deleted hourly and at start (0: at the next purge).
    #[arg(long, env = "POMMER_RETAIN_DAYS", default_value_t = 7)]
    pub retain_days: u64,

    /// Largest size of the database file in MiB (SQLite's `max_page_count`): a write that
    /// would grow it past is refused as on a full disk, and handled the same way. Unset:
    /// no cap.
    #[arg(long, env = "POMMER_DB_MAX_MB")]
    pub db_max_mb: Option<u64>,

    #[command(flatten)]
    pub key_quotas: KeyQuotas,

    #[command(flatten)]
    pub anonymous_quotas: AnonymousQuotas,

    /// Offline work on the database (`server keys create NAME`, `server backup PATH`);
    /// without one, serve.
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// Whether clients without an API key may play.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anonymous {
    Allow,
    Deny,
}

/// What `server` does instead of serving.
#[derive(clap::Subcommand, Debug, Clone)]
pub enum Command {
    /// API keys, on the database (the server may be running).
    Keys {
        #[command(subcommand)]
        action: KeysCommand,
    },
    /// Writes a consistent copy of the SQLite database to PATH (a new file), also while
    /// the server runs; to restore, stop the server and put the copy in place of
    /// `pommer.db`. (PostgreSQL: `pg_dump`.)
    Backup { path: PathBuf },
    /// Checks the ladder's ratings against its recorded matches (the server may be
    /// running): every rating chain unbroken, every game counted once. Exits 1 when they
    /// disagree, naming the first disagreement.
    CheckLadder,
}

/// `server keys ...`.
#[derive(clap::Subcommand, Debug, Clone)]
pub enum KeysCommand {
    /// Makes key NAME and prints it (once: only its hash is kept).
    Create { name: String },
    /// Lists the keys' names, origins and dates.
    List,
    /// Revokes key NAME: requests with it are refused from then on.
    Revoke { name: String },
    /// Gives key NAME exactly these permissions (none: takes them all away); `http_seats`
    /// lets it name HTTP seats.
    Permit {
        name: String,
        permissions: Vec<String>,
    },
}

/// The quotas of one kind of client (API keys, or anonymous addresses), as
/// [`crate::access::quota::Quotas`] counts them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct QuotaLimits {
    /// Requests per second (0: no limit).
    pub rate: u32,
    /// Requests sent at once above the rate.
    pub burst: u32,
    pub sockets: usize,
    pub waiting_matches: usize,
    pub running_matches: usize,
    pub act_sessions: usize,
    pub ladder_entrants: usize,
}

/// Generates the quota flags of one kind of client: `$prefix` names the flags
/// (`--key-rate`, `--anonymous-rate`, ...), `$who` says whom each counts in its help.
macro_rules! quota_flags {
    ($name:ident, $prefix:literal, $env:literal, $who:literal,
     rate: $rate:literal, burst: $burst:literal, sockets: $sockets:literal,
     waiting: $waiting:literal, running: $running:literal, sessions: $sessions:literal,
     entrants: $entrants:literal) => {
        #[doc = concat!("The quotas of ", $who, ".")]
        #[derive(clap::Args, Debug, Clone)]
        pub struct $name {
            #[arg(id = concat!($prefix, "-rate"), long = concat!($prefix, "-rate"), env = concat!($env, "_RATE"), default_value_t = $rate, help = concat!("Requests per second of ", $who, " (0: no limit); over it, 429."))]
            pub rate: u32,
            #[arg(id = concat!($prefix, "-burst"), long = concat!($prefix, "-burst"), env = concat!($env, "_BURST"), default_value_t = $burst, help = concat!("Requests ", $who, " may send at once above the rate."))]
            pub burst: u32,
            #[arg(id = concat!($prefix, "-sockets"), long = concat!($prefix, "-sockets"), env = concat!($env, "_SOCKETS"), default_value_t = $sockets, help = concat!("WebSocket connections open at once of ", $who, "."))]
            pub sockets: usize,
            #[arg(id = concat!($prefix, "-waiting-matches"), long = concat!($prefix, "-waiting-matches"), env = concat!($env, "_WAITING_MATCHES"), default_value_t = $waiting, help = concat!("Matches made with POST /matches waiting for remote players, of ", $who, "."))]
            pub waiting_matches: usize,
            #[arg(id = concat!($prefix, "-running-matches"), long = concat!($prefix, "-running-matches"), env = concat!($env, "_RUNNING_MATCHES"), default_value_t = $running, help = concat!("Matches made with POST /matches running at once, of ", $who, "."))]
            pub running_matches: usize,
            #[arg(id = concat!($prefix, "-act-sessions"), long = concat!($prefix, "-act-sessions"), env = concat!($env, "_ACT_SESSIONS"), default_value_t = $sessions, help = concat!("`/act` sessions alive at once of ", $who, "."))]
            pub act_sessions: usize,
            #[arg(id = concat!($prefix, "-ladder-entrants"), long = concat!($prefix, "-ladder-entrants"), env = concat!($env, "_LADDER_ENTRANTS"), default_value_t = $entrants, help = concat!("Remote ladder entrants registered by ", $who, "."))]
            pub ladder_entrants: usize,
        }

        impl $name {
            /// These flags as the access layer's limits.
            pub fn limits(&self) -> QuotaLimits {
                QuotaLimits {
                    rate: self.rate,
                    burst: self.burst,
                    sockets: self.sockets,
                    waiting_matches: self.waiting_matches,
                    running_matches: self.running_matches,
                    act_sessions: self.act_sessions,
                    ladder_entrants: self.ladder_entrants,
                }
            }
        }
    };
}

quota_flags!(KeyQuotas, "key", "POMMER_KEY", "each API key",
    rate: 1000, burst: 2000, sockets: 64, waiting: 16, running: 8, sessions: 1024,
    entrants: 16);
quota_flags!(AnonymousQuotas, "anonymous", "POMMER_ANONYMOUS", "each IP address without an API key",
    rate: 200, burst: 400, sockets: 16, waiting: 4, running: 2, sessions: 64,
    entrants: 2);

fn parse_location(s: &str) -> Result<Location, String> {
    s.parse()
}

fn parse_seat_host(s: &str) -> Result<String, String> {
    crate::http_seat::hosts::split_host_port(s.trim())?;
    Ok(s.trim().to_string())
}

fn parse_agent_port(s: &str) -> Result<(u16, String), String> {
    let (port, agent) = s
        .split_once('=')
        .ok_or_else(|| format!("'{s}' is not PORT=AGENT"))?;
    let port = port
        .parse::<u16>()
        .map_err(|e| format!("'{port}' is not a port: {e}"))?;
    if agent.is_empty() {
        return Err(format!("'{s}' names no agent"));
    }
    Ok((port, agent.to_string()))
}

/// An origin as browsers send it: `http` or `https`, a host, maybe a port, no path (a
/// trailing `/` is dropped).
fn parse_origin(s: &str) -> Result<String, String> {
    let origin = s.trim().trim_end_matches('/');
    let host = origin
        .strip_prefix("http://")
        .or_else(|| origin.strip_prefix("https://"))
        .ok_or_else(|| format!("'{s}' is not an origin: it must start with http:// or https://"))?;
    if host.is_empty() || host.contains(['/', '?', '#', ' ']) || !origin.is_ascii() {
        return Err(format!(
            "'{s}' is not an origin: expected SCHEME://HOST[:PORT] and nothing after"
        ));
    }
    Ok(origin.to_string())
}

impl ServerConfig {
    /// The admin token, if the admin routes are on: an empty (or blank) token is none, so
    /// that `POMMER_ADMIN_TOKEN=` cannot open them to requests without a token.
    pub fn admin_token(&self) -> Option<&str> {
        self.admin_token.as_deref().filter(|t| !t.trim().is_empty())
    }

    /// How long a request's body may take to arrive (`--body-read-timeout-ms`).
    pub fn body_read_timeout(&self) -> std::time::Duration {
        std::time::Duration::from_millis(self.body_read_timeout_ms)
    }

    /// Where the database is: `--database`, or the SQLite file in `--data-dir`.
    pub fn location(&self) -> Location {
        self.database
            .clone()
            .unwrap_or_else(|| Location::Sqlite(self.data_dir.join("pommer.db")))
    }

    /// This process's replica name: `--replica`, or the host's name.
    pub fn replica_name(&self) -> String {
        if let Some(r) = self.replica.as_ref().filter(|r| !r.trim().is_empty()) {
            return r.clone();
        }
        std::fs::read_to_string("/etc/hostname")
            .ok()
            .map(|h| h.trim().to_string())
            .filter(|h| !h.is_empty())
            .unwrap_or_else(|| "server".to_string())
    }

    /// Defaults for tests: loopback on a free port, data in `dir`.
    pub fn for_tests(dir: &std::path::Path) -> ServerConfig {
        let mut c = ServerConfig::parse_from(["server"]);
        c.bind = "127.0.0.1:0".parse().expect("address");
        c.data_dir = dir.join("data");
        c.policies = dir.join("policies");
        // Servers of one test may share a PostgreSQL database: each is its own replica.
        c.replica = Some(format!(
            "test-{}",
            &uuid::Uuid::new_v4().simple().to_string()[..8]
        ));
        // Functional tests send thousands of requests a second from one address; the
        // abuse tests set the rates they test.
        c.anonymous_quotas.rate = 0;
        c
    }
}
