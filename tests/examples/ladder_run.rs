//! A fixed ladder run, for the README's figures: a server in this process with the ladder
//! on, hosted entrants only, for a set time; prints ladder matches per minute and the
//! leaderboard (Markdown), read back over HTTP.
//!
//!     cargo run --release -p integration --example ladder_run -- [--secs 60]
//!         [--concurrency 2] [--agents static,random,simple,smart_simple,smart_simple_nobomb]

use integration::TestServer;
use serde_json::Value;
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
    let s = TestServer::start_with(|c| {
        c.ladder_concurrency = concurrency;
        c.ladder_agents = agents.clone();
    })
    .await;
    let t = Instant::now();
    tokio::time::sleep(Duration::from_secs_f64(secs)).await;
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
    let checked = server::ladder::store::check_file(&s.dir.path().join("data/pommer.db"));
    println!();
    println!("consistency check: {checked:?}");
    s.running.shutdown();
}
