//! A tiny training run from start to end against the real server: imitation, warm-up,
//! curriculum, checkpoints, a stop and a resume that finishes the budget exactly, and each
//! checkpoint published to `PUT /admin/policies/NAME` of a server started by the test —
//! refused while the token is wrong (training goes on), then swapped in, listed in
//! `/agents` and playing `/act` with the version of the run's latest checkpoint.

use integration::{reference_observation_strings, TestServer};
use policy::content_hash;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use trainer::config::Config;
use trainer::run::{Publish, RunOptions, RunReport};

const TOKEN: &str = "trainer-test-token";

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

fn lines(dir: &Path, kind: &str) -> Vec<Value> {
    std::fs::read_to_string(dir.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .filter(|v| v["kind"] == kind)
        .collect()
}

/// Training blocks (and publishes with a blocking client): off the test's runtime.
async fn blocking<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> T {
    tokio::task::spawn_blocking(f).await.unwrap()
}

fn train(dir: PathBuf, publish: Publish, stop_after: Option<u64>) -> anyhow::Result<RunReport> {
    trainer::run::train(
        &dir,
        tiny_config(),
        RunOptions {
            publish: Some(publish),
            stop_after,
            progress: false,
        },
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_tiny_run_checkpoints_stops_resumes_finishes_and_publishes_to_the_server() {
    let server = TestServer::start_with(|c| c.admin_token = Some(TOKEN.into())).await;
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let url = server.url("");

    // First part: the token is wrong, so the server refuses every upload; training goes on.
    let wrong = Publish::new(&url, "ppo:tiny", Some("not-the-token".into())).unwrap();
    let first = blocking({
        let dir = dir.clone();
        move || train(dir, wrong, Some(96))
    })
    .await
    .unwrap();
    assert!(!first.finished);
    // Cycles of 32 after an 8-game warm-up: the first cycle to reach 96 ends at 104.
    assert_eq!(first.games, 104);
    assert!(dir.join("imitation.json").exists());
    assert!(
        dir.join("ppo18.onnx").exists(),
        "the start policy plays PPO-18"
    );
    assert_eq!(lines(&dir, "game").len(), 104);
    let refused = lines(&dir, "checkpoint");
    assert!(!refused.is_empty());
    for c in &refused {
        let e = c["publish_error"].as_str().unwrap_or_else(|| panic!("{c}"));
        assert!(e.contains("401"), "{e}");
    }
    let agents = server.get_json("/agents").await;
    assert!(
        !agents.to_string().contains("ppo:tiny"),
        "nothing was swapped in: {agents}"
    );

    // A run directory is never overwritten.
    let err = trainer::run::train(&dir, tiny_config(), RunOptions::default()).unwrap_err();
    assert!(err.to_string().contains("resume"), "{err}");

    // Second part: resumed with the right token.
    let right = Publish::new(&url, "ppo:tiny", Some(TOKEN.into())).unwrap();
    let second = blocking({
        let dir = dir.clone();
        move || {
            trainer::run::resume(
                &dir,
                RunOptions {
                    publish: Some(right),
                    stop_after: None,
                    progress: false,
                },
            )
        }
    })
    .await
    .unwrap();
    assert!(second.finished);
    assert_eq!(second.games, 192);

    // Every game of the budget exactly once, indices 0..192.
    let games = lines(&dir, "game");
    let mut indices: Vec<u64> = games.iter().map(|g| g["index"].as_u64().unwrap()).collect();
    indices.sort();
    assert_eq!(indices, (0..192).collect::<Vec<_>>());
    // The warm-up (5% of 192 games, 9.6, rounds to 8 by largest remainder: 2 per
    // opponent) comes first, against all four opponents.
    assert!(games[..8].iter().all(|g| g["phase"] == "warmup"));
    assert_eq!(games.iter().filter(|g| g["phase"] == "warmup").count(), 8);
    for o in ["static", "smart_simple", "smart_simple_nobomb", "ppo18"] {
        let n = games[..8].iter().filter(|g| g["opponent"] == o).count();
        assert_eq!(n, 2, "{o}");
    }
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
    // the stop, the end.
    assert_eq!(second.checkpoints.len(), 6, "{:?}", second.checkpoints);
    for games in [0, 8, 72, 104, 136, 192] {
        let f = dir.join(format!("checkpoints/games_{games:06}.onnx"));
        assert!(f.exists(), "{}", f.display());
    }
    let latest = std::fs::read(dir.join("latest.onnx")).unwrap();
    assert_eq!(
        latest,
        std::fs::read(dir.join("checkpoints/games_000192.onnx")).unwrap()
    );

    // The server took the checkpoints after the resume; the last one is what it serves.
    let version = content_hash(&latest);
    let published: Vec<Value> = lines(&dir, "checkpoint")
        .into_iter()
        .filter(|c| c.get("published").is_some())
        .collect();
    assert_eq!(published.len(), 2, "136 and 192 were published");
    assert_eq!(
        published.last().unwrap()["published"]["version"],
        version.as_str()
    );
    assert_eq!(
        std::fs::read(server.dir.path().join("policies/tiny.onnx")).unwrap(),
        latest,
        "the server saved the checkpoint for its restarts"
    );
    let agents = server.get_json("/agents").await;
    let listed = agents["agents"]
        .as_array()
        .unwrap()
        .iter()
        .find(|a| a["name"] == "ppo:tiny")
        .unwrap_or_else(|| panic!("ppo:tiny in {agents}"));
    assert_eq!(listed["version"], version.as_str());
    let obs = &reference_observation_strings()[0];
    let reply = server
        .post_json("/act", &json!({"agent": "ppo:tiny", "obs": obs}))
        .await;
    assert_eq!(reply["version"], version.as_str(), "{reply}");
    assert!(reply["action"].as_u64().unwrap() < 6, "{reply}");
}
