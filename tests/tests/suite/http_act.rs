//! `POST /act` and `POST /act/batch` against a real server: engine agents answer as the
//! engine's agents do, sessions keep SimpleAgent state and expire, ONNX policies answer the
//! argmax of independently computed logits (batched or not), bad input gets a clear 4xx.

use agents::registry;
use features::{Layout, NUM_FEATURES};
use integration::onnx::{argmax, margin, Mlp};
use integration::{recorded, reference_observation_strings, TestServer};
use rules::Observation;
use serde_json::{json, Value};
use std::sync::Arc;
use std::time::Duration;

async fn post(client: &reqwest::Client, url: &str, body: &Value) -> (u16, Value) {
    let r = client.post(url).json(body).send().await.expect("request");
    let status = r.status().as_u16();
    let ct = r
        .headers()
        .get("content-type")
        .map(|v| v.to_str().unwrap().to_string());
    assert_eq!(ct.as_deref(), Some("application/json"), "{url} {body}");
    (status, r.json().await.expect("JSON answer"))
}

async fn post_raw(client: &reqwest::Client, url: &str, body: &str) -> (u16, Value) {
    let r = client
        .post(url)
        .header("content-type", "application/json")
        .body(body.to_string())
        .send()
        .await
        .expect("request");
    (r.status().as_u16(), r.json().await.expect("JSON answer"))
}

fn tiny_mlp(with_value: bool) -> Mlp {
    tiny_mlp_in(Layout::Board, with_value)
}

fn tiny_mlp_in(layout: Layout, with_value: bool) -> Mlp {
    Mlp::random(layout.row_len(), &[64, 32], with_value, 11)
}

fn features(obs: &Value) -> Vec<f32> {
    features_in(Layout::Board, obs)
}

fn features_in(layout: Layout, obs: &Value) -> Vec<f32> {
    let o = Observation::from_json_value(obs).unwrap();
    let mut row = vec![0.0; layout.row_len()];
    layout.featurize(&o, &mut row);
    row
}

#[tokio::test]
async fn engine_agents_answer_as_the_engine_does_for_objects_and_strings() {
    let server = TestServer::start().await;
    let client = reqwest::Client::new();
    let url = server.url("/act");
    let obs = recorded("team_mixed.jsonl.gz", 120);
    let small = recorded("one_vs_one.jsonl.gz", 40);
    for (i, (_, _, o)) in obs.iter().chain(&small).enumerate() {
        let parsed = Observation::from_json_value(o).unwrap();
        for name in ["simple", "smart_simple", "smart_simple_nobomb", "random"] {
            let seed = 1000 + i as u64;
            let want = registry::create(name, seed).unwrap().act(&parsed).id();
            // As an object, and as the JSON string the reference's HttpAgent sends.
            let as_string = Value::String(parsed.to_json());
            for obs in [o.clone(), as_string] {
                let (status, reply) = post(
                    &client,
                    &url,
                    &json!({"agent": name, "obs": obs, "seed": seed}),
                )
                .await;
                assert_eq!(status, 200, "{reply}");
                assert_eq!(reply["action"], want, "{name} on observation {i}");
                assert_eq!(reply["agent"], name);
                assert_eq!(reply["version"], server::hosted::BUILTIN_VERSION);
            }
        }
    }
    let m = &server.running.state.metrics;
    assert!(m.counter("http_requests_total", "route=\"/act\"") >= 1280);
    assert!(m
        .render()
        .contains("pommer_act_latency_seconds_count{agent=\"simple\"}"));
}

#[tokio::test]
async fn the_reference_json_strings_are_read() {
    let server = TestServer::start().await;
    let client = reqwest::Client::new();
    let observations = reference_observation_strings();
    for s in &observations {
        let parsed = Observation::from_json(s).unwrap();
        let want = registry::create("simple", 5).unwrap().act(&parsed).id();
        let (status, reply) = post(
            &client,
            &server.url("/act"),
            &json!({"agent": "simple", "obs": s, "seed": 5}),
        )
        .await;
        assert_eq!(status, 200, "{reply}");
        assert_eq!(reply["action"], want);
    }
    let n = observations.len();
    assert!(n >= 40, "{n} observations");
}

