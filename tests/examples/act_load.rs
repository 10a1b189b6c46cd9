//! Load generator for `POST /act` and the agent protocol's `/action`, on loopback, bounded
//! in time: throughput, p50/p99 latency and the CPU time of the whole process per request
//! at several numbers of concurrent keep-alive connections, for `smart_simple` and for an
//! ONNX policy of trainer size: the plain MLP file (`ppo:bench`, evaluated by skipping
//! zeros, never batched) and the same network as a graph only tract runs
//! (`ppo:bench_tract`) with and without dynamic batching; and first `GET /healthz`, the
//! floor that connection handling and the layers of every route set.
//!
//!     cargo run --release -p integration --example act_load -- [--secs 2] [--conns 1,16,64]
//!         [--hidden 256,256] [--window-us 500] [--max-batch 64] [--only SUBSTRING]
//!         [--server-threads N] [--repeat N] [--auth] [--policy FILE]
//!
//! `--repeat N` runs each row N times and shows the fastest run (batch means are over all
//! N), for a machine that other work shares.
//!
//! `--auth` sends every request with an API key (`Authorization: Bearer`), checked and
//! counted against the key's rate (set high enough, 10^6 per second, never to refuse):
//! what identity and rate limiting cost. Without it requests are anonymous and the
//! anonymous rate is off, as in the tests.
//!
//! `--policy FILE` adds a row for that ONNX policy too (hosted as `ppo:file` on the server
//! with batching on, which batches it if it runs on tract), e.g. the shipped
//! `policies/agent0.onnx`.
//!
//! `--only` keeps the rows whose "ROUTE AGENT on|off" contains SUBSTRING (e.g.
//! `--only "/act ppo"`, `--only "bench on"`).
//!
//! The servers run in this process on their own tokio runtime (as many workers as cores, as
//! `server` has); the client is one thread speaking plain HTTP/1.1 over keep-alive
//! connections (no client library in the way), sending observations recorded from the
//! reference (`tests/fixtures/conformance/team_simple.jsonl.gz`). Client and server share
//! the machine's cores.

use features::NUM_FEATURES;
use integration::onnx;
use rules::Observation;
use serde_json::{json, Value};
use server::access::keys::Origin;
use server::{Running, ServerConfig};
use std::net::SocketAddr;
use std::path::Path;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

struct Args {
    secs: f64,
    conns: Vec<usize>,
    hidden: Vec<usize>,
    window_us: u64,
    max_batch: usize,
    only: Option<String>,
    server_threads: usize,
    repeat: usize,
    auth: bool,
    policy: Option<std::path::PathBuf>,
}

fn args() -> Args {
    let mut a = Args {
        secs: 2.0,
        conns: vec![1, 16, 64],
        hidden: vec![256, 256],
        window_us: 500,
        max_batch: 64,
        only: None,
        server_threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
        repeat: 1,
        auth: false,
        policy: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || {
            it.next()
                .unwrap_or_else(|| fail(&format!("{flag} needs a value")))
        };
        let number = |v: &str| -> usize {
            v.parse()
                .unwrap_or_else(|_| fail(&format!("{flag}: {v:?} is not a whole number")))
        };
        let list = |v: String| -> Vec<usize> { v.split(',').map(number).collect() };
        match flag.as_str() {
            "--secs" => {
                let v = value();
                a.secs = v
                    .parse()
                    .unwrap_or_else(|_| fail(&format!("--secs: {v:?} is not a number")));
            }
            "--conns" => a.conns = list(value()),
            "--hidden" => a.hidden = list(value()),
            "--window-us" => a.window_us = number(&value()) as u64,
            "--max-batch" => a.max_batch = number(&value()),
            "--only" => a.only = Some(value()),
            "--server-threads" => a.server_threads = number(&value()),
            "--repeat" => a.repeat = number(&value()).max(1),
            "--auth" => a.auth = true,
            "--policy" => a.policy = Some(value().into()),
            other => fail(&format!("unknown flag {other} (see the file's header)")),
        }
    }
    a
}

/// Ends the program on bad arguments, saying what was wrong.
fn fail(message: &str) -> ! {
    eprintln!("act_load: {message}");
    std::process::exit(2)
}

