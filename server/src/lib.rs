//! The Pommerman server: hosts the engine's agents and ONNX policies, runs matches, and
//! lets agents written in any language play in them — over `POST /act`, the reference's
//! HTTP agent protocol and its WebSocket match protocol (IonPlayer).
//!
//! Modules, each owning one concept:
//! - [`config`]: flags and environment variables.
//! - [`access`]: who calls (API keys, anonymous clients by address) and their quotas.
//! - [`app`]: the shared state and the router that joins every handler.
//! - [`hosted`]: agents by name (engine agents and `ppo:<name>` policies), `/act` sessions.
//! - [`batcher`]: the dynamic batching of ONNX policy inference (policies themselves are
//!   the `policy` crate's).
//! - [`arena`]: matches — seats, the step loop with deadlines, results.
//! - [`ws`]: the reference's WebSocket match protocol, rooms and matchmaking.
//! - [`ladder`]: ladder entrants, team ratings and the scheduler of ladder matches.
//! - [`viewer`]: the web viewer's pages and the spectator WebSocket.
//! - [`db`]: the storage of matches, replays, the ladder and keys: SQLite (one process)
//!   or PostgreSQL (replicas).
//! - [`policy_sync`]: policies uploaded to one replica served by all.
//! - [`http`]: the HTTP routes.
//! - [`http_seat`]: seats played by agent servers at a URL that this server calls (the
//!   reference's docker-agent protocol), and where they may go.
//! - [`faults`]: what repeats when something fails: log throttling, back-off, the
//!   results kept while the database refuses them.
//! - [`retention`]: expired matches' rows deleted after `--retain-days`.
//! - [`listen`]: the listening sockets: connection caps, header timeout, TLS, stopping.
//! - [`metrics`]: counters and latencies for `/metrics`.

pub mod access;
pub mod app;
pub mod arena;
pub mod batcher;
pub mod config;
pub mod db;
pub mod faults;
pub mod hosted;
pub mod http;
pub mod http_seat;
pub mod ladder;
pub mod listen;
pub mod metrics;
pub mod policy_sync;
pub mod retention;
pub mod viewer;
pub mod ws;

pub use app::{AppState, Running};
pub use config::ServerConfig;