#[tokio::test]
async fn a_session_keeps_the_simple_agent_state_across_a_game() {
    let server = TestServer::start().await;
    let client = reqwest::Client::new();
    let obs = recorded("team_simple.jsonl.gz", 4000);
    let game = &obs[0].0;
    let seq: Vec<&Value> = obs
        .iter()
        .filter(|(g, seat, _)| g == game && *seat == 0)
        .map(|(_, _, o)| o)
        .collect();
    assert!(seq.len() > 100, "{} steps", seq.len());
    let mut engine_agent = registry::create("simple", 42).unwrap();
    let mut differs_from_fresh = 0;
    for (step, o) in seq.iter().enumerate() {
        let parsed = Observation::from_json_value(o).unwrap();
        let want = engine_agent.act(&parsed).id();
        let fresh = registry::create("simple", 42).unwrap().act(&parsed).id();
        differs_from_fresh += (fresh != want) as usize;
        let (status, reply) = post(
            &client,
            &server.url("/act"),
            &json!({"agent": "simple", "obs": o, "session": "game-1/seat-0", "seed": 42}),
        )
        .await;
        assert_eq!(status, 200, "{reply}");
        assert_eq!(reply["action"], want, "step {step}");
    }
    // The session's answers are not what fresh agents would give: state was kept.
    assert!(differs_from_fresh > 0);
    assert_eq!(server.running.state.agents.session_count(), 1);

    // The session plays simple; another agent on it is refused until it expires.
    let (status, reply) = post(
        &client,
        &server.url("/act"),
        &json!({"agent": "random", "obs": seq[0], "session": "game-1/seat-0"}),
    )
    .await;
    assert_eq!(status, 409);
    assert!(reply["error"]
        .as_str()
        .unwrap()
        .contains("plays agent 'simple'"));
}

#[tokio::test]
async fn sessions_expire_when_idle() {
    let server = TestServer::start_with(|c| c.session_idle_s = 1).await;
    let client = reqwest::Client::new();
    let o = &recorded("team_mixed.jsonl.gz", 1)[0].2;
    for id in ["a", "b"] {
        let (status, _) = post(
            &client,
            &server.url("/act"),
            &json!({"agent": "smart_simple", "obs": o, "session": id}),
        )
        .await;
        assert_eq!(status, 200);
    }
    let agents = &server.running.state.agents;
    assert_eq!(agents.session_count(), 2);
    // Keep "b" in use; "a" goes idle and the sweeper drops it.
    for _ in 0..5 {
        tokio::time::sleep(Duration::from_millis(400)).await;
        post(
            &client,
            &server.url("/act"),
            &json!({"agent": "smart_simple", "obs": o, "session": "b"}),
        )
        .await;
    }
    assert_eq!(agents.session_count(), 1);
    tokio::time::sleep(Duration::from_millis(2500)).await;
    assert_eq!(agents.session_count(), 0);
    // An expired id is free again, for any agent.
    let (status, _) = post(
        &client,
        &server.url("/act"),
        &json!({"agent": "random", "obs": o, "session": "b"}),
    )
    .await;
    assert_eq!(status, 200);
}

