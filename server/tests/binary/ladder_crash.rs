//! A server killed with SIGKILL during ladder play, then restarted on the same database: no
//! finished match is lost, the ratings agree with the matches recorded (each result's
//! rating change is in the transaction that records it), and the ladder goes on. On
//! SQLite one server; on PostgreSQL two replicas, one killed while the other keeps playing.
//!
//! This test lives in the `server` package so that Cargo builds the `server` binary before
//! it runs and gives its path (`CARGO_BIN_EXE_server`), in `cargo test --release
//! --workspace` as in `cargo test -p server`. The server is a real child process killed
//! with SIGKILL (`Child::kill`) while ladder matches finish back to back: a real crash,
//! possibly in the middle of a transaction, which an in-process server on a dropped
//! runtime could not give (its threads would finish their database calls).

use server::db::Location;
use server::ladder::check::{check_database, Checked};
use std::net::TcpListener;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The hosted entrants: five, so that two matches can run at once (an entrant plays one
/// match at a time, on any replica).
const AGENTS: &str = "static,random,simple,smart_simple,smart_simple_nobomb";

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

fn url(at: &Location) -> String {
    match at {
        Location::Sqlite(p) => format!("sqlite://{}", p.display()),
        Location::Postgres(u) => u.clone(),
    }
}

/// Starts replica `name` on `at`, running `concurrency` ladder matches at once.
fn start(dir: &Path, at: &Location, name: &str, concurrency: usize) -> Child {
    Command::new(env!("CARGO_BIN_EXE_server"))
        .args([
            "--bind",
            &format!("127.0.0.1:{}", free_port()),
            "--data-dir",
            &dir.join(name).display().to_string(),
            "--database",
            &url(at),
            "--replica",
            name,
            "--policies",
            &dir.join("policies").display().to_string(),
            "--ladder-concurrency",
            &concurrency.to_string(),
            "--ladder-agents",
            AGENTS,
        ])
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("the server starts")
}

/// Polls the database (while the servers run) until `at_least` ladder matches are
/// recorded; every look must find the ratings consistent.
async fn wait_for(at: &Location, at_least: u64, servers: &mut [&mut Child]) -> Checked {
    let until = Instant::now() + Duration::from_secs(60);
    loop {
        for s in servers.iter_mut() {
            if let Some(status) = s.try_wait().expect("try_wait") {
                panic!("a server exited: {status}");
            }
        }
        match check_database(at).await {
            Ok(c) if c.matches >= at_least => return c,
            Ok(_) => {}
            // The schema may not be made yet right after the start.
            Err(e) if e.contains("no such table") || e.contains("does not exist") => {}
            Err(e) => panic!("inconsistent while running: {e}"),
        }
        assert!(
            Instant::now() < until,
            "fewer than {at_least} ladder matches in time"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

fn kill(server: &mut Child) {
    server.kill().expect("SIGKILL");
    server.wait().expect("reaped");
}

/// Three rounds of: play, SIGKILL the first replica at an arbitrary moment, check, (with a
/// second replica: it plays on alone meanwhile), restart it; then a last check. Two
/// replicas run one match each at a time, so that the entrants the killed one had booked
/// (freed when it restarts, or after `REPLICA_TIMEOUT_MS`) leave the other enough to play.
async fn sigkill_rounds(at: Location, replicas: usize) {
    let dir = tempfile::tempdir().expect("temp dir");
    let concurrency = if replicas == 2 { 1 } else { 2 };
    let mut first = start(dir.path(), &at, "r0", concurrency);
    let mut second = (replicas == 2).then(|| start(dir.path(), &at, "r1", concurrency));
    let mut recorded = 0u64;
    for round in 0..3u64 {
        let seen = {
            let mut running: Vec<&mut Child> = vec![&mut first];
            running.extend(second.as_mut());
            wait_for(&at, recorded + 15, &mut running).await
        };
        // Kill at an arbitrary moment of play: matches finish every few milliseconds.
        tokio::time::sleep(Duration::from_millis(7 * round + 3)).await;
        kill(&mut first);
        let after = check_database(&at)
            .await
            .unwrap_or_else(|e| panic!("round {round}: {e}"));
        assert!(
            after.matches >= seen.matches,
            "round {round}: {} matches before the kill, {} after",
            seen.matches,
            after.matches
        );
        assert_eq!(after.entrants, 5);
        recorded = after.matches;
        if let Some(other) = second.as_mut() {
            // The other replica keeps playing while the first is down.
            let alone = wait_for(&at, recorded + 5, &mut [other]).await;
            eprintln!(
                "round {round}: {} matches at the kill, {} more played by the other replica alone",
                after.matches,
                alone.matches - after.matches
            );
            recorded = alone.matches;
        } else {
            eprintln!(
                "round {round}: {} ladder matches seen running, {} recorded after the kill",
                seen.matches, after.matches
            );
        }
        // A restart under the same name marks what it ran as aborted and goes on.
        first = start(dir.path(), &at, "r0", concurrency);
    }
    let last = {
        let mut running: Vec<&mut Child> = vec![&mut first];
        running.extend(second.as_mut());
        wait_for(&at, recorded + 5, &mut running).await
    };
    kill(&mut first);
    if let Some(mut s) = second {
        kill(&mut s);
    }
    assert!(last.matches >= recorded + 5);
    let end = check_database(&at).await.expect("consistent at the end");
    eprintln!(
        "consistent at the end: {} matches, {} entrants",
        end.matches, end.entrants
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigkill_during_ladder_play_on_sqlite_loses_no_match_and_leaves_ratings_consistent() {
    let dir = tempfile::tempdir().expect("temp dir");
    sigkill_rounds(Location::Sqlite(dir.path().join("pommer.db")), 1).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigkill_of_one_of_two_postgres_replicas_leaves_the_other_playing_and_ratings_consistent() {
    let admin = server::db::postgres::test_admin_url();
    let url = server::db::postgres::scratch_database(&admin)
        .await
        .expect("a scratch database");
    sigkill_rounds(Location::Postgres(url), 2).await;
}
