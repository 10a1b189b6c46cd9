//! `/act` throughput and latency through nginx to two replicas, against one replica
//! directly, for the README: every request carries a session (its id in the body and in
//! the `X-Pommer-Session` header, as the Python client sends it), `C` clients at once each
//! with its own session, for a set time per row. The replicas run in this process on one
//! PostgreSQL database; nginx is the real one (`integration::nginx`, the configuration of
//! `docs/deploy.md`); everything shares this machine's cores.
//!
//!     eval "$(bash tools/pg.sh start)"
//!     cargo run --release -p integration --example act_replicas -- [--secs 5] [--conns 16]
//!         [--agent simple]

use integration::nginx::Nginx;
use integration::{reference_observation_strings, Backend, TestServer};
use serde_json::json;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

fn arg(name: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
}

/// `conns` clients sending `/act` with their own sessions to `addr` for `secs`: requests
/// per second and the latencies (ms) at 50% and 99%; every answer must be a 200.
async fn load(
    addr: SocketAddr,
    conns: usize,
    secs: f64,
    agent: &str,
    row: &str,
) -> (f64, f64, f64) {
    let obs = Arc::new(reference_observation_strings());
    let url = Arc::new(format!("http://{addr}/act"));
    let until = Instant::now() + Duration::from_secs_f64(secs);
    let mut tasks = Vec::new();
    for c in 0..conns {
        let (obs, url, agent) = (obs.clone(), url.clone(), agent.to_string());
        let session = format!("{row}-{c}");
        tasks.push(tokio::spawn(async move {
            let http = reqwest::Client::new();
            let mut lat = Vec::new();
            let mut i = 0;
            while Instant::now() < until {
                let body = json!({"agent": agent, "obs": obs[i % obs.len()], "session": session});
                let t = Instant::now();
                let r = http
                    .post(url.as_str())
                    .header("X-Pommer-Session", &session)
                    .json(&body)
                    .send()
                    .await
                    .expect("POST /act");
                let status = r.status();
                let _ = r.bytes().await;
                assert!(status.is_success(), "{status}");
                lat.push(t.elapsed().as_secs_f64() * 1e3);
                i += 1;
            }
            lat
        }));
    }
    let started = Instant::now();
    let mut all = Vec::new();
    for t in tasks {
        all.extend(t.await.expect("a client"));
    }
    let took = started.elapsed().as_secs_f64();
    all.sort_by(f64::total_cmp);
    let at = |q: f64| all[((all.len() - 1) as f64 * q) as usize];
    (all.len() as f64 / took, at(0.5), at(0.99))
}

#[tokio::main]
async fn main() {
    let secs: f64 = arg("--secs").map_or(5.0, |s| s.parse().expect("--secs"));
    let conns: usize = arg("--conns").map_or(16, |s| s.parse().expect("--conns"));
    let agent = arg("--agent").unwrap_or_else(|| "simple".into());
    let dir = tempfile::tempdir().expect("temp dir");
    let at = Backend::Postgres.fresh(dir.path()).await;
    let a = TestServer::start_with(|c| c.database = Some(at.clone())).await;
    let b = TestServer::start_with(|c| c.database = Some(at.clone())).await;
    let one = Nginx::start(&[a.running.addr]);
    let two = Nginx::start(&[a.running.addr, b.running.addr]);
    println!("`/act` {agent}, {conns} clients, a session each, {secs} s a row:");
    println!();
    println!("| route | requests/s | p50 ms | p99 ms |");
    println!("| --- | ---: | ---: | ---: |");
    for (row, addr) in [
        ("one replica, directly", a.running.addr),
        ("nginx, one replica", one.addr),
        ("nginx, two replicas", two.addr),
    ] {
        let tag = row.replace([' ', ','], "");
        let (rps, p50, p99) = load(addr, conns, secs, &agent, &tag).await;
        println!("| {row} | {rps:.0} | {p50:.2} | {p99:.2} |");
    }
}