#[tokio::test]
async fn malformed_requests_get_a_clear_4xx_and_the_server_keeps_serving() {
    let server = TestServer::start_with(|c| {
        tiny_mlp(false)
            .write(&c.policies.join("tiny.onnx"))
            .unwrap();
    })
    .await;
    let client = reqwest::Client::new();
    let url = server.url("/act");
    let o = recorded("team_mixed.jsonl.gz", 1)[0].2.clone();
    let with = |key: &str, v: Value| {
        let mut o = o.clone();
        o[key] = v;
        o
    };
    let mut no_board = o.clone();
    no_board.as_object_mut().unwrap().remove("board");
    let cases: Vec<(String, u16, &str)> = vec![
        ("".into(), 400, "empty body"),
        ("not json".into(), 400, "expected a JSON object"),
        ("[1, 2]".into(), 400, "expected a JSON object"),
        ("{\"agent\": \"simple\"".into(), 400, "invalid JSON body"),
        (json!({"obs": o}).to_string(), 400, "agent: missing"),
        (
            json!({"agent": 3, "obs": o}).to_string(),
            400,
            "agent: expected a string",
        ),
        (
            json!({"agent": "simpel", "obs": o}).to_string(),
            404,
            "known agents are static, random, simple, smart_simple, smart_simple_nobomb, talker, search, ppo:tiny",
        ),
        (json!({"agent": "simple"}).to_string(), 400, "obs: missing"),
        (
            json!({"agent": "simple", "obs": 7}).to_string(),
            400,
            "obs: expected an observation",
        ),
        (
            json!({"agent": "simple", "obs": "{not json"}).to_string(),
            400,
            "obs: invalid JSON",
        ),
        (
            json!({"agent": "simple", "obs": no_board}).to_string(),
            400,
            "obs.board: missing",
        ),
        (
            json!({"agent": "ppo:tiny", "obs": no_board}).to_string(),
            400,
            "obs.board: missing",
        ),
        (
            json!({"agent": "simple", "obs": with("board", json!([[0, 1], [1, 0], [0]]))})
                .to_string(),
            400,
            "obs.board",
        ),
        (
            json!({"agent": "simple", "obs": with("position", json!([1]))}).to_string(),
            400,
            "obs.position",
        ),
        (
            json!({"agent": "simple", "obs": with("ammo", json!("x"))}).to_string(),
            400,
            "obs.ammo: expected a number",
        ),
        (
            json!({"agent": "simple", "obs": with("game_type", json!(9))}).to_string(),
            400,
            "obs.game_type: unknown game type 9",
        ),
        (
            json!({"agent": "simple", "obs": o, "sesion": "x"}).to_string(),
            400,
            "unknown field `sesion`",
        ),
        (
            json!({"agent": "simple", "obs": o, "sample": "yes"}).to_string(),
            400,
            "sample: expected true or false",
        ),
        (
            json!({"agent": "simple", "obs": o, "seed": -1}).to_string(),
            400,
            "seed: expected a whole number",
        ),
        (
            json!({"agent": "simple", "obs": o, "session": 5}).to_string(),
            400,
            "session: expected a string",
        ),
        (
            json!({"agent": "simple", "obs": o, "session": ""}).to_string(),
            400,
            "session: must be 1 to 256 bytes",
        ),
        (
            json!({"agent": "simple", "obs": o, "sessions": ["a"]}).to_string(),
            400,
            "sessions: only for /act/batch",
        ),
    ];
    for (body, want_status, want_msg) in &cases {
        let (status, reply) = post_raw(&client, &url, body).await;
        let msg = reply["error"].as_str().unwrap_or_default();
        assert_eq!(status, *want_status, "{body:.80}: {reply}");
        assert!(
            msg.contains(want_msg),
            "{body:.80}: {msg:?} lacks {want_msg:?}"
        );
    }
    // Too large a body.
    let big = format!(
        "{{\"agent\": \"simple\", \"obs\": \"{}\"}}",
        "x".repeat(2 << 20)
    );
    let (status, reply) = post_raw(&client, &url, &big).await;
    assert_eq!(status, 413, "{reply}");
    // Still serving.
    let (status, reply) = post(&client, &url, &json!({"agent": "simple", "obs": o})).await;
    assert_eq!(status, 200, "{reply}");
    // Each refused request counts once under its status: 21 of the 22 cases are 400s (the
    // unknown agent is the one 404), and the body too large is the one 413.
    let errors = |status: &str| {
        let labels = format!("route=\"/act\",status=\"{status}\"");
        server
            .running
            .state
            .metrics
            .counter("http_errors_total", &labels)
    };
    assert_eq!(cases.len(), 22);
    assert_eq!((errors("400"), errors("404"), errors("413")), (21, 1, 1));
}

#[tokio::test]
async fn an_onnx_policy_plays_the_argmax_of_its_logits() {
    argmax_of_the_logits_of_a_policy_in(Layout::Board).await;
}

#[tokio::test]
async fn an_egocentric_policy_reads_the_layout_its_file_names() {
    argmax_of_the_logits_of_a_policy_in(Layout::Egocentric).await;
}

