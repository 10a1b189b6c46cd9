//! The reference's HTTP agent protocol (`DockerAgentRunner`): requests exactly as its
//! `HttpAgent` sends them, answers byte for byte as Flask's `jsonify` writes them, one
//! stateful agent per route, under `/agents/<name>/` and at the root of an extra port.

use agents::registry;
use features::{featurize, NUM_FEATURES};
use integration::onnx::{argmax, margin, Mlp};
use integration::{fixtures, reference_observation_strings, TestServer};
use rules::conform::read_traces;
use rules::json::to_py_string;
use rules::Observation;
use serde_json::{json, Value};

const SUCCESS: &[u8] = b"{\"success\":true}\n";

/// A request as `HttpAgent` makes it (`requests.post(url, json=...)`): the body as Python's
/// `json.dumps` writes it, `Content-Type: application/json`.
async fn send(client: &reqwest::Client, url: &str, body: Option<&Value>) -> (u16, String, Vec<u8>) {
    let req = match body {
        Some(b) => client
            .post(url)
            .header("content-type", "application/json")
            .body(to_py_string(b)),
        None => client.get(url),
    };
    let r = req.send().await.expect("request");
    let status = r.status().as_u16();
    let ct = r
        .headers()
        .get("content-type")
        .map(|v| v.to_str().unwrap().to_string())
        .unwrap_or_default();
    (status, ct, r.bytes().await.unwrap().to_vec())
}

/// `HttpAgent.act`'s body: the observation and the action space as JSON strings.
fn action_body(obs_json: &str) -> Value {
    json!({"obs": obs_json, "action_space": "6"})
}

fn action_bytes(a: u8) -> Vec<u8> {
    format!("{{\"action\":{a}}}\n").into_bytes()
}

/// The recorded observations of seat `seat` of the first `games` games of `file`, per game,
/// while the seat is alive, as the reference's observation JSON strings.
fn games(file: &str, seat: usize, games: usize) -> Vec<Vec<String>> {
    let traces = read_traces(&fixtures().join("conformance").join(file)).unwrap();
    traces
        .iter()
        .take(games)
        .map(|t| {
            std::iter::once(t.initial_obs.as_ref())
                .chain(t.steps.iter().map(|s| s.obs.as_ref()))
                .flatten()
                .map(|all| &all[seat])
                .filter(|o| o["alive"].as_array().unwrap().contains(&json!(10 + seat)))
                .map(|o| Observation::from_json_value(o).unwrap().to_json())
                .collect()
        })
        .collect()
}

#[tokio::test]
async fn answers_are_flask_bytes_and_the_agent_keeps_state_per_route() {
    let server = TestServer::start().await;
    let client = reqwest::Client::new();
    let base = server.url("/agents/simple");

    let (status, ct, body) = send(&client, &format!("{base}/ping"), None).await;
    assert_eq!(
        (status, ct.as_str(), body.as_slice()),
        (200, "application/json", SUCCESS)
    );

    let seat = 2;
    let init = json!({"id": seat.to_string(), "game_type": "2"});
    let (status, ct, body) = send(&client, &format!("{base}/init_agent"), Some(&init)).await;
    assert_eq!(
        (status, ct.as_str(), body.as_slice()),
        (200, "application/json", SUCCESS)
    );

    // Two games with an episode end between them: the route's agent is the engine's
    // SimpleAgent seeded with the seat id, fed the same observations in order.
    let mut engine_agent = registry::create("simple", seat as u64).unwrap();
    let played = games("team_simple.jsonl.gz", seat, 2);
    let mut steps = 0;
    for game in &played {
        for obs in game.iter().take(150) {
            let want = engine_agent.act(&Observation::from_json(obs).unwrap()).id();
            let (status, ct, body) =
                send(&client, &format!("{base}/action"), Some(&action_body(obs))).await;
            assert_eq!(status, 200, "{}", String::from_utf8_lossy(&body));
            assert_eq!(ct, "application/json");
            assert_eq!(body, action_bytes(want), "step {steps}");
            steps += 1;
        }
        let (status, _, body) = send(
            &client,
            &format!("{base}/episode_end"),
            Some(&json!({"reward": "-1"})),
        )
        .await;
        assert_eq!((status, body.as_slice()), (200, SUCCESS));
        engine_agent.reset();
    }
    assert!(steps >= 100, "{steps}");

    let (status, _, body) = send(&client, &format!("{base}/shutdown"), Some(&json!({}))).await;
    assert_eq!((status, body.as_slice()), (200, SUCCESS));
}