/// Recorded observations (alive seats only) as parsed JSON values.
fn observations(n: usize) -> Vec<Value> {
    let path = integration::fixtures().join("conformance/team_simple.jsonl.gz");
    let traces = rules::conform::read_traces(&path).expect("fixture traces");
    let mut out = Vec::new();
    for t in &traces {
        for step in &t.steps {
            for (seat, o) in step.obs.iter().flatten().enumerate() {
                if o["alive"]
                    .as_array()
                    .is_some_and(|a| a.contains(&json!(10 + seat)))
                {
                    out.push(o.clone());
                    if out.len() == n {
                        return out;
                    }
                }
            }
        }
    }
    out
}

/// One complete HTTP/1.1 request, with `key` if there is one: a `POST` of the JSON
/// `body`, or a `GET` without one.
fn request(path: &str, body: Option<&str>, key: Option<&str>) -> Vec<u8> {
    let auth = key.map_or(String::new(), |k| format!("Authorization: Bearer {k}\r\n"));
    match body {
        Some(body) => format!(
            "POST {path} HTTP/1.1\r\nHost: bench\r\n{auth}Content-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
            body.len()
        ),
        None => format!("GET {path} HTTP/1.1\r\nHost: bench\r\n{auth}\r\n"),
    }
    .into_bytes()
}

/// Sends `reqs` in turn on one keep-alive connection until `end`; latencies (µs) of the
/// requests sent after `measure_from`.
async fn connection(
    addr: SocketAddr,
    reqs: Arc<Vec<Vec<u8>>>,
    offset: usize,
    measure_from: Instant,
    end: Instant,
) -> Vec<u32> {
    let mut s = TcpStream::connect(addr).await.expect("connect");
    s.set_nodelay(true).unwrap();
    let mut buf = vec![0u8; 64 * 1024];
    let mut lat = Vec::with_capacity(1 << 16);
    let mut i = offset;
    loop {
        let t0 = Instant::now();
        if t0 >= end {
            return lat;
        }
        s.write_all(&reqs[i % reqs.len()]).await.expect("write");
        i += 1;
        // Read one response: headers, then Content-Length bytes of body.
        let mut have = 0;
        let (head_end, len) = loop {
            let n = s.read(&mut buf[have..]).await.expect("read");
            assert!(n > 0, "the server closed the connection");
            have += n;
            if let Some(p) = buf[..have].windows(4).position(|w| w == b"\r\n\r\n") {
                let head = std::str::from_utf8(&buf[..p]).expect("ASCII headers");
                assert!(
                    head.starts_with("HTTP/1.1 200"),
                    "answer: {head}\n{}",
                    String::from_utf8_lossy(&buf[p..have])
                );
                let len = head
                    .lines()
                    .find_map(|l| {
                        let (k, v) = l.split_once(':')?;
                        k.eq_ignore_ascii_case("content-length")
                            .then(|| v.trim().parse::<usize>().ok())?
                    })
                    .expect("content-length");
                break (p + 4, len);
            }
        };
        while have < head_end + len {
            let n = s.read(&mut buf[have..]).await.expect("read");
            assert!(n > 0, "the server closed the connection");
            have += n;
        }
        if t0 >= measure_from {
            lat.push(t0.elapsed().as_micros() as u32);
        }
    }
}

struct Figures {
    rps: f64,
    p50: u32,
    p99: u32,
    /// CPU time of the whole process (servers and client, every thread) per request
    /// measured: what a request costs the machine, steadier than the rate on a machine
    /// that other work shares. At 50k req/s two cores have 40 µs for each.
    cpu_us: f64,
}

/// CPU time this process has used so far, user and system, all threads.
fn cpu_time() -> Duration {
    // SAFETY: getrusage only writes the struct it is given.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) };
    let tv = |t: libc::timeval| Duration::new(t.tv_sec as u64, t.tv_usec as u32 * 1000);
    tv(u.ru_utime) + tv(u.ru_stime)
}

