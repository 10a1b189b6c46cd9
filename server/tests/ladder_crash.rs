//! The server killed with SIGKILL during ladder play, then restarted on the same data:
//! no finished match is lost, the ratings agree with the matches recorded (each result's
//! rating change is in the transaction that records it), and the ladder goes on.
//!
//! This test lives in the `server` package so that Cargo builds the `server` binary before
//! it runs and gives its path (`CARGO_BIN_EXE_server`), in `cargo test --release
//! --workspace` as in `cargo test -p server`. The server is a real child process killed
//! with SIGKILL (`Child::kill`) while two ladder matches at a time finish back to back: a
//! real crash, possibly in the middle of a transaction, which an in-process server on a
//! dropped runtime could not give (its threads would finish their SQLite calls).

use server::ladder::store::{check_file, Checked};
use std::net::TcpListener;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

fn start(dir: &Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_server"))
        .args([
            "--bind",
            &format!("127.0.0.1:{}", free_port()),
            "--data-dir",
            &dir.join("data").display().to_string(),
            "--policies",
            &dir.join("policies").display().to_string(),
            "--ladder-concurrency",
            "2",
            "--ladder-agents",
            "static,simple,smart_simple",
        ])
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("the server starts")
}

/// Polls the database (read-only, while the server runs) until `at_least` ladder matches
/// are recorded; every look must find the ratings consistent.
fn wait_for(db: &Path, at_least: u64, server: &mut Child) -> Checked {
    let until = Instant::now() + Duration::from_secs(40);
    loop {
        if let Some(status) = server.try_wait().expect("try_wait") {
            panic!("the server exited: {status}");
        }
        if db.exists() {
            match check_file(db) {
                Ok(c) if c.matches >= at_least => return c,
                Ok(_) => {}
                // The schema may not be made yet right after the start.
                Err(e) if e.contains("no such table") => {}
                Err(e) => panic!("inconsistent while running: {e}"),
            }
        }
        assert!(
            Instant::now() < until,
            "fewer than {at_least} ladder matches in time"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn sigkill_during_ladder_play_loses_no_match_and_leaves_ratings_consistent() {
    let dir = tempfile::tempdir().expect("temp dir");
    let db = dir.path().join("data/pommer.db");
    let mut recorded = 0u64;
    for round in 0..3u64 {
        let mut server = start(dir.path());
        let seen = wait_for(&db, recorded + 15, &mut server);
        // Kill at an arbitrary moment of play: matches finish every few milliseconds.
        std::thread::sleep(Duration::from_millis(7 * round + 3));
        server.kill().expect("SIGKILL");
        server.wait().expect("reaped");
        let after = check_file(&db).unwrap_or_else(|e| panic!("round {round}: {e}"));
        assert!(
            after.matches >= seen.matches,
            "round {round}: {} matches before the kill, {} after",
            seen.matches,
            after.matches
        );
        assert_eq!(after.entrants, 3);
        eprintln!(
            "round {round}: {} ladder matches seen running, {} recorded after the kill",
            seen.matches, after.matches
        );
        recorded = after.matches;
    }
    // A last start: it marks the matches that were running as aborted and goes on.
    let mut server = start(dir.path());
    let last = wait_for(&db, recorded + 5, &mut server);
    server.kill().expect("SIGKILL");
    server.wait().expect("reaped");
    assert!(last.matches >= recorded + 5);
    check_file(&db).expect("consistent at the end");
}
