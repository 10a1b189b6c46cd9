//! What idle WebSocket connections cost the server: starts the real server binary, opens
//! many connections to `ws://ADDR/` from several loopback source addresses, and reads the
//! server's resident memory (`VmRSS` of `/proc/PID/status`) at start, with all of them
//! open, and a few seconds after they all closed.
//!
//!     cargo build --release --workspace --bins --examples
//!     target/release/examples/ws_idle [--conns 10000] [--mode idle|waiting|both]
//!         [--server target/release/server] [--sources 20] [--settle-s 8]
//!
//! `--sources N` spreads the connections over N loopback addresses (127.0.0.1 to
//! 127.0.0.250, then 127.0.1.1, ...), to stay under per-address caps the server has no
//! flag to raise.
//!
//! `idle` connections send nothing (the server runs with a join timeout longer than the
//! run); `waiting` ones each join a named room (three to a room, so that no match starts)
//! and wait there. Each mode gets a server of its own. The server is started through
//! `sh -c 'ulimit -n N; exec ...'` so that it may hold the connections, and this process
//! raises its own open-file limit to its hard limit. Flags that raise the server's
//! connection caps are passed when its `--help` lists them.
//!
//! On the development machine (2 cores), 10,000 connections: before the server's small
//! buffers and `malloc_trim`, RSS 13 → 1,412 MB idle (140 KB each), 62 MB 8 s after they
//! closed; waiting in rooms 1,389 MB, then 768 MB kept. After: 16 → 106 MB idle (9.0 KB
//! each), 17 MB after; waiting 109 MB, 19 MB after.

use futures_util::{stream, SinkExt, StreamExt};
use std::net::{Ipv4Addr, SocketAddr};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use tokio::net::TcpSocket;
use tokio_tungstenite::tungstenite::protocol::WebSocketConfig;
use tokio_tungstenite::tungstenite::Message;

struct Args {
    conns: usize,
    modes: Vec<&'static str>,
    server: String,
    sources: u32,
    settle: Duration,
}

fn args() -> Args {
    let mut a = Args {
        conns: 10_000,
        modes: vec!["idle", "waiting"],
        server: "target/release/server".into(),
        sources: 20,
        settle: Duration::from_secs(8),
    };
    let mut it = std::env::args().skip(1).filter(|s| s != "--");
    while let Some(flag) = it.next() {
        let value = it.next().unwrap_or_else(|| panic!("{flag} needs a value"));
        let number = || -> u64 {
            value
                .parse()
                .unwrap_or_else(|_| panic!("{flag} needs a number"))
        };
        match flag.as_str() {
            "--conns" => a.conns = number() as usize,
            "--sources" => a.sources = number().clamp(1, 250 * 256) as u32,
            "--settle-s" => a.settle = Duration::from_secs(number()),
            "--server" => a.server = value.clone(),
            "--mode" => {
                a.modes = match value.as_str() {
                    "idle" => vec!["idle"],
                    "waiting" => vec!["waiting"],
                    "both" => vec!["idle", "waiting"],
                    other => panic!("--mode {other}: expected idle, waiting or both"),
                }
            }
            other => panic!("unknown flag {other}"),
        }
    }
    a
}

/// The server process, killed when dropped.
struct Server {
    child: Child,
    addr: SocketAddr,
    _dir: tempfile::TempDir,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// `VmRSS` of process `pid`, in MB (10^6 bytes).
fn rss_mb(pid: u32) -> f64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    let kb: f64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.0);
    kb * 1024.0 / 1e6
}

