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

/// The games at which `lines` (checkpoint or update lines of metrics.jsonl) were written.
fn games_of<'a>(lines: impl IntoIterator<Item = &'a Value>) -> Vec<u64> {
    lines
        .into_iter()
        .map(|l| l["games"].as_u64().unwrap())
        .collect()
}

/// The content hash of a checkpoint file: the version the server gives it.
fn version_of(dir: &Path, file: &str) -> String {
    content_hash(&std::fs::read(dir.join(file)).unwrap())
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
    // 30 imitation games, the last 20% (6) held out.
    let imitation: Value =
        serde_json::from_slice(&std::fs::read(dir.join("imitation.json")).unwrap()).unwrap();
    assert_eq!(imitation["games"], 30, "{imitation}");
    assert_eq!(imitation["holdout_games"], 6, "{imitation}");
    assert!(
        imitation["train_samples"].as_u64().unwrap() > 0,
        "{imitation}"
    );
    assert_eq!(
        std::fs::read(dir.join("ppo18.onnx")).unwrap(),
        std::fs::read(dir.join("start_policy.onnx")).unwrap(),
        "the start policy plays PPO-18"
    );
    assert_eq!(lines(&dir, "game").len(), 104);
    // Checkpoints at the start, the warm-up's end (8), the first cycle past 64 games (72)
    // and the stop (104): every upload refused.
    let refused = lines(&dir, "checkpoint");
    assert_eq!(games_of(&refused), [0, 8, 72, 104]);
    assert_eq!(first.checkpoints.len(), 4, "{:?}", first.checkpoints);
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
    // Then phase 1: 95% of 192 is 182.4 and 4 × 45.6 round up by largest remainder to
    // 46 games per opponent, 184 in all.
    assert!(games[8..].iter().all(|g| g["phase"] == "phase1"));
    for o in ["static", "smart_simple", "smart_simple_nobomb", "ppo18"] {
        let n = games[8..].iter().filter(|g| g["opponent"] == o).count();
        assert_eq!(n, 46, "{o}");
    }
    // Each game line is what the reference's Team rules and Eq. 1 allow.
    let number = |g: &Value, field: &str| g[field].as_f64().unwrap_or_else(|| panic!("{g}"));
    for g in &games {
        let (length, survivors) = (number(g, "length"), number(g, "survivors"));
        assert!((1.0..=800.0).contains(&length), "{g}");
        // E is +1 for both learning seats on a win, -1 on a loss or a tie.
        match g["result"].as_str().unwrap() {
            "win" => assert!(number(g, "env_reward") == 1.0 && survivors >= 1.0, "{g}"),
            "loss" => assert!(number(g, "env_reward") == -1.0 && survivors == 0.0, "{g}"),
            "tie" => assert!(
                number(g, "env_reward") == -1.0 && (length == 800.0 || survivors == 0.0),
                "{g}"
            ),
            other => panic!("result {other} in {g}"),
        }
        // Eq. 1 with the default weights: total = T + 0.5·E + 0.5·K, T = explore +
        // power-ups + wood (means over the two seats, so the sums hold for the means).
        let t = number(g, "intermediate_reward");
        let parts =
            number(g, "explore_reward") + number(g, "powerup_reward") + number(g, "wood_reward");
        assert!((t - parts).abs() < 1e-4, "{g}");
        let total = t + 0.5 * number(g, "env_reward") + 0.5 * number(g, "kill_reward");
        assert!((number(g, "total_reward") - total).abs() < 1e-4, "{g}");
    }
    // One update per cycle, none lost or repeated by the resume: the 8-game warm-up
    // (value only), then cycles of 32 games, the last of 24.
    let updates = lines(&dir, "update");
    assert_eq!(games_of(&updates), [8, 40, 72, 104, 136, 168, 192]);
    let cycles: Vec<u64> = updates
        .iter()
        .map(|u| u["cycle"].as_u64().unwrap())
        .collect();
    assert_eq!(cycles, (1..=7).collect::<Vec<_>>());
    let mut first_game = 0;
    for (i, u) in updates.iter().enumerate() {
        assert_eq!(u["value_only"], i == 0, "{u}");
        assert_eq!(u["phase"], if i == 0 { "warmup" } else { "phase1" }, "{u}");
        // A sample per step of each living learning seat: at least one per seat and
        // game, at most two per step of the cycle's games.
        let end = u["games"].as_u64().unwrap();
        let cycle_games = || {
            games
                .iter()
                .filter(|g| (first_game..end).contains(&g["index"].as_u64().unwrap()))
        };
        let steps: f64 = cycle_games().map(|g| number(g, "length")).sum();
        let samples = number(u, "samples");
        let n = cycle_games().count() as f64;
        assert!(
            samples >= 2.0 * n && samples <= 2.0 * steps,
            "{samples} samples, {n} games, {steps} steps: {u}"
        );
        first_game = end;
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

    let checkpoints = lines(&dir, "checkpoint");
    assert_eq!(games_of(&checkpoints), [0, 8, 72, 104, 136, 192]);
    let labels: Vec<&str> = checkpoints
        .iter()
        .map(|c| c["label"].as_str().unwrap())
        .collect();
    assert_eq!(
        labels,
        [
            "start",
            "end of warmup",
            "periodic",
            "stop",
            "periodic",
            "end of phase1"
        ]
    );

    // The server took the checkpoints after the resume, each at the content hash of the
    // file written; the last one is what it serves.
    let version = content_hash(&latest);
    let published: Vec<&Value> = checkpoints
        .iter()
        .filter(|c| c.get("published").is_some())
        .collect();
    assert_eq!(games_of(published.iter().copied()), [136, 192]);
    for c in &published {
        let file = format!("checkpoints/{}", c["file"].as_str().unwrap());
        assert_eq!(
            c["published"]["version"],
            version_of(&dir, &file).as_str(),
            "{c}"
        );
        assert_eq!(c["published"]["agent"], "ppo:tiny", "{c}");
    }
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

/// `(index, opponent, result, length, total reward)` of every game line of a run.
fn games_played(dir: &Path) -> Vec<(u64, String, String, u64, String)> {
    lines(dir, "game")
        .iter()
        .map(|g| {
            (
                g["index"].as_u64().unwrap(),
                g["opponent"].as_str().unwrap().to_string(),
                g["result"].as_str().unwrap().to_string(),
                g["length"].as_u64().unwrap(),
                g["total_reward"].to_string(),
            )
        })
        .collect()
}

/// Self-play against the run's own past checkpoints (`past`): every checkpoint but a
/// stop's joins the pool, so a run stopped and resumed plays the games of an unbroken one.
#[test]
fn past_games_are_drawn_from_the_runs_checkpoints_the_same_across_a_stop() {
    let tmp = tempfile::tempdir().unwrap();
    let curriculum = tmp.path().join("selfplay.toml");
    std::fs::write(
        &curriculum,
        "warmup_games = 8\n\n[[phase]]\nname = \"selfplay\"\ngames = 184\nmix = { past = 3, static = 1 }\n",
    )
    .unwrap();
    let config = || Config {
        checkpoint_every: 48,
        curriculum_file: Some(curriculum.clone()),
        ..tiny_config()
    };
    let quiet = |stop_after| RunOptions {
        publish: None,
        stop_after,
        progress: false,
    };
    let unbroken = tmp.path().join("unbroken");
    let report = trainer::run::train(&unbroken, config(), quiet(None)).unwrap();
    assert!(report.finished);
    // Stopped at 136 games, which is no periodic checkpoint (those are 72, 104, 168).
    let broken = tmp.path().join("broken");
    let first = trainer::run::train(&broken, config(), quiet(Some(110))).unwrap();
    assert_eq!(first.games, 136);
    trainer::run::resume(&broken, quiet(None)).unwrap();

    let games = games_played(&unbroken);
    assert_eq!(games.len(), 192);
    let past = games.iter().filter(|g| g.1 == "past").count();
    assert!(
        (120..=140).contains(&past),
        "{past} past games of 184 at 3:1"
    );
    let resumed = games_played(&broken);
    assert_eq!(resumed.len(), games.len());
    if let Some((a, b)) = games.iter().zip(&resumed).find(|(a, b)| a != b) {
        panic!("the resumed run played another game: {b:?} where the unbroken one played {a:?}");
    }

    let progress = |dir: &Path| -> Value {
        serde_json::from_slice(&std::fs::read(dir.join("state/progress.json")).unwrap()).unwrap()
    };
    let pool: Vec<String> = [0, 8, 72, 104, 168, 192]
        .iter()
        .map(|g| format!("games_{g:06}.onnx"))
        .collect();
    for dir in [&unbroken, &broken] {
        assert_eq!(progress(dir)["past"], json!(pool), "{}", dir.display());
    }
    assert!(
        progress(&broken)["checkpoints"]
            .as_array()
            .unwrap()
            .contains(&json!("games_000136.onnx")),
        "the stop was checkpointed, outside the pool"
    );
}
