//! The listening socket against abusive clients, on a real loopback port: request heads
//! that never end, thousands of half-open connections, the caps on connections per IP
//! address and in all, TLS (HTTPS and `wss://`), and draining a server with matches running.

use integration::ws_client::{Client, Move};
use integration::TestServer;
use rustls::pki_types::{CertificateDer, ServerName};
use serde_json::{json, Value};
use std::net::SocketAddr;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::net::{TcpSocket, TcpStream};
use tokio_rustls::TlsConnector;

/// A TCP connection to `addr` from loopback address `from` (127.0.0.x).
async fn connect_from(from: [u8; 4], addr: SocketAddr) -> TcpStream {
    let socket = TcpSocket::new_v4().expect("a socket");
    socket
        .bind(SocketAddr::from((from, 0)))
        .unwrap_or_else(|e| panic!("bind {from:?}: {e}"));
    socket.connect(addr).await.expect("connect")
}

/// Everything the server sends until it closes (at most `within`; `None` if it does not
/// close in time).
async fn read_until_closed(io: &mut (impl AsyncRead + Unpin), within: Duration) -> Option<Vec<u8>> {
    let mut out = Vec::new();
    match tokio::time::timeout(within, io.read_to_end(&mut out)).await {
        Ok(Ok(_)) => Some(out),
        // A reset after the answer counts as closed.
        Ok(Err(_)) => Some(out),
        Err(_) => None,
    }
}

/// An HTTP response: status, head lines (lowercase), body.
struct Answer {
    status: u16,
    head: Vec<String>,
    body: String,
}

impl Answer {
    fn parse(raw: &[u8]) -> Answer {
        let text = String::from_utf8_lossy(raw);
        let (head, body) = text
            .split_once("\r\n\r\n")
            .unwrap_or_else(|| panic!("not an HTTP response: {text:?}"));
        let mut lines = head.lines();
        let status = lines
            .next()
            .and_then(|l| l.split(' ').nth(1))
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("no status line: {text:?}"));
        Answer {
            status,
            head: lines.map(str::to_ascii_lowercase).collect(),
            body: body.to_string(),
        }
    }

    fn json(&self) -> Value {
        serde_json::from_str(&self.body).unwrap_or_else(|e| panic!("{:?}: {e}", self.body))
    }
}

/// `GET path` with `Connection: close` on `io`: the answer.
async fn get_closing(io: &mut (impl AsyncRead + AsyncWrite + Unpin), path: &str) -> Answer {
    let request = format!("GET {path} HTTP/1.1\r\nhost: localhost\r\nconnection: close\r\n\r\n");
    io.write_all(request.as_bytes()).await.expect("send");
    let raw = read_until_closed(io, Duration::from_secs(10))
        .await
        .expect("the server answers and closes");
    Answer::parse(&raw)
}

