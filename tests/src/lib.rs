//! Helpers for the integration tests in `tests/tests/`: a real server on a free loopback
//! port with its own data directory.

pub mod nginx;
pub mod onnx;
pub mod ws_client;

use server::db::Location;
use server::{Running, ServerConfig};
use std::path::{Path, PathBuf};

/// The storage backends that the storage tests run on (see [`on_both_backends`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    Sqlite,
    Postgres,
}

impl Backend {
    /// A fresh database of this backend for one test: a file in `dir`, or a new database
    /// in the test cluster (`POMMER_TEST_POSTGRES`, started by `tools/pg.sh`; without it
    /// the test fails, it never skips).
    pub async fn fresh(self, dir: &Path) -> Location {
        match self {
            Backend::Sqlite => Location::Sqlite(dir.join("data/pommer.db")),
            Backend::Postgres => {
                let admin = server::db::postgres::test_admin_url();
                let url = server::db::postgres::scratch_database(&admin)
                    .await
                    .expect("a scratch PostgreSQL database");
                Location::Postgres(url)
            }
        }
    }
}

/// Generates the test `async fn NAME(backend: Backend) { ... }` twice, as `NAME::sqlite`
/// and `NAME::postgres` (each a two-worker tokio test), so that one test body covers both
/// storage backends.
#[macro_export]
macro_rules! on_both_backends {
    ($(#[$meta:meta])* async fn $name:ident($backend:ident: Backend) $body:block) => {
        $(#[$meta])*
        mod $name {
            #[allow(unused_imports)]
            use super::*;

            async fn body($backend: $crate::Backend) $body

            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn sqlite() {
                body($crate::Backend::Sqlite).await
            }

            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn postgres() {
                body($crate::Backend::Postgres).await
            }
        }
    };
}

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

    /// Starts a server with the test defaults on a fresh database of `backend`, changed
    /// by `edit`.
    pub async fn start_on(backend: Backend, edit: impl FnOnce(&mut ServerConfig)) -> TestServer {
        let dir = tempfile::tempdir().expect("temp dir");
        let mut config = ServerConfig::for_tests(dir.path());
        config.database = Some(backend.fresh(dir.path()).await);
        edit(&mut config);
        let running = server::app::start(config).await.expect("server starts");
        TestServer { running, dir }
    }

    /// Where its database is.
    pub fn location(&self) -> Location {
        self.running.state.config.location()
    }

    /// The ladder's consistency check on its database (while it runs).
    pub async fn check_ladder(&self) -> server::ladder::check::Checked {
        server::ladder::check::check_database(&self.location())
            .await
            .unwrap_or_else(|e| panic!("ratings inconsistent: {e}"))
    }

    /// Starts a server with the test defaults.
    pub async fn start() -> TestServer {
        TestServer::start_with(|_| {}).await
    }

    /// `http://ADDR` of the main port.
    pub fn url(&self, path: &str) -> String {
        format!("http://{}{path}", self.running.addr)
    }

    /// `GET path`, its body as JSON.
    pub async fn get_json(&self, path: &str) -> serde_json::Value {
        let r = reqwest::get(self.url(path)).await.expect("GET");
        r.json().await.expect("a JSON answer")
    }

    /// Polls `GET /matches/<id>` until the match is finished, at most `secs` seconds
    /// (panics then, showing the record); the finished record.
    pub async fn finished(&self, id: &str, secs: u64) -> serde_json::Value {
        let until = std::time::Instant::now() + std::time::Duration::from_secs(secs);
        loop {
            let m = self.get_json(&format!("/matches/{id}")).await;
            if m["status"] == "finished" {
                return m;
            }
            assert!(
                std::time::Instant::now() < until,
                "match {id} not finished in {secs} s: {m}"
            );
            tokio::time::sleep(std::time::Duration::from_millis(20)).await;
        }
    }

    /// `POST path` with a JSON body, the answer's body as JSON.
    pub async fn post_json(&self, path: &str, body: &serde_json::Value) -> serde_json::Value {
        let r = reqwest::Client::new()
            .post(self.url(path))
            .json(body)
            .send()
            .await
            .expect("POST");
        r.json().await.expect("a JSON answer")
    }

    /// `ws://ADDR/`, where the reference's client connects.
    pub fn ws_url(&self) -> String {
        format!("ws://{}/", self.running.addr)
    }
}

/// Raises this process's open-file limit to its hard limit (the tests and load generators
/// that hold thousands of connections need more than the usual 1,024); the limit it has
/// then.
pub fn raise_fd_limit() -> u64 {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit and setrlimit only read and write the struct handed to them.
    unsafe {
        if libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) != 0 {
            return 1024;
        }
        if lim.rlim_cur < lim.rlim_max {
            let wanted = libc::rlimit {
                rlim_cur: lim.rlim_max,
                rlim_max: lim.rlim_max,
            };
            if libc::setrlimit(libc::RLIMIT_NOFILE, &wanted) == 0 {
                lim = wanted;
            }
        }
    }
    lim.rlim_cur
}