#[tokio::test]
async fn the_reference_observation_strings_are_answered() {
    let server = TestServer::start().await;
    let client = reqwest::Client::new();
    let base = server.url("/agents/smart_simple");
    send(
        &client,
        &format!("{base}/init_agent"),
        Some(&json!({"id": "0", "game_type": "1"})),
    )
    .await;
    let mut engine_agent = registry::create("smart_simple", 0).unwrap();
    let observations = reference_observation_strings();
    for s in &observations {
        let want = engine_agent.act(&Observation::from_json(s).unwrap()).id();
        let (status, _, body) =
            send(&client, &format!("{base}/action"), Some(&action_body(s))).await;
        assert_eq!(status, 200, "{}", String::from_utf8_lossy(&body));
        assert_eq!(body, action_bytes(want));
    }
    let n = observations.len();
    assert!(n >= 40);
}

#[tokio::test]
async fn an_extra_port_serves_one_agent_at_its_root() {
    let server = TestServer::start_with(|c| c.agent_ports = vec![(0, "simple".into())]).await;
    let client = reqwest::Client::new();
    let (name, addr) = server.running.agent_addrs[0].clone();
    assert_eq!(name, "simple");
    let base = format!("http://{addr}");

    let (status, ct, body) = send(&client, &format!("{base}/ping"), None).await;
    assert_eq!(
        (status, ct.as_str(), body.as_slice()),
        (200, "application/json", SUCCESS)
    );
    let (status, _, body) = send(
        &client,
        &format!("{base}/init_agent"),
        Some(&json!({"id": "1", "game_type": "2"})),
    )
    .await;
    assert_eq!((status, body.as_slice()), (200, SUCCESS));
    let mut engine_agent = registry::create("simple", 1).unwrap();
    for obs in games("team_mixed.jsonl.gz", 0, 1)[0].iter().take(60) {
        let want = engine_agent.act(&Observation::from_json(obs).unwrap()).id();
        let (status, _, body) =
            send(&client, &format!("{base}/action"), Some(&action_body(obs))).await;
        assert_eq!(status, 200);
        assert_eq!(body, action_bytes(want));
    }
    // Only the protocol lives there.
    let (status, _, _) = send(&client, &format!("{base}/agents"), None).await;
    assert_eq!(status, 404);
    // An unknown agent for an extra port stops the start.
    let dir = tempfile::tempdir().unwrap();
    let mut c = server::ServerConfig::for_tests(dir.path());
    c.agent_ports = vec![(0, "nobody".into())];
    let err = server::app::start(c)
        .await
        .err()
        .expect("refused")
        .to_string();
    assert!(err.contains("unknown agent 'nobody'"), "{err}");
}