/// Polls until the server counts `n` open connections (at most 10 s).
async fn wait_open(s: &TestServer, n: usize) {
    let until = Instant::now() + Duration::from_secs(10);
    while s.running.listen.open_connections() != n {
        assert!(
            Instant::now() < until,
            "{} connections open, expected {n}",
            s.running.listen.open_connections()
        );
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

/// Checks a refusal: the status, `Retry-After: 1`, JSON naming `quota`, and the close.
fn assert_refused(raw: &[u8], status: u16, quota: &str) {
    let a = Answer::parse(raw);
    assert_eq!(a.status, status, "{}", a.body);
    assert!(
        a.head.contains(&"retry-after: 1".to_string()),
        "{:?}",
        a.head
    );
    assert!(
        a.head
            .contains(&"content-type: application/json".to_string()),
        "{:?}",
        a.head
    );
    let body = a.json();
    assert_eq!(body["quota"], quota, "{body}");
    assert!(
        body["error"].as_str().is_some_and(|e| !e.is_empty()),
        "{body}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_request_head_not_sent_in_time_is_closed_also_when_idle() {
    let s = TestServer::start_with(|c| c.header_read_timeout_ms = 300).await;
    let addr = s.running.addr;
    // Half a head.
    let mut half = TcpStream::connect(addr).await.unwrap();
    half.write_all(b"GET /healthz HTTP/1.1\r\nhost: x\r\n")
        .await
        .unwrap();
    // Nothing at all.
    let mut silent = TcpStream::connect(addr).await.unwrap();
    // One whole request answered, then nothing (kept alive, idle).
    let mut idle = TcpStream::connect(addr).await.unwrap();
    idle.write_all(b"GET /healthz HTTP/1.1\r\nhost: x\r\n\r\n")
        .await
        .unwrap();
    let mut buf = [0u8; 512];
    let n = idle.read(&mut buf).await.unwrap();
    assert!(buf[..n].starts_with(b"HTTP/1.1 200"), "{:?}", &buf[..n]);
    let started = Instant::now();
    for (what, io) in [
        ("half", &mut half),
        ("silent", &mut silent),
        ("idle", &mut idle),
    ] {
        let rest = read_until_closed(io, Duration::from_secs(5)).await;
        assert!(
            rest.is_some(),
            "the {what} connection is still open after 5 s"
        );
        assert!(
            !String::from_utf8_lossy(&rest.unwrap()).contains("200 OK"),
            "{what}: answered"
        );
    }
    // Each closed within a moment of the timeout, not before (the idle one was answered
    // a moment before `started`, so its timeout may end a bit earlier).
    assert!(started.elapsed() < Duration::from_secs(3));
    let timed_out = s
        .running
        .state
        .metrics
        .counter("connections_timed_out_total", "phase=\"header\"");
    assert_eq!(timed_out, 3);
    // A client that sends its head in time is served.
    let mut ok = TcpStream::connect(addr).await.unwrap();
    assert_eq!(get_closing(&mut ok, "/healthz").await.status, 200);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn thousands_of_half_open_connections_do_not_stop_healthz() {
    const SOURCES: u8 = 8;
    const PER_SOURCE: usize = 220;
    let total = SOURCES as usize * PER_SOURCE;
    let limit = integration::raise_fd_limit();
    assert!(
        limit > 2 * total as u64 + 200,
        "open-file limit {limit}: run with `ulimit -n 8192`"
    );
    let s = TestServer::start().await;
    let addr = s.running.addr;
    let mut tasks = Vec::new();
    for source in 0..SOURCES {
        tasks.push(tokio::spawn(async move {
            let mut held = Vec::with_capacity(PER_SOURCE);
            for _ in 0..PER_SOURCE {
                let mut tcp = connect_from([127, 0, 0, 2 + source], addr).await;
                tcp.write_all(b"GET /healthz HTTP/1.1\r\nhost: x\r\n")
                    .await
                    .unwrap();
                held.push(tcp);
            }
            held
        }));
    }
    let mut held = Vec::new();
    for t in tasks {
        held.extend(t.await.unwrap());
    }
    wait_open(&s, total).await;
    let client = reqwest::Client::new();
    let mut slowest = Duration::ZERO;
    for _ in 0..50 {
        let t = Instant::now();
        let r = tokio::time::timeout(Duration::from_secs(5), client.get(s.url("/healthz")).send())
            .await
            .expect("/healthz answers within 5 s")
            .unwrap();
        assert_eq!(r.status(), 200);
        slowest = slowest.max(t.elapsed());
    }
    assert!(
        slowest < Duration::from_millis(500),
        "slowest /healthz {slowest:?} beside {total} half-open connections"
    );
    // Still held: the point was made with all of them open.
    assert!(s.running.listen.open_connections() > total);
    drop(held);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_per_ip_cap_answers_429_and_frees_places_as_connections_close() {
    let s = TestServer::start_with(|c| {
        c.max_connections_per_ip = 4;
        c.header_read_timeout_ms = 30_000;
    })
    .await;
    let addr = s.running.addr;
    // Three idle connections and a WebSocket, all from 127.0.0.1.
    let mut idle = Vec::new();
    for _ in 0..3 {
        idle.push(connect_from([127, 0, 0, 1], addr).await);
    }
    let mut ws = Client::connect(&s.ws_url()).await;
    assert_eq!(ws.check().await["intent"], 10);
    wait_open(&s, 4).await;
    // The fifth is answered at once, without a request.
    let mut fifth = connect_from([127, 0, 0, 1], addr).await;
    let raw = read_until_closed(&mut fifth, Duration::from_secs(2))
        .await
        .expect("answered and closed at once");
    assert_refused(&raw, 429, "connections_per_ip");
    // Also when the client sent its request first.
    let mut eager = connect_from([127, 0, 0, 1], addr).await;
    let a = get_closing(&mut eager, "/healthz").await;
    assert_eq!(a.status, 429, "{}", a.body);
    // Another address is not held back.
    let mut other = connect_from([127, 0, 0, 2], addr).await;
    assert_eq!(get_closing(&mut other, "/healthz").await.status, 200);
    // Closing the idle ones frees their places; the WebSocket keeps its own.
    drop(idle);
    wait_open(&s, 1).await;
    let mut again = Vec::new();
    for _ in 0..3 {
        again.push(connect_from([127, 0, 0, 1], addr).await);
    }
    wait_open(&s, 4).await;
    let mut over = connect_from([127, 0, 0, 1], addr).await;
    let raw = read_until_closed(&mut over, Duration::from_secs(2))
        .await
        .unwrap();
    assert_refused(&raw, 429, "connections_per_ip");
    // The upgraded connection's place is freed when it closes.
    drop(ws);
    wait_open(&s, 3).await;
    let mut last = connect_from([127, 0, 0, 1], addr).await;
    assert_eq!(get_closing(&mut last, "/healthz").await.status, 200);
    let refused = s
        .running
        .state
        .metrics
        .counter("connections_refused_total", "quota=\"connections_per_ip\"");
    assert_eq!(refused, 3);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_total_cap_answers_503() {
    let s = TestServer::start_with(|c| {
        c.max_connections = 3;
        c.header_read_timeout_ms = 30_000;
    })
    .await;
    let addr = s.running.addr;
    let mut held = Vec::new();
    for i in 0..3 {
        held.push(connect_from([127, 0, 0, 2 + i], addr).await);
    }
    wait_open(&s, 3).await;
    let mut fourth = connect_from([127, 0, 0, 9], addr).await;
    let raw = read_until_closed(&mut fourth, Duration::from_secs(2))
        .await
        .expect("answered and closed at once");
    assert_refused(&raw, 503, "connections");
    held.pop();
    wait_open(&s, 2).await;
    let mut fits = connect_from([127, 0, 0, 9], addr).await;
    assert_eq!(get_closing(&mut fits, "/healthz").await.status, 200);
}

/// A self-signed certificate for `localhost` written as PEM files into `dir`; its DER.
fn make_cert(dir: &Path) -> CertificateDer<'static> {
    let made =
        rcgen::generate_simple_self_signed(vec!["localhost".to_string()]).expect("a certificate");
    std::fs::write(dir.join("cert.pem"), made.cert.pem()).unwrap();
    std::fs::write(dir.join("key.pem"), made.signing_key.serialize_pem()).unwrap();
    made.cert.der().clone()
}

/// A TLS client trusting `cert` only, with the ring provider.
fn connector(cert: CertificateDer<'static>) -> TlsConnector {
    let mut roots = rustls::RootCertStore::empty();
    roots.add(cert).unwrap();
    #[allow(deprecated)] // ring lacks post-quantum key exchange; the server offers ring's.
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let config = rustls::ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .unwrap()
        .with_root_certificates(roots)
        .with_no_client_auth();
    TlsConnector::from(Arc::new(config))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tls_serves_https_and_wss() {
    let certs = tempfile::tempdir().unwrap();
    let cert = make_cert(certs.path());
    let s = TestServer::start_with(|c| {
        c.tls_cert = Some(certs.path().join("cert.pem"));
        c.tls_key = Some(certs.path().join("key.pem"));
        c.header_read_timeout_ms = 1_000;
    })
    .await;
    let addr = s.running.addr;
    // A client that never starts its handshake is closed after the header timeout.
    let mut silent = TcpStream::connect(addr).await.unwrap();
    let tls = connector(cert);
    let name = ServerName::try_from("localhost").unwrap();
    // HTTPS.
    let tcp = TcpStream::connect(addr).await.unwrap();
    let mut https = tls.connect(name.clone(), tcp).await.expect("TLS handshake");
    let a = get_closing(&mut https, "/healthz").await;
    assert_eq!(a.status, 200, "{}", a.body);
    // wss://: a player joins a room.
    let tcp = TcpStream::connect(addr).await.unwrap();
    let stream = tls.connect(name, tcp).await.expect("TLS handshake");
    let url = format!("wss://localhost:{}/", addr.port());
    let (mut ws, _) = tokio_tungstenite::client_async(url, stream)
        .await
        .expect("a WebSocket over TLS");
    use futures_util::{SinkExt, StreamExt};
    let join = json!({"intent": 3, "room": "tls-room"}).to_string();
    ws.send(tokio_tungstenite::tungstenite::Message::text(join))
        .await
        .unwrap();
    let reply = tokio::time::timeout(Duration::from_secs(5), ws.next())
        .await
        .expect("a reply")
        .unwrap()
        .unwrap();
    let reply: Value = serde_json::from_str(reply.to_text().unwrap()).unwrap();
    assert_eq!(reply["intent"], 13, "{reply}");
    // Plain HTTP on the TLS port gets no answer.
    let mut plain = TcpStream::connect(addr).await.unwrap();
    plain
        .write_all(b"GET /healthz HTTP/1.1\r\nhost: x\r\nconnection: close\r\n\r\n")
        .await
        .unwrap();
    let raw = read_until_closed(&mut plain, Duration::from_secs(5))
        .await
        .unwrap();
    assert!(!String::from_utf8_lossy(&raw).contains("200"), "{raw:?}");
    let closed = read_until_closed(&mut silent, Duration::from_secs(5)).await;
    assert_eq!(closed, Some(Vec::new()), "the silent client is still open");
    let timed_out = s
        .running
        .state
        .metrics
        .counter("connections_timed_out_total", "phase=\"tls_handshake\"");
    assert_eq!(timed_out, 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_tls_files_are_a_clear_start_error() {
    let dir = tempfile::tempdir().unwrap();
    make_cert(dir.path());
    std::fs::write(dir.path().join("junk.pem"), "not a certificate").unwrap();
    let cases: [(Option<&str>, Option<&str>, &str); 4] = [
        (Some("cert.pem"), None, "--tls-cert needs --tls-key"),
        (Some("missing.pem"), Some("key.pem"), "missing.pem"),
        (Some("junk.pem"), Some("key.pem"), "no PEM certificate"),
        (Some("cert.pem"), Some("cert.pem"), "no PEM private key"),
    ];
    for (cert, key, says) in cases {
        let mut config = server::ServerConfig::for_tests(dir.path());
        config.tls_cert = cert.map(|c| dir.path().join(c));
        config.tls_key = key.map(|k| dir.path().join(k));
        let e = match server::app::start(config).await {
            Ok(_) => panic!("{cert:?} {key:?}: started"),
            Err(e) => format!("{e:#}"),
        };
        assert!(e.contains(says), "{cert:?} {key:?}: {e}");
    }
}

/// `POST /matches` as the operator (no quotas): the new match's id.
async fn create_match(s: &TestServer, step_ms: u64) -> String {
    let r = reqwest::Client::new()
        .post(s.url("/matches"))
        .bearer_auth("drain-test")
        .json(&json!({"seats": ["static", "static", "static", "static"], "step_ms": step_ms}))
        .send()
        .await
        .expect("POST /matches");
    let status = r.status().as_u16();
    let v: Value = r.json().await.unwrap();
    assert_eq!(status, 201, "{v}");
    assert_eq!(v["status"], "running", "{v}");
    v["id"].as_str().unwrap().to_string()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn drain_finishes_what_can_finish_aborts_the_rest_and_refuses_connections() {
    let s = TestServer::start_with(|c| c.admin_token = Some("drain-test".into())).await;
    // Four static agents never die: 800 steps, ~1 s at 1 ms a step, 80 s at 100 ms.
    let mut fast = Vec::new();
    for _ in 0..2 {
        fast.push(create_match(&s, 1).await);
    }
    let mut slow = Vec::new();
    for _ in 0..3 {
        slow.push(create_match(&s, 100).await);
    }
    // A remote player that never answers: 800 steps of 100 ms deadlines.
    let mut player = Client::connect(&s.ws_url()).await;
    assert_eq!(player.join(Some("vs:static")).await["intent"], 13);
    slow.push(player.wait_start().await);
    let played = tokio::spawn(async move { player.play(|_| Move::Silent).await });
    let TestServer { running, dir } = s;
    let addr = running.addr;
    let grace = Duration::from_secs(4);
    let drain = tokio::spawn(running.drain(grace));
    // New connections are refused while the drain waits for the matches.
    let until = Instant::now() + Duration::from_secs(2);
    while TcpStream::connect(addr).await.is_ok() {
        assert!(Instant::now() < until, "still accepting 2 s into the drain");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    assert!(
        !drain.is_finished(),
        "the drain did not wait for the matches"
    );
    let report = tokio::time::timeout(grace + Duration::from_secs(10), drain)
        .await
        .expect("the drain ends")
        .unwrap();
    assert_eq!((report.finished, report.aborted), (2, 4), "{report:?}");
    assert!(report.took >= grace && report.took < grace + Duration::from_secs(6));
    // The player was told the match ended.
    let end = tokio::time::timeout(Duration::from_secs(5), played)
        .await
        .expect("the player hears the end")
        .unwrap();
    assert!(end.end_text.is_some(), "{end:?}");
    // The database, closed by the drain: its log checkpointed, each match as it ended.
    let db = dir.path().join("data/pommer.db");
    let wal = dir.path().join("data/pommer.db-wal");
    assert!(
        !wal.exists() || std::fs::metadata(&wal).unwrap().len() == 0,
        "the WAL is left"
    );
    let conn =
        rusqlite::Connection::open_with_flags(&db, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)
            .unwrap();
    let status = |id: &str| -> String {
        conn.query_row("SELECT status FROM matches WHERE id = ?1", [id], |r| {
            r.get(0)
        })
        .unwrap()
    };
    for id in &fast {
        assert_eq!(status(id), "finished", "{id}");
    }
    for id in &slow {
        assert_eq!(status(id), "aborted", "{id}");
    }
}