/// The repository's `tests/fixtures` directory.
pub fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures")
}

/// Observations the reference recorded in `fixtures/conformance/FILE` as (game, seat,
/// observation JSON), in game order, only of seats alive; at most `limit`.
pub fn recorded(file: &str, limit: usize) -> Vec<(String, usize, serde_json::Value)> {
    let path = fixtures().join("conformance").join(file);
    let traces = rules::conform::read_traces(&path).expect("traces");
    let mut out = Vec::new();
    for t in traces {
        let all = std::iter::once(t.initial_obs.clone())
            .chain(t.steps.iter().map(|s| s.obs.clone()))
            .flatten();
        for obs in all {
            for (seat, o) in obs.into_iter().enumerate() {
                let me = serde_json::json!(10 + seat);
                if o["alive"].as_array().is_some_and(|a| a.contains(&me)) {
                    out.push((t.id.clone(), seat, o));
                    if out.len() == limit {
                        return out;
                    }
                }
            }
        }
    }
    out
}

/// The observation JSON strings of `fixtures/reference_json.jsonl`, exactly as the
/// reference's `HttpAgent` sends them.
pub fn reference_observation_strings() -> Vec<String> {
    let text = std::fs::read_to_string(fixtures().join("reference_json.jsonl"))
        .expect("fixtures/reference_json.jsonl");
    text.lines()
        .flat_map(|line| {
            let v: serde_json::Value = serde_json::from_str(line).expect("a JSON line");
            v["obs_json"]
                .as_array()
                .expect("obs_json")
                .iter()
                .map(|o| o.as_str().expect("a JSON string").to_string())
                .collect::<Vec<_>>()
        })
        .collect()
}

/// The observations (reference JSON strings) of seat 0 along a team game of SimpleAgents
/// seeded `seed`, while it lives, at most `steps`: long runs of one seat's view, which the
/// recorded fixtures hold only in part.
pub fn simple_game_seen_by_seat_0(seed: u64, steps: usize) -> Vec<String> {
    let game = rules::Game::new(rules::Config::team()).expect("the team config is valid");
    let mut state = game.new_initial_state(seed);
    let mut agents: Vec<_> = (0..4)
        .map(|seat| agents::registry::create("simple", seed * 4 + seat).expect("simple"))
        .collect();
    let mut out = Vec::new();
    while out.len() < steps && state.agents[0].alive {
        out.push(state.observation(0).to_json());
        let mut actions = [rules::Action::Stop; 4];
        for (seat, a) in actions.iter_mut().enumerate() {
            if state.agents[seat].alive {
                *a = agents[seat].act(&state.observation(seat));
            }
        }
        if state.step(&actions).done {
            break;
        }
    }
    out
}
