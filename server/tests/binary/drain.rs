//! The server binary sent SIGTERM while a match runs: it stops accepting, records the
//! match `aborted` once the drain's grace is over, closes its database (the write-ahead
//! log checkpointed) and exits 0, in bounded time.
//!
//! In the `server` package for `CARGO_BIN_EXE_server` (see `ladder_crash.rs`); the signal
//! is sent with `kill -TERM`, as a service manager or `docker stop` sends it.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

fn start(dir: &Path, addr: SocketAddr) -> Child {
    Command::new(env!("CARGO_BIN_EXE_server"))
        .args(["--bind", &addr.to_string(), "--drain-grace-s", "1"])
        .arg("--data-dir")
        .arg(dir.join("data"))
        .arg("--policies")
        .arg(dir.join("policies"))
        .env("POMMER_ADMIN_TOKEN", "drain-test")
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("the server starts")
}

/// One HTTP/1.1 request with `Connection: close`; the whole answer as text.
fn request(addr: SocketAddr, head: &str, body: &str) -> std::io::Result<String> {
    let mut tcp = TcpStream::connect(addr)?;
    tcp.set_read_timeout(Some(Duration::from_secs(10)))?;
    write!(
        tcp,
        "{head}\r\nhost: localhost\r\nconnection: close\r\ncontent-length: {}\r\n\r\n{body}",
        body.len()
    )?;
    let mut answer = String::new();
    tcp.read_to_string(&mut answer)?;
    Ok(answer)
}

/// Polls until the server answers `/healthz` (at most 30 s).
fn wait_ready(addr: SocketAddr, server: &mut Child) {
    let until = Instant::now() + Duration::from_secs(30);
    loop {
        if let Some(status) = server.try_wait().expect("try_wait") {
            panic!("the server exited: {status}");
        }
        if request(addr, "GET /healthz HTTP/1.1", "").is_ok_and(|a| a.contains(" 200 ")) {
            return;
        }
        assert!(Instant::now() < until, "the server did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn sigterm_drains_and_exits_zero_in_bounded_time() {
    let dir = tempfile::tempdir().expect("temp dir");
    let addr = SocketAddr::from(([127, 0, 0, 1], free_port()));
    let mut server = start(dir.path(), addr);
    wait_ready(addr, &mut server);
    // Four static agents at 100 ms a step: 80 s, far past the grace.
    let body = r#"{"seats": ["static", "static", "static", "static"], "step_ms": 100}"#;
    let head = "POST /matches HTTP/1.1\r\nauthorization: Bearer drain-test\r\n\
                content-type: application/json";
    let answer = request(addr, head, body).expect("POST /matches");
    assert!(answer.contains(" 201 "), "{answer}");
    let json = &answer[answer.find("\r\n\r\n").expect("a body") + 4..];
    let created: serde_json::Value = serde_json::from_str(json).expect("JSON");
    let id = created["id"].as_str().expect("an id").to_string();

    let sent = Instant::now();
    let killed = Command::new("kill")
        .args(["-TERM", &server.id().to_string()])
        .status()
        .expect("kill -TERM");
    assert!(killed.success());
    let status = loop {
        if let Some(status) = server.try_wait().expect("try_wait") {
            break status;
        }
        if sent.elapsed() > Duration::from_secs(15) {
            let _ = server.kill();
            panic!("the server did not exit within 15 s of SIGTERM");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let took = sent.elapsed();
    assert!(status.success(), "exit status {status}");
    // The grace (1 s) waited for, then a bounded rest.
    assert!(
        took >= Duration::from_secs(1) && took < Duration::from_secs(8),
        "{took:?}"
    );
    assert!(
        TcpStream::connect(addr).is_err(),
        "something still listens on the port"
    );
    let data = dir.path().join("data");
    let wal = data.join("pommer.db-wal");
    assert!(
        !wal.exists() || std::fs::metadata(&wal).expect("wal").len() == 0,
        "the write-ahead log was left"
    );
    let conn = rusqlite::Connection::open_with_flags(
        data.join("pommer.db"),
        rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY,
    )
    .expect("the database");
    let recorded: String = conn
        .query_row("SELECT status FROM matches WHERE id = ?1", [&id], |r| {
            r.get(0)
        })
        .expect("the match's row");
    assert_eq!(recorded, "aborted");
}
