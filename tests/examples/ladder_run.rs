//! A fixed ladder run, for the README's figures: servers in this process with the ladder
//! on (one, or several replicas sharing one PostgreSQL database), hosted entrants only,
//! for a set time; prints ladder matches per minute, the share of the time the servers
//! spent waiting on the database (and PostgreSQL's own CPU), the leaderboard (Markdown)
//! read back over HTTP, and the consistency check.
//!
//!     cargo run --release -p integration --example ladder_run -- [--secs 60]
//!         [--concurrency 2] [--agents static,random,simple,smart_simple,smart_simple_nobomb]
//!         [--database postgres://USER@HOST/DB] [--replicas 1]
//!
//! With `--database postgres://...` (the database is used as given: start from an empty
//! one, e.g. `createdb`), `--replicas N` starts N servers on it.

use integration::TestServer;
use serde_json::Value;
use server::db::Location;
use std::time::{Duration, Instant};

fn arg(name: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
}

#[tokio::main]
async fn main() {
    let secs: f64 = arg("--secs").map_or(60.0, |s| s.parse().expect("--secs"));
    let concurrency: usize = arg("--concurrency").map_or(2, |s| s.parse().expect("--concurrency"));
    let agents: Vec<String> = arg("--agents")
        .unwrap_or_else(|| "static,random,simple,smart_simple,smart_simple_nobomb".into())
        .split(',')
        .map(str::to_string)
        .collect();
    let database: Option<Location> = arg("--database").map(|u| u.parse().expect("--database"));
    let replicas: usize = arg("--replicas").map_or(1, |s| s.parse().expect("--replicas"));
    assert!(
        replicas == 1 || matches!(database, Some(Location::Postgres(_))),
        "--replicas needs --database postgres://..."
    );
    let mut servers = Vec::new();
    for _ in 0..replicas {
        servers.push(
            TestServer::start_with(|c| {
                c.ladder_concurrency = concurrency;
                c.ladder_agents = agents.clone();
                if database.is_some() {
                    c.database = database.clone();
                }
            })
            .await,
        );
    }
    let s = &servers[0];
    let busy = |servers: &[TestServer]| -> f64 {
        servers
            .iter()
            .map(|s| s.running.state.db.busy().as_secs_f64())
            .sum()
    };
    let (busy0, pg0) = (busy(&servers), postgres_cpu_s());
    let t = Instant::now();
    tokio::time::sleep(Duration::from_secs_f64(secs)).await;
    let (waited, pg_cpu) = (busy(&servers) - busy0, postgres_cpu_s() - pg0);
    let l: Value = reqwest::get(s.url("/ladder"))
        .await
        .expect("GET /ladder")
        .json()
        .await
        .expect("JSON");
    let elapsed = t.elapsed().as_secs_f64();
    let n = l["matches"].as_u64().unwrap_or(0);
    println!(
        "{n} ladder matches in {elapsed:.1} s at concurrency {concurrency}: {:.0} matches/min",
        n as f64 * 60.0 / elapsed
    );
    println!(
        "{replicas} replica(s) on {}: database calls in flight {waited:.2} s of {:.1} s of \
         server time ({:.2}%); PostgreSQL's processes used {pg_cpu:.2} s of CPU ({:.2}% of \
         one core)",
        s.location(),
        elapsed * replicas as f64,
        100.0 * waited / (elapsed * replicas as f64),
        100.0 * pg_cpu / elapsed
    );
    println!();
    println!("| # | entrant | score | rating | uncertainty | games | wins | losses | ties |");
    println!("| ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |");
    for (i, e) in l["entrants"].as_array().into_iter().flatten().enumerate() {
        let f = |k: &str| e[k].as_f64().unwrap_or(0.0);
        println!(
            "| {} | {} | {:.2} | {:.2} | {:.2} | {} | {} | {} | {} |",
            i + 1,
            e["name"].as_str().unwrap_or("?"),
            f("score"),
            f("rating"),
            f("uncertainty"),
            e["games"],
            e["wins"],
            e["losses"],
            e["ties"]
        );
    }
    let checked = server::ladder::check::check_database(&s.location()).await;
    println!();
    println!("consistency check: {checked:?}");
    for s in servers {
        s.running.drain(Duration::from_secs(5)).await;
    }
}

/// The CPU seconds (user and system) used so far by every `postgres` process of this
/// machine (0 without any).
fn postgres_cpu_s() -> f64 {
    let ticks = 100.0; // USER_HZ on Linux
    let mut total = 0.0;
    for entry in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Ok(stat) = std::fs::read_to_string(entry.path().join("stat")) else {
            continue;
        };
        // pid (comm) state ...: the name is in parentheses, the fields after it.
        let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else {
            continue;
        };
        if &stat[open + 1..close] != "postgres" {
            continue;
        }
        let fields: Vec<&str> = stat[close + 2..].split(' ').collect();
        let f = |i: usize| {
            fields
                .get(i)
                .and_then(|v| v.parse::<f64>().ok())
                .unwrap_or(0.0)
        };
        // utime and stime are fields 14 and 15 of stat, 11 and 12 after the name.
        total += (f(11) + f(12)) / ticks;
    }
    total
}
