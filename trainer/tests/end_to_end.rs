//! A tiny run from start to end: imitation, warm-up, curriculum, checkpoints, a stop and a
//! resume that finishes the budget exactly, publishing to an HTTP endpoint that answers as
//! the server's admin route does (the first upload refused, the next accepted).

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpListener;
use std::sync::{Arc, Mutex};
use trainer::config::Config;
use trainer::run::{Publish, RunOptions};

#[derive(Debug, Clone)]
struct Request {
    method: String,
    path: String,
    auth: String,
    body: Vec<u8>,
}

/// An HTTP endpoint on a free local port that records each request and answers 400 to
/// the first, 200 to the others. Serves `limit` requests, then stops.
fn admin_endpoint(limit: usize) -> (String, Arc<Mutex<Vec<Request>>>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}", listener.local_addr().unwrap());
    let seen = Arc::new(Mutex::new(Vec::new()));
    let log = seen.clone();
    std::thread::spawn(move || {
        for (i, stream) in listener.incoming().take(limit).enumerate() {
            let Ok(mut stream) = stream else { continue };
            let mut reader = BufReader::new(stream.try_clone().unwrap());
            let mut line = String::new();
            reader.read_line(&mut line).unwrap();
            let mut parts = line.split_whitespace();
            let method = parts.next().unwrap_or("").to_string();
            let path = parts.next().unwrap_or("").to_string();
            let (mut len, mut auth) = (0usize, String::new());
            loop {
                let mut h = String::new();
                reader.read_line(&mut h).unwrap();
                let h = h.trim_end();
                if h.is_empty() {
                    break;
                }
                let lower = h.to_ascii_lowercase();
                if let Some(v) = lower.strip_prefix("content-length:") {
                    len = v.trim().parse().unwrap();
                }
                if lower.starts_with("authorization:") {
                    auth = h["authorization:".len()..].trim().to_string();
                }
            }
            let mut body = vec![0; len];
            reader.read_exact(&mut body).unwrap();
            log.lock().unwrap().push(Request {
                method,
                path,
                auth,
                body,
            });
            let (status, text) = if i == 0 {
                (
                    "400 Bad Request",
                    r#"{"error":"the model does not load"}"#.to_string(),
                )
            } else {
                (
                    "200 OK",
                    format!(r#"{{"agent":"ppo:tiny","version":"v{i}"}}"#),
                )
            };
            let _ = write!(
                stream,
                "HTTP/1.1 {status}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{text}",
                text.len()
            );
        }
    });
    (url, seen)
}

fn tiny_config() -> Config {
    let mut c = Config {
        seed: 5,
        budget: 192,
        checkpoint_every: 64,
        threads: 2,
        ..Config::default()
    };
    c.model.policy_hidden = vec![32];
    c.model.value_hidden = vec![16];
    c.imitation.games = 30;
    c.imitation.chunk_games = 15;
    c.imitation.keep_probability = 0.5;
    c.imitation.holdout_fraction = 0.2;
    c.ppo.games_per_cycle = 32;
    c.ppo.minibatch_size = 1024;
    c
}

fn game_lines(dir: &std::path::Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|v| v["kind"] == "game")
        .collect()
}