/// A policy of `layout` hosted by the server answers `/act`, `/act/batch` and match seats
/// with the argmax of its logits computed here from that layout's features.
async fn argmax_of_the_logits_of_a_policy_in(layout: Layout) {
    let mlp = tiny_mlp_in(layout, true);
    let server = TestServer::start_with(|c| {
        c.batch_window_us = 0;
        mlp.write(&c.policies.join("tiny.onnx")).unwrap();
    })
    .await;
    let client = reqwest::Client::new();
    let (_, agents) = {
        let r = client.get(server.url("/agents")).send().await.unwrap();
        (r.status(), r.json::<Value>().await.unwrap())
    };
    let listed = agents["agents"]
        .as_array()
        .unwrap()
        .iter()
        .find(|a| a["name"] == "ppo:tiny")
        .expect("ppo:tiny listed")
        .clone();
    assert_eq!(listed["kind"], "onnx");
    let version = policy::content_hash(&mlp.to_bytes());
    assert_eq!(listed["version"], version);

    let hosted = server.running.state.agents.policy("ppo:tiny").unwrap();
    assert!(hosted.policy.has_value());
    assert_eq!(hosted.policy.layout(), layout);
    let mut checked = 0;
    let mut clear = Vec::new();
    for (_, _, o) in recorded("team_mixed.jsonl.gz", 150)
        .into_iter()
        .chain(recorded("one_vs_one.jsonl.gz", 50))
    {
        let row = features_in(layout, &o);
        let want = mlp.compute_logits(&row);
        // tract's logits agree with the plain computation.
        let (got, values) = hosted.policy.evaluate(&row).unwrap();
        for (g, w) in got[0].iter().zip(&want) {
            assert!((*g as f64 - w).abs() < 1e-3, "{got:?} vs {want:?}");
        }
        let v = mlp.compute_value(&row).unwrap();
        assert!((values.unwrap()[0] as f64 - v).abs() < 1e-3);
        let (status, reply) = post(
            &client,
            &server.url("/act"),
            &json!({"agent": "ppo:tiny", "obs": o}),
        )
        .await;
        assert_eq!(status, 200, "{reply}");
        assert_eq!(reply["version"], version);
        if margin(&want) > 1e-3 {
            assert_eq!(reply["action"], argmax(&want), "logits {want:?}");
            checked += 1;
            if clear.len() < 20 {
                clear.push((o.clone(), argmax(&want)));
            }
        }
        // Sampled actions are actions.
        let (_, reply) = post(
            &client,
            &server.url("/act"),
            &json!({"agent": "ppo:tiny", "obs": o, "sample": true}),
        )
        .await;
        assert!(reply["action"].as_u64().unwrap() < 6);
    }
    assert!(checked >= 190, "{checked} observations with a clear argmax");
    // The batch route featurizes in the policy's layout too.
    let obs: Vec<&Value> = clear.iter().map(|(o, _)| o).collect();
    let (status, reply) = post(
        &client,
        &server.url("/act/batch"),
        &json!({"agent": "ppo:tiny", "obs": obs}),
    )
    .await;
    assert_eq!(status, 200, "{reply}");
    let want: Vec<usize> = clear.iter().map(|(_, a)| *a).collect();
    assert_eq!(reply["actions"], json!(want));
    // A match seat created by name plays the same greedy action.
    let o = &recorded("team_mixed.jsonl.gz", 1)[0].2;
    let mut seat = server.running.state.agents.create("ppo:tiny", 0).unwrap();
    let want = argmax(&mlp.compute_logits(&features_in(layout, o)));
    assert_eq!(
        seat.act(&Observation::from_json_value(o).unwrap()).id() as usize,
        want
    );
}

