//! Time to drain on SIGTERM: the server binary with N running matches (four hosted static
//! agents each, `step_ms` apart: 800 steps) is sent SIGTERM; the time until it exits, and
//! how its matches were recorded (finished within the grace, or aborted).
//!
//!     cargo build --release --workspace --tests
//!     cargo run --release -p integration --example drain_time -- [--matches 16]
//!         [--step-ms 100] [--grace-s 2] [--server-bin target/release/server]
//!
//! With `--step-ms 100` the matches outlast any short grace (80 s each): the time is the
//! grace plus what aborting and closing take. With `--step-ms 2` (about 2 s each) they
//! finish within a grace of 30 s, and the time is what was left of them.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

struct Args {
    matches: usize,
    step_ms: u64,
    grace_s: u64,
    server_bin: PathBuf,
}

fn args() -> Args {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut a = Args {
        matches: 16,
        step_ms: 100,
        grace_s: 2,
        server_bin: root.join("target/release/server"),
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().unwrap_or_else(|| panic!("{flag} needs a value"));
        match flag.as_str() {
            "--matches" => a.matches = value().parse().expect("a count"),
            "--step-ms" => a.step_ms = value().parse().expect("milliseconds"),
            "--grace-s" => a.grace_s = value().parse().expect("seconds"),
            "--server-bin" => a.server_bin = value().into(),
            other => panic!("unknown flag {other}"),
        }
    }
    a
}

/// One HTTP/1.1 request with `Connection: close`; the whole answer.
fn request(addr: SocketAddr, head: &str, body: &str) -> std::io::Result<String> {
    let mut tcp = TcpStream::connect(addr)?;
    tcp.set_read_timeout(Some(Duration::from_secs(10)))?;
    write!(
        tcp,
        "{head}\r\nhost: localhost\r\nauthorization: Bearer drain\r\nconnection: close\r\n\
         content-type: application/json\r\ncontent-length: {}\r\n\r\n{body}",
        body.len()
    )?;
    let mut answer = String::new();
    tcp.read_to_string(&mut answer)?;
    Ok(answer)
}

fn main() {
    let a = args();
    assert!(
        a.server_bin.exists(),
        "{}: build it with `cargo build --release --workspace --tests`",
        a.server_bin.display()
    );
    let tmp = tempfile::tempdir().expect("temp dir");
    let port = TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port();
    let addr = SocketAddr::from(([127, 0, 0, 1], port));
    let mut server = Command::new(&a.server_bin)
        .args(["--bind", &addr.to_string()])
        .args(["--drain-grace-s", &a.grace_s.to_string()])
        .args(["--max-matches", &(a.matches + 8).to_string()])
        .arg("--data-dir")
        .arg(tmp.path().join("data"))
        .arg("--policies")
        .arg(tmp.path().join("policies"))
        .env("POMMER_ADMIN_TOKEN", "drain")
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("the server starts");
    let until = Instant::now() + Duration::from_secs(30);
    while !request(addr, "GET /healthz HTTP/1.1", "").is_ok_and(|r| r.contains(" 200 ")) {
        assert!(Instant::now() < until, "the server did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
    let body = format!(
        r#"{{"seats": ["static", "static", "static", "static"], "step_ms": {}}}"#,
        a.step_ms
    );
    for _ in 0..a.matches {
        let r = request(addr, "POST /matches HTTP/1.1", &body).expect("POST /matches");
        assert!(r.contains(" 201 "), "{r}");
    }
    // Let every match get going.
    std::thread::sleep(Duration::from_millis(200));
    let sent = Instant::now();
    let killed = Command::new("kill")
        .args(["-TERM", &server.id().to_string()])
        .status()
        .expect("kill -TERM");
    assert!(killed.success());
    let status = server.wait().expect("wait");
    let took = sent.elapsed();
    let conn = rusqlite::Connection::open(tmp.path().join("data/pommer.db")).expect("the db");
    let count = |s: &str| -> i64 {
        conn.query_row("SELECT COUNT(*) FROM matches WHERE status = ?1", [s], |r| {
            r.get(0)
        })
        .expect("a count")
    };
    println!(
        "{} matches at {} ms a step, grace {} s: SIGTERM to exit {:.3} s ({status}); \
         finished {}, aborted {}",
        a.matches,
        a.step_ms,
        a.grace_s,
        took.as_secs_f64(),
        count("finished"),
        count("aborted"),
    );
}