async fn run(addr: SocketAddr, reqs: Arc<Vec<Vec<u8>>>, conns: usize, secs: f64) -> Figures {
    let warmup = Duration::from_millis(300);
    let start = Instant::now();
    let measure_from = start + warmup;
    let end = measure_from + Duration::from_secs_f64(secs);
    let tasks: Vec<_> = (0..conns)
        .map(|c| tokio::spawn(connection(addr, reqs.clone(), c * 7919, measure_from, end)))
        .collect();
    tokio::time::sleep_until(measure_from.into()).await;
    let cpu_from = cpu_time();
    let mut all = Vec::new();
    for t in tasks {
        all.extend(t.await.expect("connection task"));
    }
    let cpu = cpu_time() - cpu_from;
    all.sort_unstable();
    let q = |f: f64| all[((all.len() as f64 * f) as usize).min(all.len() - 1)];
    Figures {
        rps: all.len() as f64 / secs,
        p50: q(0.50),
        p99: q(0.99),
        cpu_us: cpu.as_secs_f64() * 1e6 / all.len() as f64,
    }
}

/// The row of a `--policy` file.
const FILE_SCENARIOS: [(&str, &str, bool); 1] = [("/act", "ppo:file", true)];

/// The rows of the table: (route, agent, on the server with batching on), in order. The
/// first is the floor: `GET /healthz` passes the same connection handling and layers as
/// every route and does next to nothing itself.
const SCENARIOS: [(&str, &str, bool); 9] = [
    ("/healthz", "-", false),
    ("/act", "smart_simple", false),
    ("/act", "ppo:bench", true),
    ("/act", "ppo:bench_tract", false),
    ("/act", "ppo:bench_tract", true),
    ("/action", "smart_simple", false),
    ("/action", "ppo:bench", true),
    ("/action", "ppo:bench_tract", false),
    ("/action", "ppo:bench_tract", true),
];

fn main() {
    let a = args();
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let policies = dir.join("policies");
    let mlp = onnx::Mlp::random(NUM_FEATURES, &a.hidden, false, 1);
    mlp.write(&policies.join("bench.onnx"))
        .expect("write the policy");
    mlp.write_tract(&policies.join("bench_tract.onnx"))
        .expect("write the policy");
    if let Some(file) = &a.policy {
        std::fs::copy(file, policies.join("file.onnx"))
            .unwrap_or_else(|e| fail(&format!("--policy {}: {e}", file.display())));
    }

    let server_rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(a.server_threads)
        .enable_all()
        .build()
        .unwrap();
    let start = |window_us: u64, sub: &str| {
        let mut c = ServerConfig::for_tests(&dir.join(sub));
        c.policies = policies.clone();
        c.batch_window_us = window_us;
        c.max_batch = a.max_batch;
        c.key_quotas.rate = 1_000_000;
        c.key_quotas.burst = 1_000_000;
        let running = server_rt
            .block_on(server::app::start(c))
            .expect("server starts");
        let key = a.auth.then(|| {
            let made = running.state.keys.create("bench", Origin::Admin);
            server_rt.block_on(made).expect("a key")
        });
        (running, key)
    };
    let (plain, plain_key) = start(0, "plain");
    let (batched, batched_key) = start(a.window_us, "batched");

    time_inference_alone(&policies.join("bench.onnx"));
    time_inference_alone(&policies.join("bench_tract.onnx"));
    let obs = observations(600);
    print_header(&a, mlp.policy_parameters());

    let client_rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let with_file = a.policy.is_some();
    let file_rows = FILE_SCENARIOS.iter().filter(|_| with_file);
    for &(route, agent, batching) in SCENARIOS.iter().chain(file_rows) {
        let tag = format!("{route} {agent} {}", if batching { "on" } else { "off" });
        if a.only.as_deref().is_some_and(|o| !tag.contains(o)) {
            continue;
        }
        let (server, key) = if batching {
            (&batched, &batched_key)
        } else {
            (&plain, &plain_key)
        };
        let reqs = requests(&obs, route, agent, key.as_deref());
        for &conns in &a.conns {
            let (f, mean_batch) = measure(&client_rt, server, &reqs, agent, conns, &a);
            let shown_route = if route != "/action" {
                route.to_string()
            } else {
                format!("/agents/{agent}/action")
            };
            let shown_batching = match server.state.agents.policy(agent) {
                None => "-",
                Some(h) => match (h.batcher.is_some(), h.policy.skips_zeros()) {
                    (true, _) => "on (tract)",
                    (false, true) => "off (zeros skipped)",
                    (false, false) => "off (tract)",
                },
            };
            println!(
                "| {shown_route} | {agent} | {shown_batching} | {conns} | {:.0} | {} | {} | {:.1} | {mean_batch} |",
                f.rps, f.p50, f.p99, f.cpu_us
            );
        }
    }
    plain.shutdown();
    batched.shutdown();
}