#[tokio::test]
async fn sampling_follows_the_policy_distribution() {
    // A policy with no hidden layer and zero weights has uniform logits.
    let mut mlp = Mlp::random(NUM_FEATURES, &[], false, 3);
    mlp.logits_layer().weight.iter_mut().for_each(|w| *w = 0.0);
    mlp.logits_layer().bias = vec![0.0, 0.0, 0.0, 0.0, 0.0, 3.0];
    let server = TestServer::start_with(|c| mlp.write(&c.policies.join("b.onnx")).unwrap()).await;
    let client = reqwest::Client::new();
    let o = &recorded("team_mixed.jsonl.gz", 1)[0].2;
    let mut counts = [0usize; 6];
    for _ in 0..300 {
        let (_, r) = post(
            &client,
            &server.url("/act"),
            &json!({"agent": "ppo:b", "obs": o, "sample": true}),
        )
        .await;
        counts[r["action"].as_u64().unwrap() as usize] += 1;
    }
    // p(bomb) = e^3 / (5 + e^3) = 0.80.
    assert!((200..=280).contains(&counts[5]), "{counts:?}");
    assert!(counts[..5].iter().all(|&c| c > 0), "{counts:?}");
    let (_, r) = post(
        &client,
        &server.url("/act"),
        &json!({"agent": "ppo:b", "obs": o}),
    )
    .await;
    assert_eq!(r["action"], 5);

    // `ppo:b+sample` samples by default (an explicit `sample` still decides), also pinned
    // to its version, and its match seats sample too, from their seed.
    let version = policy::content_hash(&mlp.to_bytes());
    let bombs = |counts: &[usize; 6]| counts[5];
    let mut counts = [0usize; 6];
    for i in 0..300 {
        let agent = if i % 2 == 0 {
            "ppo:b+sample".to_string()
        } else {
            format!("ppo:b+sample@{version}")
        };
        let (status, r) = post(
            &client,
            &server.url("/act"),
            &json!({"agent": agent, "obs": o}),
        )
        .await;
        assert_eq!(status, 200, "{r}");
        counts[r["action"].as_u64().unwrap() as usize] += 1;
    }
    assert!((200..=280).contains(&bombs(&counts)), "{counts:?}");
    let (_, r) = post(
        &client,
        &server.url("/act"),
        &json!({"agent": "ppo:b+sample", "obs": o, "sample": false}),
    )
    .await;
    assert_eq!(r["action"], 5);
    let (status, _) = post(
        &client,
        &server.url("/act"),
        &json!({"agent": "ppo:b+sample@0000000000000000", "obs": o}),
    )
    .await;
    assert_eq!(status, 404);
    let obs = Observation::from_json_value(o).unwrap();
    let agents = &server.running.state.agents;
    let mut sampled = agents.create("ppo:b+sample", 7).unwrap();
    let mut greedy = agents.create("ppo:b", 7).unwrap();
    let mut counts = [0usize; 6];
    for _ in 0..300 {
        counts[sampled.act(&obs).id() as usize] += 1;
        assert_eq!(greedy.act(&obs).id(), 5);
    }
    assert!((200..=280).contains(&bombs(&counts)), "{counts:?}");
    assert!(counts[..5].iter().any(|&c| c > 0), "{counts:?}");
}