#[tokio::test]
async fn malformed_requests_get_a_json_400_naming_the_field() {
    let server = TestServer::start().await;
    let client = reqwest::Client::new();
    let base = server.url("/agents/simple");
    let obs = &games("team_mixed.jsonl.gz", 0, 1)[0][0];
    let mut no_board: Value = serde_json::from_str(obs).unwrap();
    no_board.as_object_mut().unwrap().remove("board");
    let cases = [
        ("action", json!({"action_space": "6"}), "obs: missing"),
        (
            "action",
            json!({"obs": "{broken", "action_space": "6"}),
            "obs: invalid JSON",
        ),
        (
            "action",
            json!({"obs": no_board.to_string()}),
            "obs.board: missing",
        ),
        ("action", json!({"obs": 3}), "obs: expected an observation"),
        ("init_agent", json!({"game_type": "2"}), "id: missing"),
        (
            "init_agent",
            json!({"id": "7", "game_type": "2"}),
            "id: 7 is not a seat",
        ),
        ("init_agent", json!({"id": "x"}), "id: expected a number"),
        (
            "init_agent",
            json!({"id": "0", "game_type": "9"}),
            "game_type: unknown game type 9",
        ),
        (
            "episode_end",
            json!({"reward": "win"}),
            "reward: expected a number",
        ),
        ("action", json!([1]), "expected a JSON object"),
    ];
    for (route, body, want) in cases {
        let (status, ct, reply) = send(&client, &format!("{base}/{route}"), Some(&body)).await;
        let reply: Value = serde_json::from_slice(&reply).unwrap();
        assert_eq!(status, 400, "{route} {body}: {reply}");
        assert_eq!(ct, "application/json");
        assert!(
            reply["error"].as_str().unwrap().contains(want),
            "{reply} lacks {want}"
        );
    }
    let r = client
        .post(format!("{base}/action"))
        .body("not json")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 400);
    // Unknown agents list the hosted ones; wrong methods are refused.
    let (status, _, reply) = send(&client, &server.url("/agents/nobody/ping"), None).await;
    assert_eq!(status, 404);
    assert!(String::from_utf8_lossy(&reply).contains("known agents are static, random, simple"));
    let (status, _, _) = send(&client, &format!("{base}/action"), None).await;
    assert_eq!(status, 405);
    // Still serving, and numbers sent plainly are accepted too.
    let (status, _, body) = send(
        &client,
        &format!("{base}/init_agent"),
        Some(&json!({"id": 0, "game_type": 2})),
    )
    .await;
    assert_eq!((status, body.as_slice()), (200, SUCCESS));
    let (status, _, _) = send(&client, &format!("{base}/action"), Some(&action_body(obs))).await;
    assert_eq!(status, 200);
}

#[tokio::test]
async fn a_policy_plays_greedily_through_the_protocol() {
    let mlp = Mlp::random(NUM_FEATURES, &[32], false, 5);
    let server = TestServer::start_with(|c| mlp.write(&c.policies.join("p.onnx")).unwrap()).await;
    let client = reqwest::Client::new();
    let base = server.url("/agents/ppo:p");
    let (status, _, body) = send(
        &client,
        &format!("{base}/init_agent"),
        Some(&json!({"id": "0", "game_type": "2"})),
    )
    .await;
    assert_eq!((status, body.as_slice()), (200, SUCCESS));
    let mut checked = 0;
    for obs in games("team_mixed.jsonl.gz", 0, 1)[0].iter().take(40) {
        let mut row = vec![0.0; NUM_FEATURES];
        featurize(&Observation::from_json(obs).unwrap(), &mut row);
        let logits = mlp.compute_logits(&row);
        let (status, _, body) =
            send(&client, &format!("{base}/action"), Some(&action_body(obs))).await;
        assert_eq!(status, 200);
        if margin(&logits) > 1e-3 {
            assert_eq!(body, action_bytes(argmax(&logits) as u8));
            checked += 1;
        }
    }
    assert!(checked > 30);
}

#[tokio::test]
async fn a_memory_policy_remembers_along_the_game_of_its_route() {
    let mlp = Mlp::remembering_the_first_enemy();
    let layout = features::Layout::EgocentricMemory;
    let server = TestServer::start_with(|c| mlp.write(&c.policies.join("m.onnx")).unwrap()).await;
    let client = reqwest::Client::new();
    let base = server.url("/agents/ppo:m");
    let (mut remembered, mut steps) = (0, 0);
    // Two games in a row on one route: the second starts with nothing remembered.
    for seed in [1, 2] {
        let mut memory = features::memory::Memory::new();
        for obs in integration::simple_game_seen_by_seat_0(seed, 300) {
            let o = Observation::from_json(&obs).unwrap();
            let mut row = vec![0.0; layout.row_len()];
            layout.featurize_remembering(&o, &mut memory, &mut row);
            let want = argmax(&mlp.compute_logits(&row)) as u8;
            layout.featurize(&o, &mut row);
            remembered += (want != argmax(&mlp.compute_logits(&row)) as u8) as usize;
            let (status, _, body) =
                send(&client, &format!("{base}/action"), Some(&action_body(&obs))).await;
            assert_eq!(status, 200);
            assert_eq!(
                body,
                action_bytes(want),
                "game {seed}, step {}",
                o.step_count
            );
            steps += 1;
        }
    }
    assert!(
        remembered > 0 && remembered < steps,
        "{remembered} of {steps}"
    );
}