/// Starts the server binary on a free loopback port, its open-file limit `nofile`, with a
/// join timeout longer than any run and its connection caps above `conns`.
fn start_server(a: &Args, nofile: u64) -> Server {
    let help = Command::new(&a.server)
        .arg("--help")
        .output()
        .unwrap_or_else(|e| panic!("{}: {e} (build it with cargo build --release)", a.server));
    let help = String::from_utf8_lossy(&help.stdout).into_owned();
    let dir = tempfile::tempdir().expect("temp dir");
    let policies = dir.path().join("policies");
    std::fs::create_dir_all(&policies).expect("policies dir");
    let many = (2 * a.conns).to_string();
    let mut flags: Vec<String> = vec![
        "--bind".into(),
        "127.0.0.1:0".into(),
        "--data-dir".into(),
        dir.path().join("data").display().to_string(),
        "--policies".into(),
        policies.display().to_string(),
        "--max-players".into(),
        many.clone(),
    ];
    for (flag, value) in [
        ("--ws-join-timeout-s", "86400"),
        ("--max-connections-per-ip", many.as_str()),
        ("--max-connections", many.as_str()),
        ("--anonymous-sockets", many.as_str()),
        ("--anonymous-rate", "0"),
    ] {
        if help.contains(flag) {
            flags.extend([flag.to_string(), value.to_string()]);
        }
    }
    let script = format!("ulimit -n {nofile}; exec \"$0\" \"$@\"");
    let mut child = Command::new("sh")
        .arg("-c")
        .arg(script)
        .arg(&a.server)
        .args(&flags)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start the server");
    let stdout = child.stdout.take().expect("stdout");
    let mut line = String::new();
    std::io::BufRead::read_line(&mut std::io::BufReader::new(stdout), &mut line)
        .expect("the server's first line");
    // "listening on http://ADDR (WebSocket ws://ADDR/)"
    let addr = line
        .split("http://")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no address in the server's line {line:?}"));
    Server {
        child,
        addr,
        _dir: dir,
    }
}

type Ws = tokio_tungstenite::WebSocketStream<tokio::net::TcpStream>;

/// Loopback source address number `k`: 127.0.0.1, 127.0.0.2, ..., 127.0.0.250, 127.0.1.1, ...
fn source_addr(k: u32) -> Ipv4Addr {
    Ipv4Addr::new(127, 0, (k / 250) as u8, (k % 250 + 1) as u8)
}