#[test]
fn a_tiny_run_checkpoints_stops_resumes_finishes_and_publishes() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let (url, seen) = admin_endpoint(100);
    let publish = Publish::new(&url, "ppo:tiny", Some("secret".into())).unwrap();
    let first = trainer::run::train(
        &dir,
        tiny_config(),
        RunOptions {
            publish: Some(publish.clone()),
            stop_after: Some(96),
            progress: false,
        },
    )
    .unwrap();
    assert!(!first.finished);
    // Cycles of 32 after an 8-game warm-up: the first cycle to reach 96 ends at 104.
    assert_eq!(first.games, 104);
    assert!(dir.join("imitation.json").exists());
    assert!(
        dir.join("ppo18.onnx").exists(),
        "the start policy plays PPO-18"
    );
    assert_eq!(game_lines(&dir).len(), 104);

    // A run directory is never overwritten.
    let err = trainer::run::train(&dir, tiny_config(), RunOptions::default()).unwrap_err();
    assert!(err.to_string().contains("resume"), "{err}");

    let second = trainer::run::resume(
        &dir,
        RunOptions {
            publish: Some(publish),
            stop_after: None,
            progress: false,
        },
    )
    .unwrap();
    assert!(second.finished);
    assert_eq!(second.games, 192);
    // Every game of the budget exactly once, indices 0..192.
    let games = game_lines(&dir);
    let mut indices: Vec<u64> = games.iter().map(|g| g["index"].as_u64().unwrap()).collect();
    indices.sort();
    assert_eq!(indices, (0..192).collect::<Vec<_>>());
    // The warm-up (5% of 192 games, 9.6, rounds to 8 by largest remainder: 2 per
    // opponent) comes first, against all four opponents.
    let warmup: Vec<&serde_json::Value> = games.iter().filter(|g| g["phase"] == "warmup").collect();
    assert_eq!(warmup.len(), 8);
    for o in ["static", "smart_simple", "smart_simple_nobomb", "ppo18"] {
        assert_eq!(
            warmup.iter().filter(|g| g["opponent"] == o).count(),
            2,
            "{o}"
        );
    }
    assert!(games[..8].iter().all(|g| g["phase"] == "warmup"));
    for g in &games {
        for field in [
            "env_reward",
            "total_reward",
            "intermediate_reward",
            "length",
        ] {
            assert!(g[field].is_number(), "{field} in {g}");
        }
    }
    // Checkpoints: the start, the warm-up's end, the first cycles past 64 and 128 games,
    // the stop, the end; the latest loads.
    assert_eq!(second.checkpoints.len(), 6, "{:?}", second.checkpoints);
    for games in [0, 8, 72, 104, 136, 192] {
        let f = dir
            .join("checkpoints")
            .join(format!("games_{games:06}.onnx"));
        assert!(f.exists(), "{}", f.display());
    }
    let latest = std::fs::read(dir.join("latest.onnx")).unwrap();
    assert_eq!(
        latest,
        std::fs::read(dir.join("checkpoints/games_000192.onnx")).unwrap()
    );
    let tract = engine::agents::onnx::Policy::from_bytes("ppo:latest", &latest).unwrap();
    let (logits, value) = tract
        .evaluate(&vec![0.0; engine::features::NUM_FEATURES * 2])
        .unwrap();
    assert_eq!(logits.len(), 2);
    assert_eq!(value.unwrap().len(), 2);

    // Published: each checkpoint PUT with the token; the refused first one did not stop
    // training, and the log says so.
    let requests = seen.lock().unwrap().clone();
    assert!(requests.len() >= 5, "{} uploads", requests.len());
    for r in &requests {
        assert_eq!(r.method, "PUT");
        assert_eq!(r.path, "/admin/policies/tiny");
        assert_eq!(r.auth, "Bearer secret");
    }
    assert_eq!(requests.last().unwrap().body, latest);
    let log = std::fs::read_to_string(dir.join("metrics.jsonl")).unwrap();
    assert!(log.contains("the model does not load"));
    assert!(log.contains(r#""version":"v1""#));
}

#[test]
fn bad_publish_settings_are_refused_before_training() {
    assert!(Publish::new("http://127.0.0.1:1", "ppo:x", None).is_err());
    assert!(Publish::new("127.0.0.1:1", "ppo:x", Some("t".into())).is_err());
    assert!(Publish::new("http://127.0.0.1:1", "ppo:a/b", Some("t".into())).is_err());
    let p = Publish::new("http://127.0.0.1:1/", "ppo:x", Some("t".into())).unwrap();
    assert_eq!(p.name, "x");
    // Nothing listens there: an error, not a panic.
    assert!(p.upload(b"bytes").is_err());
}