#[tokio::test]
async fn act_batch_answers_as_single_requests_do() {
    let mlp = tiny_mlp(false);
    let server =
        TestServer::start_with(|c| mlp.write(&c.policies.join("tiny.onnx")).unwrap()).await;
    let client = reqwest::Client::new();
    let obs: Vec<Value> = recorded("team_mixed.jsonl.gz", 60)
        .into_iter()
        .map(|(_, _, o)| o)
        .collect();
    // Engine agents: fresh agent i seeded seed + i.
    let (status, reply) = post(
        &client,
        &server.url("/act/batch"),
        &json!({"agent": "smart_simple", "obs": obs, "seed": 100}),
    )
    .await;
    assert_eq!(status, 200, "{reply}");
    let actions = reply["actions"].as_array().unwrap();
    assert_eq!(actions.len(), obs.len());
    for (i, o) in obs.iter().enumerate() {
        let want = registry::create("smart_simple", 100 + i as u64)
            .unwrap()
            .act(&Observation::from_json_value(o).unwrap())
            .id();
        assert_eq!(actions[i], want, "observation {i}");
    }
    // A policy: one inference for the lot.
    let strings: Vec<Value> = obs
        .iter()
        .map(|o| Value::String(Observation::from_json_value(o).unwrap().to_json()))
        .collect();
    let (status, reply) = post(
        &client,
        &server.url("/act/batch"),
        &json!({"agent": "ppo:tiny", "obs": strings}),
    )
    .await;
    assert_eq!(status, 200, "{reply}");
    for (i, o) in obs.iter().enumerate() {
        let want = mlp.compute_logits(&features(o));
        if margin(&want) > 1e-3 {
            assert_eq!(reply["actions"][i], argmax(&want));
        }
    }
    // Sessions per observation; null for none.
    let game: Vec<Value> = recorded("team_simple.jsonl.gz", 400)
        .into_iter()
        .filter(|(_, seat, _)| *seat == 1)
        .map(|(_, _, o)| o)
        .take(30)
        .collect();
    let mut engine_agent = registry::create("simple", 9).unwrap();
    for (step, pair) in game.chunks(2).enumerate() {
        let (status, reply) = post(
            &client,
            &server.url("/act/batch"),
            &json!({"agent": "simple", "obs": pair, "sessions": ["s", null], "seed": 9}),
        )
        .await;
        assert_eq!(status, 200, "{reply}");
        let want = engine_agent
            .act(&Observation::from_json_value(&pair[0]).unwrap())
            .id();
        assert_eq!(reply["actions"][0], want, "step {step}");
        if pair.len() == 2 {
            let fresh = registry::create("simple", 10)
                .unwrap()
                .act(&Observation::from_json_value(&pair[1]).unwrap())
                .id();
            assert_eq!(reply["actions"][1], fresh);
        }
    }
    // Errors name the observation.
    let mut bad = obs[..3].to_vec();
    bad[1]["board"] = json!("x");
    for (body, want) in [
        (
            json!({"agent": "simple", "obs": bad}),
            "obs[1].board: expected a list",
        ),
        (
            json!({"agent": "simple", "obs": []}),
            "obs: the list is empty",
        ),
        (
            json!({"agent": "simple", "obs": obs[0]}),
            "obs: expected a list of observations",
        ),
        (
            json!({"agent": "simple", "obs": obs[..2], "sessions": ["a"]}),
            "sessions: 1 ids for 2 observations",
        ),
        (
            json!({"agent": "simple", "obs": obs[..2], "session": "a"}),
            "session: /act/batch takes 'sessions'",
        ),
    ] {
        let (status, reply) = post(&client, &server.url("/act/batch"), &body).await;
        assert_eq!(status, 400, "{reply}");
        assert!(
            reply["error"].as_str().unwrap().contains(want),
            "{reply} lacks {want}"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_requests_with_batching_give_the_same_answers() {
    let mlp = tiny_mlp(false);
    let server = TestServer::start_with(|c| {
        c.batch_window_us = 3000;
        c.max_batch = 16;
        mlp.write(&c.policies.join("tiny.onnx")).unwrap();
        mlp.write_tract(&c.policies.join("tiny_tract.onnx"))
            .unwrap();
    })
    .await;
    let agents = &server.running.state.agents;
    // The plain MLP skips zeros and is computed on each request's task; the same network
    // as a graph only tract runs is batched.
    let inline = agents.policy("ppo:tiny").unwrap();
    assert!(inline.policy.skips_zeros() && inline.batcher.is_none());
    let tract = agents.policy("ppo:tiny_tract").unwrap();
    assert!(!tract.policy.skips_zeros());
    let client = reqwest::Client::new();
    let obs: Vec<Value> = recorded("team_mixed.jsonl.gz", 200)
        .into_iter()
        .map(|(_, _, o)| o)
        .collect();
    for agent in ["ppo:tiny_tract", "ppo:tiny"] {
        let mut tasks = Vec::new();
        for o in obs.clone() {
            let client = client.clone();
            let url = server.url("/act");
            tasks.push(tokio::spawn(async move {
                post(&client, &url, &json!({"agent": agent, "obs": o})).await
            }));
        }
        for (o, t) in obs.iter().zip(tasks) {
            let (status, reply) = t.await.unwrap();
            assert_eq!(status, 200, "{reply}");
            let want = mlp.compute_logits(&features(o));
            if margin(&want) > 1e-3 {
                assert_eq!(reply["action"], argmax(&want), "{agent}");
            }
        }
    }
    let stats = tract.batcher.as_ref().expect("batching on").stats();
    use std::sync::atomic::Ordering::Relaxed;
    assert_eq!(stats.rows.load(Relaxed), 200);
    assert!(stats.largest.load(Relaxed) <= 16);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn announced_requests_are_gathered_into_one_inference() {
    use policy::Policy;
    use server::batcher::Batcher;
    use std::sync::atomic::Ordering::Relaxed;
    let mlp = tiny_mlp(false);
    let policy = Arc::new(Policy::from_bytes("ppo:tiny", &mlp.to_tract_bytes()).unwrap());
    // A window far longer than the test: the batch closes because every announced
    // request is in, not because time ran out.
    let batcher = Arc::new(Batcher::new(policy, Duration::from_secs(30), 16));
    let obs: Vec<Value> = recorded("team_mixed.jsonl.gz", 8)
        .into_iter()
        .map(|(_, _, o)| o)
        .collect();
    let tickets: Vec<_> = obs.iter().map(|_| batcher.announce()).collect();
    let started = std::time::Instant::now();
    let tasks: Vec<_> = obs
        .iter()
        .zip(tickets)
        .map(|(o, t)| {
            let (b, row) = (batcher.clone(), features(o).into_boxed_slice());
            tokio::spawn(async move { b.logits(t, row).await })
        })
        .collect();
    for (o, t) in obs.iter().zip(tasks) {
        let got = t.await.unwrap().unwrap();
        let want = mlp.compute_logits(&features(o));
        for (g, w) in got.iter().zip(&want) {
            assert!((*g as f64 - w).abs() < 1e-4, "{got:?} vs {want:?}");
        }
    }
    assert!(started.elapsed() < Duration::from_secs(10));
    let stats = batcher.stats();
    assert_eq!(stats.batches.load(Relaxed), 1, "one inference for all 8");
    assert_eq!(stats.largest.load(Relaxed), 8);

    // Twenty more than the largest batch: split into batches of at most 16.
    let tickets: Vec<_> = (0..20).map(|_| batcher.announce()).collect();
    let row = features(&obs[0]);
    let tasks: Vec<_> = tickets
        .into_iter()
        .map(|t| {
            let (b, row) = (batcher.clone(), row.clone().into_boxed_slice());
            tokio::spawn(async move { b.logits(t, row).await })
        })
        .collect();
    for t in tasks {
        t.await.unwrap().unwrap();
    }
    assert_eq!(stats.rows.load(Relaxed), 28);
    assert_eq!(stats.largest.load(Relaxed), 16);
    assert!(stats.batches.load(Relaxed) >= 3);
}

#[tokio::test]
async fn a_lone_client_does_not_wait_for_the_batch_window() {
    let mlp = tiny_mlp(false);
    let server = TestServer::start_with(|c| {
        c.batch_window_us = 300_000;
        mlp.write_tract(&c.policies.join("tiny.onnx")).unwrap();
    })
    .await;
    let hosted = server.running.state.agents.policy("ppo:tiny").unwrap();
    assert!(hosted.batcher.is_some(), "a tract file is batched");
    let client = reqwest::Client::new();
    let obs = recorded("team_mixed.jsonl.gz", 20);
    let t = std::time::Instant::now();
    for (_, _, o) in &obs {
        let (status, _) = post(
            &client,
            &server.url("/act"),
            &json!({"agent": "ppo:tiny", "obs": o}),
        )
        .await;
        assert_eq!(status, 200);
    }
    // 20 windows would take 6 s.
    assert!(t.elapsed() < Duration::from_secs(3), "{:?}", t.elapsed());
}

#[tokio::test]
async fn a_policy_trained_behind_the_action_filter_is_served_behind_it() {
    // Zero weights and a bias on Stop: the policy always wants to stand still.
    let mut stay = Mlp::random(NUM_FEATURES, &[], false, 5);
    stay.logits_layer().weight.iter_mut().for_each(|w| *w = 0.0);
    stay.logits_layer().bias = vec![4.0, 0.0, 0.0, 0.0, 0.0, -1.0];
    let mut filtered = stay.clone();
    filtered.action_filter = true;
    let server = TestServer::start_with(|c| {
        stay.write(&c.policies.join("stay.onnx")).unwrap();
        filtered.write(&c.policies.join("stay_safe.onnx")).unwrap();
    })
    .await;
    // Recorded observations where standing still is definitely suicidal, and some are not.
    let all = recorded("team_mixed.jsonl.gz", 4000);
    let parse = |o: &Value| Observation::from_json_value(o).unwrap();
    let deadly: Vec<&Value> = all
        .iter()
        .map(|(_, _, o)| o)
        .filter(|o| agents::safety::is_suicidal(&parse(o), rules::Action::Stop))
        .take(20)
        .collect();
    assert!(deadly.len() >= 5, "only {} such observations", deadly.len());
    let client = reqwest::Client::new();
    let url = server.url("/act");
    for o in &deadly {
        let (_, r) = post(&client, &url, &json!({"agent": "ppo:stay", "obs": o})).await;
        assert_eq!(r["action"], 0, "unfiltered: Stop whatever happens");
        let (_, r) = post(&client, &url, &json!({"agent": "ppo:stay_safe", "obs": o})).await;
        let a = r["action"].as_u64().unwrap() as u8;
        let mut logits = [4.0, 0.0, 0.0, 0.0, 0.0, -1.0];
        let all_deadly = agents::safety::block_suicidal(&parse(o), &mut logits) == 0;
        assert_eq!(a as usize, argmax(&logits.map(|v| v as f64)), "{r}");
        assert!(
            all_deadly || a != 0,
            "filtered: not Stop when Stop kills ({r})"
        );
    }
    // The batch route and the hosted agent (as in matches) apply it too.
    let obs: Vec<&Value> = deadly.clone();
    let (_, r) = post(
        &client,
        &server.url("/act/batch"),
        &json!({"agent": "ppo:stay_safe", "obs": obs}),
    )
    .await;
    for (o, a) in deadly.iter().zip(r["actions"].as_array().unwrap()) {
        let mut seat = server
            .running
            .state
            .agents
            .create("ppo:stay_safe", 0)
            .unwrap();
        assert_eq!(seat.act(&parse(o)).id() as u64, a.as_u64().unwrap());
    }
    // Where nothing is deadly, the filter changes nothing.
    let calm = all
        .iter()
        .map(|(_, _, o)| o)
        .find(|o| !agents::safety::suicidal_actions(&parse(o)).contains(&true))
        .expect("a calm observation");
    let (_, r) = post(
        &client,
        &url,
        &json!({"agent": "ppo:stay_safe", "obs": calm}),
    )
    .await;
    assert_eq!(r["action"], 0);
}

#[tokio::test]
async fn a_memory_policy_remembers_enemies_out_of_view_within_a_session() {
    let mlp = Mlp::remembering_the_first_enemy();
    let server = TestServer::start_with(|c| {
        c.batch_window_us = 0;
        mlp.write(&c.policies.join("memo.onnx")).unwrap();
    })
    .await;
    let client = reqwest::Client::new();
    let (mut remembered, mut checked) = (0, 0);
    for g in 0..4 {
        let mut memory = features::memory::Memory::new();
        let session = format!("game-{g}");
        for o in integration::simple_game_seen_by_seat_0(g, 300) {
            let parsed = Observation::from_json(&o).unwrap();
            let o = Value::String(o);
            let mut row = vec![0.0; Layout::EgocentricMemory.row_len()];
            Layout::EgocentricMemory.featurize_remembering(&parsed, &mut memory, &mut row);
            let want = argmax(&mlp.compute_logits(&row));
            Layout::EgocentricMemory.featurize(&parsed, &mut row);
            let in_view = argmax(&mlp.compute_logits(&row));
            remembered += (want != in_view) as usize;
            // Odd games go through the batch route, one observation per request.
            let (status, reply) = if g % 2 == 0 {
                let body = json!({"agent": "ppo:memo", "obs": o, "session": session});
                post(&client, &server.url("/act"), &body).await
            } else {
                let body = json!({"agent": "ppo:memo", "obs": [o], "sessions": [session]});
                let (status, mut reply) = post(&client, &server.url("/act/batch"), &body).await;
                reply["action"] = reply["actions"][0].clone();
                (status, reply)
            };
            assert_eq!(status, 200, "{reply}");
            assert_eq!(
                reply["action"], want,
                "game {g}, step {}",
                parsed.step_count
            );
            // Without a session only what is in view counts.
            let (_, reply) = post(
                &client,
                &server.url("/act"),
                &json!({"agent": "ppo:memo", "obs": o}),
            )
            .await;
            assert_eq!(
                reply["action"], in_view,
                "game {g}, step {}",
                parsed.step_count
            );
            checked += 1;
        }
    }
    assert!(
        remembered > 0 && remembered < checked,
        "{remembered} of {checked} steps played on memory alone"
    );
    // A memory session is the policy's: an engine agent may not take it over.
    let o = &integration::simple_game_seen_by_seat_0(0, 1)[0];
    let (status, reply) = post(
        &client,
        &server.url("/act"),
        &json!({"agent": "simple", "obs": o, "session": "game-0"}),
    )
    .await;
    assert_eq!(status, 409, "{reply}");
}