/// One connection from `source`, which joins room `room` if given.
async fn open(server: SocketAddr, source: Ipv4Addr, room: Option<String>) -> Result<Ws, String> {
    let socket = TcpSocket::new_v4().map_err(|e| e.to_string())?;
    let from = SocketAddr::from((source, 0));
    socket.bind(from).map_err(|e| format!("bind {from}: {e}"))?;
    let tcp = socket.connect(server).await.map_err(|e| e.to_string())?;
    // Small client buffers: this process holds as many connections as the server.
    let config = WebSocketConfig::default()
        .read_buffer_size(4096)
        .write_buffer_size(0);
    let url = format!("ws://{server}/");
    let (mut ws, _) = tokio_tungstenite::client_async_with_config(url, tcp, Some(config))
        .await
        .map_err(|e| e.to_string())?;
    if let Some(room) = room {
        let join = format!(r#"{{"intent":3,"room":"{room}"}}"#);
        ws.send(Message::text(join))
            .await
            .map_err(|e| e.to_string())?;
        match ws.next().await {
            Some(Ok(Message::Text(t))) if t.as_str().contains(r#""intent":13"#) => {}
            other => return Err(format!("join {room}: {other:?}")),
        }
    }
    Ok(ws)
}

/// The server's `pommer_ws_connections` gauge (0 before its first connection); `None`
/// while the server does not answer.
async fn server_connections(addr: SocketAddr) -> Option<i64> {
    let text = reqwest::get(format!("http://{addr}/metrics"))
        .await
        .ok()?
        .text()
        .await
        .ok()?;
    let gauge = text
        .lines()
        .find_map(|l| l.strip_prefix("pommer_ws_connections "));
    Some(
        gauge
            .and_then(|v| v.trim().parse::<f64>().ok())
            .map_or(0, |v| v as i64),
    )
}

/// Waits (at most `limit`) until the server counts `n` connections.
async fn wait_connections(addr: SocketAddr, n: i64, limit: Duration) -> Option<i64> {
    let end = Instant::now() + limit;
    loop {
        let now = server_connections(addr).await;
        if now == Some(n) || Instant::now() > end {
            return now;
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

/// One mode's figures, in MB.
struct Row {
    mode: &'static str,
    opened: usize,
    start: f64,
    open: f64,
    closed: f64,
    open_secs: f64,
}

async fn run_mode(a: &Args, mode: &'static str, nofile: u64) -> Row {
    let server = start_server(a, nofile);
    let pid = server.child.id();
    // Let the server finish starting (database, agents) before the first figure.
    wait_connections(server.addr, 0, Duration::from_secs(30)).await;
    tokio::time::sleep(Duration::from_secs(1)).await;
    let start = rss_mb(pid);
    let t = Instant::now();
    let (sources, addr) = (a.sources, server.addr);
    let results: Vec<Result<Ws, String>> = stream::iter(0..a.conns)
        .map(|i| {
            let source = source_addr(i as u32 % sources);
            let room = (mode == "waiting").then(|| format!("idle-{}", i / 3));
            tokio::time::timeout(Duration::from_secs(30), open(addr, source, room))
        })
        .buffer_unordered(256)
        .map(|r| r.unwrap_or_else(|_| Err("timed out".into())))
        .collect()
        .await;
    let open_secs = t.elapsed().as_secs_f64();
    let mut conns = Vec::with_capacity(results.len());
    let mut errors = Vec::new();
    for r in results {
        match r {
            Ok(ws) => conns.push(ws),
            Err(e) => errors.push(e),
        }
    }
    if let Some(e) = errors.first() {
        eprintln!(
            "{mode}: {} connections failed, the first: {e}",
            errors.len()
        );
    }
    let counted = wait_connections(addr, conns.len() as i64, a.settle * 10).await;
    tokio::time::sleep(a.settle).await;
    let open = rss_mb(pid);
    let opened = conns.len();
    if counted != Some(opened as i64) {
        eprintln!("{mode}: the server counts {counted:?} connections, {opened} are open");
    }
    stream::iter(conns)
        .for_each_concurrent(256, |mut ws| async move {
            let _ = tokio::time::timeout(Duration::from_secs(5), ws.close(None)).await;
        })
        .await;
    let left = wait_connections(addr, 0, Duration::from_secs(60)).await;
    if left != Some(0) {
        eprintln!("{mode}: the server still counts {left:?} connections");
    }
    tokio::time::sleep(a.settle).await;
    let closed = rss_mb(pid);
    Row {
        mode,
        opened,
        start,
        open,
        closed,
        open_secs,
    }
}

#[tokio::main]
async fn main() {
    let a = args();
    let nofile = integration::raise_fd_limit();
    let need = a.conns as u64 + 100;
    if nofile < need {
        eprintln!("open-file limit {nofile} < {need}: raise the hard limit (ulimit -Hn) first");
        std::process::exit(2);
    }
    println!(
        "{} WebSocket connections from {} loopback addresses, server {}",
        a.conns, a.sources, a.server
    );
    println!(
        "| mode | open | RSS start | RSS open | per connection | RSS {}s after close | opened in |",
        a.settle.as_secs()
    );
    println!("| --- | ---: | ---: | ---: | ---: | ---: | ---: |");
    for &mode in &a.modes {
        let r = run_mode(&a, mode, nofile).await;
        let per = (r.open - r.start) * 1e3 / r.opened.max(1) as f64;
        println!(
            "| {} | {} | {:.1} MB | {:.1} MB | {:.1} KB | {:.1} MB | {:.1} s |",
            r.mode, r.opened, r.start, r.open, per, r.closed, r.open_secs
        );
    }
}
