//! Load generator for the listening socket: `/healthz` latency (p50, p99, max over
//! sequential requests on one keep-alive connection) while the server holds N half-open
//! HTTP connections (each sent half a request head, then nothing), N = 0 being the baseline.
//!
//!     cargo run --release -p integration --example half_open -- [--half-open 0,5000]
//!         [--requests 2000] [--sources 16] [--server-threads N]
//!
//! The half-open connections come from `--sources` loopback addresses (127.0.0.2, ...), so
//! that the per-IP cap (512 by default) does not refuse them; the header timeout is set to
//! 60 s so that none is closed while measuring. The server runs in this process on its own
//! tokio runtime (as many workers as cores, as `server` has); the client is one thread.
//! Both ends of every connection are in this process: it lifts its open-file limit to the
//! hard limit (`ulimit -Hn`; 5,000 connections need more than 10,000).

use server::ServerConfig;
use std::net::SocketAddr;
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpSocket, TcpStream};

struct Args {
    half_open: Vec<usize>,
    requests: usize,
    sources: u8,
    server_threads: usize,
}

fn args() -> Args {
    let mut a = Args {
        half_open: vec![0, 5000],
        requests: 2000,
        sources: 16,
        server_threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().unwrap_or_else(|| panic!("{flag} needs a value"));
        match flag.as_str() {
            "--half-open" => {
                a.half_open = value()
                    .split(',')
                    .map(|n| n.parse().expect("a count"))
                    .collect()
            }
            "--requests" => a.requests = value().parse().expect("a count"),
            "--sources" => a.sources = value().parse().expect("1 to 250"),
            "--server-threads" => a.server_threads = value().parse().expect("a count"),
            other => panic!("unknown flag {other}"),
        }
    }
    assert!((1..=250).contains(&a.sources), "--sources: 1 to 250");
    a
}

/// `n` connections to `addr` spread over `sources` addresses, each sent half a head.
async fn open_half(addr: SocketAddr, n: usize, sources: u8) -> Vec<TcpStream> {
    let mut held = Vec::with_capacity(n);
    for i in 0..n {
        let socket = TcpSocket::new_v4().expect("a socket");
        let from = [127, 0, 0, 2 + (i % sources as usize) as u8];
        socket.bind(SocketAddr::from((from, 0))).expect("bind");
        let mut tcp = socket.connect(addr).await.expect("connect");
        tcp.write_all(b"GET /healthz HTTP/1.1\r\nhost: x\r\n")
            .await
            .expect("send");
        held.push(tcp);
    }
    held
}

/// One `GET /healthz` on a kept-alive connection: reads the head and its
/// `content-length` body.
async fn healthz(tcp: &mut TcpStream, buf: &mut Vec<u8>) {
    tcp.write_all(b"GET /healthz HTTP/1.1\r\nhost: x\r\n\r\n")
        .await
        .expect("send");
    buf.clear();
    let mut chunk = [0u8; 4096];
    loop {
        let n = tcp.read(&mut chunk).await.expect("read");
        assert!(n > 0, "the server closed the connection");
        buf.extend_from_slice(&chunk[..n]);
        let text = String::from_utf8_lossy(buf);
        let Some(end) = text.find("\r\n\r\n") else {
            continue;
        };
        assert!(text.starts_with("HTTP/1.1 200"), "{text}");
        let len: usize = text[..end]
            .lines()
            .find_map(|l| {
                let l = l.to_ascii_lowercase();
                l.strip_prefix("content-length:")
                    .map(|v| v.trim().parse().unwrap())
            })
            .expect("content-length");
        if buf.len() >= end + 4 + len {
            return;
        }
    }
}

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn main() {
    let a = args();
    let limit = integration::raise_fd_limit();
    let most = a.half_open.iter().copied().max().unwrap_or(0) as u64;
    assert!(
        limit > 2 * most + 500,
        "open-file limit {limit}: raise it (ulimit -n) above {}",
        2 * most + 500
    );
    let tmp = tempfile::tempdir().expect("temp dir");
    let server_rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(a.server_threads)
        .enable_all()
        .build()
        .unwrap();
    let mut c = ServerConfig::for_tests(tmp.path());
    c.header_read_timeout_ms = 60_000;
    c.max_connections = 100_000;
    let running = server_rt
        .block_on(server::app::start(c))
        .expect("server starts");
    let addr = running.addr;
    let client_rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    println!(
        "/healthz, {} sequential requests on one keep-alive connection; server {} threads",
        a.requests, a.server_threads
    );
    println!(
        "{:>10} {:>10} {:>10} {:>10} {:>10}",
        "half-open", "p50 µs", "p99 µs", "max µs", "open"
    );
    for &n in &a.half_open {
        client_rt.block_on(async {
            let held = open_half(addr, n, a.sources).await;
            let until = Instant::now() + Duration::from_secs(30);
            while running.listen.open_connections() < n {
                assert!(Instant::now() < until, "connections not all accepted");
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
            let mut tcp = TcpStream::connect(addr).await.expect("connect");
            tcp.set_nodelay(true).unwrap();
            let mut buf = Vec::new();
            for _ in 0..50 {
                healthz(&mut tcp, &mut buf).await;
            }
            let mut times = Vec::with_capacity(a.requests);
            for _ in 0..a.requests {
                let t = Instant::now();
                healthz(&mut tcp, &mut buf).await;
                times.push(t.elapsed());
            }
            let open = running.listen.open_connections();
            times.sort();
            let us = |d: Duration| d.as_secs_f64() * 1e6;
            println!(
                "{n:>10} {:>10.0} {:>10.0} {:>10.0} {open:>10}",
                us(percentile(&times, 0.5)),
                us(percentile(&times, 0.99)),
                us(*times.last().unwrap()),
            );
            drop(tcp);
            drop(held);
            let until = Instant::now() + Duration::from_secs(30);
            while running.listen.open_connections() > 0 {
                assert!(Instant::now() < until, "connections not all closed");
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
        });
    }
    running.shutdown();
}
