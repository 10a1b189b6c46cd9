//! The server's settings: command-line flags, each also read from an environment variable.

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

    /// Directory for the SQLite database (`pommer.db`, created with its schema on first start).
    #[arg(long, env = "POMMER_DATA_DIR", default_value = "./data")]
    pub data_dir: PathBuf,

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
    /// (0 turns dynamic batching off).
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

    /// Defaults for tests: loopback on a free port, data in `dir`.
    pub fn for_tests(dir: &std::path::Path) -> ServerConfig {
        let mut c = ServerConfig::parse_from(["server"]);
        c.bind = "127.0.0.1:0".parse().expect("address");
        c.data_dir = dir.join("data");
        c.policies = dir.join("policies");
        c
    }
}