/// Prints the time of inferences of the policy at `path` alone, one thread, at several
/// batch sizes: what batching can gain at most.
fn time_inference_alone(path: &Path) {
    let policy = policy::Policy::load("ppo:bench", path).expect("policy");
    let rows = policy::sample_rows(features::Layout::Board, 64);
    let evaluator = if policy.skips_zeros() {
        "skipping zero inputs"
    } else {
        "tract"
    };
    let mut line = format!("inference alone (one thread, {evaluator}), us per batch / rows per s:");
    for n in [1, 4, 16, 64] {
        let batch = &rows[..n * NUM_FEATURES];
        let t = Instant::now();
        let mut runs = 0;
        while t.elapsed() < Duration::from_millis(300) {
            policy.logits(batch).expect("inference");
            runs += 1;
        }
        let per = t.elapsed().as_secs_f64() / runs as f64;
        line += &format!(" n={n}: {:.0} / {:.0};", per * 1e6, n as f64 / per);
    }
    println!("{line}");
}

/// What the table's rows measured, and its head.
fn print_header(a: &Args, params: usize) {
    println!(
        "act_load: {} s per run after 0.3 s warm-up, best of {} runs per row; {} cores, {} server worker threads, 1 client thread; policy MLP {NUM_FEATURES}-{}-6 (+value), {params} weights; batching: window {} us, max batch {}; requests {}",
        a.secs,
        a.repeat,
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        a.server_threads,
        a.hidden.iter().map(|h| h.to_string()).collect::<Vec<_>>().join("-"),
        a.window_us,
        a.max_batch,
        if a.auth {
            "with an API key, rate-limited"
        } else {
            "anonymous, no rate limit"
        }
    );
    println!();
    println!(
        "| route | agent | batching | conns | req/s | p50 us | p99 us | CPU us/req | mean batch |"
    );
    println!("| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |");
}

/// One request per observation of `obs` for `agent` on `route`: `/act` with the
/// observation as JSON, or the agent protocol's `/agents/AGENT/action` with it as the
/// reference's Python-style string.
fn requests(obs: &[Value], route: &str, agent: &str, key: Option<&str>) -> Arc<Vec<Vec<u8>>> {
    let one = |o: &Value| {
        if route == "/healthz" {
            request(route, None, key)
        } else if route == "/act" {
            let body = json!({"agent": agent, "obs": o}).to_string();
            request("/act", Some(&body), key)
        } else {
            let s = Observation::from_json_value(o).unwrap().to_json();
            let body = rules::json::to_py_string(&json!({"obs": s, "action_space": "6"}));
            request(&format!("/agents/{agent}/action"), Some(&body), key)
        }
    };
    Arc::new(obs.iter().map(one).collect())
}

/// The best of `--repeat` runs of `reqs` against `server` over `conns` connections, and
/// the mean batch of `agent`'s batcher over all of them (`-` without one).
fn measure(
    client_rt: &tokio::runtime::Runtime,
    server: &Running,
    reqs: &Arc<Vec<Vec<u8>>>,
    agent: &str,
    conns: usize,
    a: &Args,
) -> (Figures, String) {
    let hosted = server.state.agents.policy(agent);
    let stats = hosted
        .as_ref()
        .and_then(|h| h.batcher.as_ref())
        .map(|b| b.stats());
    let before = stats.map(|s| (s.batches.load(Relaxed), s.rows.load(Relaxed)));
    // The best of `--repeat` runs: other work on a shared machine only slows a run.
    let f = (0..a.repeat)
        .map(|_| client_rt.block_on(run(server.addr, reqs.clone(), conns, a.secs)))
        .max_by(|x, y| x.rps.total_cmp(&y.rps))
        .expect("one run at least");
    let mean_batch = match (stats, before) {
        (Some(s), Some((b0, r0))) => {
            let (b, r) = (s.batches.load(Relaxed) - b0, s.rows.load(Relaxed) - r0);
            format!("{:.1}", r as f64 / b.max(1) as f64)
        }
        _ => "-".into(),
    };
    (f, mean_batch)
}
