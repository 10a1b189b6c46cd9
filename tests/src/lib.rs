//! Helpers for the integration tests in `tests/tests/`: a real server on a free loopback
//! port with its own data directory.

use server::{Running, ServerConfig};
use std::path::PathBuf;

/// A server started for one test; its data directory lives as long as it does.
pub struct TestServer {
    pub running: Running,
    pub dir: tempfile::TempDir,
}

impl TestServer {
    /// Starts a server with the test defaults, changed by `edit`.
    pub async fn start_with(edit: impl FnOnce(&mut ServerConfig)) -> TestServer {
        let dir = tempfile::tempdir().expect("temp dir");
        let mut config = ServerConfig::for_tests(dir.path());
        edit(&mut config);
        let running = server::app::start(config).await.expect("server starts");
        TestServer { running, dir }
    }

    /// Starts a server with the test defaults.
    pub async fn start() -> TestServer {
        TestServer::start_with(|_| {}).await
    }

    /// `http://ADDR` of the main port.
    pub fn url(&self, path: &str) -> String {
        format!("http://{}{path}", self.running.addr)
    }

    /// `ws://ADDR/`, where the reference's client connects.
    pub fn ws_url(&self) -> String {
        format!("ws://{}/", self.running.addr)
    }
}

/// The repository's `tests/fixtures` directory.
pub fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures")
}
