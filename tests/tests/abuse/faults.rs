//! Faults against the real server with a real SQLite file: writes refused exactly as on a
//! full disk (SQLite's page cap, `Db::set_max_bytes`) while the ladder plays, then allowed
//! again — results kept, retried and written once, `/healthz` degraded meanwhile, the
//! ladder paused, the log quiet; and matches that nobody joined marked expired and purged,
//! finished ones kept.

use integration::TestServer;
use serde_json::{json, Value};
use server::metrics::label;
use std::io::Write;
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

/// What this test binary logs (every test's lines), captured from the first call on.
fn log() -> Arc<Mutex<Vec<u8>>> {
    static LOG: OnceLock<Arc<Mutex<Vec<u8>>>> = OnceLock::new();
    LOG.get_or_init(|| {
        let buf = Arc::new(Mutex::new(Vec::new()));
        let sink = buf.clone();
        tracing_subscriber::fmt()
            .with_ansi(false)
            .with_writer(move || Sink(sink.clone()))
            .try_init()
            .expect("the first subscriber of this binary");
        buf
    })
    .clone()
}

/// Appends what it is given to the captured log.
struct Sink(Arc<Mutex<Vec<u8>>>);

impl Write for Sink {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(b);
        Ok(b.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// The captured log lines that contain `text`.
fn log_lines(text: &str) -> Vec<String> {
    let buf = log();
    let buf = buf.lock().unwrap();
    String::from_utf8_lossy(&buf)
        .lines()
        .filter(|l| l.contains(text))
        .map(str::to_string)
        .collect()
}

async fn get(s: &TestServer, path: &str) -> (u16, Value) {
    let r = reqwest::get(s.url(path)).await.expect("GET");
    let status = r.status().as_u16();
    (status, r.json().await.expect("a JSON answer"))
}

async fn post(s: &TestServer, path: &str, body: &Value) -> (u16, Value) {
    let r = reqwest::Client::new()
        .post(s.url(path))
        .json(body)
        .send()
        .await
        .expect("POST");
    let status = r.status().as_u16();
    (status, r.json().await.expect("a JSON answer"))
}

/// Polls `check` every 50 ms until it gives a value (at most `secs`).
async fn until<T>(secs: u64, what: &str, mut check: impl AsyncFnMut() -> Option<T>) -> T {
    let end = Instant::now() + Duration::from_secs(secs);
    loop {
        if let Some(v) = check().await {
            return v;
        }
        assert!(Instant::now() < end, "not within {secs} s: {what}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn results_refused_by_the_database_are_kept_retried_and_written_once() {
    log();
    let s = TestServer::start_with(|c| {
        c.ladder_concurrency = 1;
        c.ladder_agents = vec!["static".into(), "random".into()];
        c.max_unwritten_results = 1;
    })
    .await;
    let state = s.running.state.clone();
    let ladder = label("source", "ladder");
    let started = || state.metrics.counter("matches_started_total", &ladder);
    until(30, "ladder matches", async || {
        (started() >= 3).then_some(())
    })
    .await;
    assert_eq!(get(&s, "/healthz").await, (200, json!({"status": "ok"})));
    // Four static agents play all 800 steps (1.6 s at 2 ms a step): a replay too big for
    // the room left in the file's pages.
    let statics = json!({"seats": ["static", "static", "static", "static"], "step_ms": 2});
    let (status, long) = post(&s, "/matches", &statics).await;
    assert_eq!(status, 201, "{long}");
    let long = long["id"].as_str().unwrap().to_string();

    // Writes fail from now on, as on a full disk: its result is refused when it ends.
    state.db.set_max_bytes(Some(0)).await.unwrap();
    let kept = until(30, "its result kept", async || {
        let kept = state.arena.unwritten_ids();
        kept.contains(&long).then_some(kept)
    })
    .await;
    // A ladder match ending after the cap may be kept too, at most one: the ladder pauses.
    assert!(kept.len() <= 2, "{kept:?}");
    let (status, health) = get(&s, "/healthz").await;
    assert_eq!(
        (status, &health["status"]),
        (200, &json!("degraded")),
        "{health}"
    );
    let reason = health["reasons"][0].as_str().unwrap();
    let n = kept.len();
    assert!(
        reason.starts_with(&format!("{n} match results not yet written: "))
            && reason.contains("database or disk is full"),
        "{health}"
    );
    let (status, m) = get(&s, &format!("/matches/{long}")).await;
    assert_eq!(
        (status, m["status"].as_str()),
        (200, Some("running")),
        "{m}"
    );

    // The ladder starts nothing while results wait.
    let paused_at = started();
    tokio::time::sleep(Duration::from_secs(3)).await;
    assert_eq!(started(), paused_at, "the ladder went on starting matches");
    assert_eq!(state.arena.unwritten_ids(), kept, "kept until written");
    // At --max-unwritten-results kept, new matches are refused, naming why.
    let (status, refused) = post(&s, "/matches", &statics).await;
    assert_eq!(status, 503, "{refused}");
    assert!(
        refused["error"]
            .as_str()
            .unwrap()
            .contains("match results not yet written"),
        "{refused}"
    );
    // Tried again and again (0.5 s, 1.5 s, 3.5 s after the first), logged once.
    let failures = state.metrics.counter("result_write_failures_total", "");
    assert!(failures >= 3, "{failures} tries");
    let lines = log_lines("cannot store the result");
    assert_eq!(lines.len(), 1, "{failures} failures: {lines:#?}");
    assert_eq!(log_lines("ladder paused").len(), 1);

    // Writes work again: the kept results land, once each, and all is well.
    state.db.set_max_bytes(None).await.unwrap();
    until(40, "/healthz ok", async || {
        (get(&s, "/healthz").await.1 == json!({"status": "ok"})).then_some(())
    })
    .await;
    assert!(state.arena.unwritten_ids().is_empty());
    for id in &kept {
        let (status, m) = get(&s, &format!("/matches/{id}")).await;
        assert_eq!(
            (status, m["status"].as_str()),
            (200, Some("finished")),
            "{m}"
        );
        assert!(m["result"].is_string() && m["steps"].is_u64(), "{m}");
        assert_eq!(get(&s, &format!("/replays/{id}")).await.0, 200);
    }
    // Every finished ladder match has its two result rows, written once (the primary key
    // holds them to one each), and the ratings and counts agree with them.
    s.check_ladder().await;
    // The ladder goes on by itself, and new matches are taken again.
    until(30, "the ladder resumed", async || {
        (started() >= paused_at + 3).then_some(())
    })
    .await;
    let (status, created) = post(
        &s,
        "/matches",
        &json!({"seats": ["static", "random", "static", "random"]}),
    )
    .await;
    assert_eq!(status, 201, "{created}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn matches_nobody_joined_expire_and_are_purged_and_finished_ones_stay() {
    log();
    let s = TestServer::start_with(|c| {
        c.join_timeout_s = 1;
        c.retain_days = 0;
    })
    .await;
    let state = s.running.state.clone();
    let (status, f) = post(
        &s,
        "/matches",
        &json!({"seats": ["static", "static", "static", "static"]}),
    )
    .await;
    assert_eq!(status, 201, "{f}");
    let seats = json!({"seats": ["remote", "static", "static", "static"]});
    let (status, e) = post(&s, "/matches", &seats).await;
    assert_eq!(status, 201, "{e}");
    let (f, e) = (f["id"].as_str().unwrap(), e["id"].as_str().unwrap());
    until(10, "expired and finished", async || {
        let (_, em) = get(&s, &format!("/matches/{e}")).await;
        let (_, fm) = get(&s, &format!("/matches/{f}")).await;
        (em["status"] == "expired" && fm["status"] == "finished").then_some(())
    })
    .await;
    // Retention 0: the next purge (hourly; run now) deletes it, and only it.
    assert_eq!(server::retention::purge(&state.db, 0).await.unwrap(), 1);
    assert_eq!(get(&s, &format!("/matches/{e}")).await.0, 404);
    let (status, fm) = get(&s, &format!("/matches/{f}")).await;
    assert_eq!((status, fm["status"].as_str()), (200, Some("finished")));
    assert_eq!(get(&s, &format!("/replays/{f}")).await.0, 200);
    assert_eq!(server::retention::purge(&state.db, 0).await.unwrap(), 0);

    // A match left waiting by a server that stopped is expired at the next start, kept
    // for --retain-days, and purged at a start once they are over.
    let (_, w) = post(&s, "/matches", &seats).await;
    let w = w["id"].as_str().unwrap().to_string();
    let data_dir = s.dir.path().join("data");
    let TestServer { running, dir } = s;
    running.shutdown();
    tokio::time::sleep(Duration::from_millis(50)).await;
    let second = TestServer::start_with(|c| c.data_dir = data_dir.clone()).await;
    let (_, wm) = get(&second, &format!("/matches/{w}")).await;
    assert_eq!(wm["status"], "expired", "{wm}");
    second.running.shutdown();
    tokio::time::sleep(Duration::from_millis(50)).await;
    let third = TestServer::start_with(|c| {
        c.data_dir = data_dir.clone();
        c.retain_days = 0;
    })
    .await;
    until(10, "purged at start", async || {
        (get(&third, &format!("/matches/{w}")).await.0 == 404).then_some(())
    })
    .await;
    assert_eq!(get(&third, &format!("/matches/{f}")).await.0, 200);
    drop(dir);
}
