//! The ladder and the viewer's endpoints against the real server on a real port: hosted
//! entrants whose ratings come to order them by strength, a registered remote entrant
//! playing its ladder matches over WebSocket (and a wrong token refused), registration
//! errors that name the field, the spectator socket following a live match, replays
//! played again for the viewer, the human room option, and the pages being served.

use futures_util::StreamExt;
use integration::ws_client::{self, Client};
use integration::TestServer;
use serde_json::{json, Value};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

async fn get(s: &TestServer, path: &str) -> (u16, Value) {
    let r = reqwest::get(s.url(path)).await.expect("GET");
    let status = r.status().as_u16();
    (status, r.json().await.expect("a JSON answer"))
}

async fn post(s: &TestServer, path: &str, body: &str) -> (u16, Value) {
    let r = reqwest::Client::new()
        .post(s.url(path))
        .header("content-type", "application/json")
        .body(body.to_string())
        .send()
        .await
        .expect("POST");
    let status = r.status().as_u16();
    (status, r.json().await.expect("a JSON answer"))
}

/// Polls `GET /ladder` until `done` holds (at most `secs`); the last answer.
async fn ladder_until(s: &TestServer, secs: u64, done: impl Fn(&Value) -> bool) -> Value {
    let until = Instant::now() + Duration::from_secs(secs);
    loop {
        let (status, l) = get(s, "/ladder").await;
        assert_eq!(status, 200, "{l}");
        if done(&l) {
            return l;
        }
        assert!(
            Instant::now() < until,
            "the ladder did not get there: {l:#}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

fn entrant<'a>(l: &'a Value, name: &str) -> &'a Value {
    l["entrants"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["name"] == name)
        .unwrap_or_else(|| panic!("no entrant {name} in {l:#}"))
}

integration::on_both_backends! {
    async fn hosted_entrants_play_and_ratings_order_them_by_strength(backend: Backend) {
        let s = TestServer::start_on(backend, |c| {
            c.ladder_concurrency = 2;
            c.ladder_agents = vec!["static".into(), "simple".into(), "smart_simple".into()];
        })
        .await;
        let t = Instant::now();
        let l = ladder_until(&s, 50, |l| l["matches"].as_u64().unwrap_or(0) >= 45).await;
        eprintln!(
            "{} ladder matches in {:.1} s",
            l["matches"],
            t.elapsed().as_secs_f64()
        );
        let rating = |n: &str| entrant(&l, n)["rating"].as_f64().unwrap();
        assert!(rating("smart_simple") > rating("static"), "{l:#}");
        assert!(rating("simple") > rating("static"), "{l:#}");
        // Ordered by the conservative score; every entrant played; counts add up.
        let scores: Vec<f64> = l["entrants"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["score"].as_f64().unwrap())
            .collect();
        assert!(scores.windows(2).all(|w| w[0] >= w[1]), "{scores:?}");
        for e in l["entrants"].as_array().unwrap() {
            let g = e["games"].as_u64().unwrap();
            assert!(g > 0, "{e}");
            let sum = ["wins", "losses", "ties"].map(|k| e[k].as_u64().unwrap());
            assert_eq!(sum.iter().sum::<u64>(), g, "{e}");
            assert_eq!(e["kind"], "hosted");
            assert_eq!(e["active"], true);
        }
        assert_eq!(l["concurrency"], 2);
        // Every ladder match keeps its replay, and sides alternate: both sides get played.
        let (status, h) = get(&s, "/ladder/entrants/static?limit=5").await;
        assert_eq!(status, 200, "{h}");
        let history = h["history"].as_array().unwrap();
        assert_eq!(history.len(), 5);
        let (status, replay) = get(&s, history[0]["replay"].as_str().unwrap()).await;
        assert_eq!(status, 200, "{replay}");
        assert_eq!(replay["agents"].as_array().unwrap().len(), 4);
        let (_, full) = get(&s, "/ladder/entrants/smart_simple?limit=1000").await;
        let sides: Vec<u64> = full["history"]
            .as_array()
            .unwrap()
            .iter()
            .map(|h| h["side"].as_u64().unwrap())
            .collect();
        assert!(sides.contains(&0) && sides.contains(&1), "{sides:?}");
        let (_, m) = get(
            &s,
            &format!("/matches/{}", history[0]["match_id"].as_str().unwrap()),
        )
        .await;
        assert_eq!(m["source"], "ladder");
        assert_eq!(m["status"], "finished");
        let checked = s.check_ladder().await;
        assert_eq!(checked.entrants, 3);
        assert!(checked.matches >= 45);
        // Unknown entrants and bad limits are refused with the field named.
        let (status, e) = get(&s, "/ladder/entrants/nobody").await;
        assert_eq!((status, e["field"].as_str()), (404, Some("name")), "{e}");
        let (status, e) = get(&s, "/ladder/entrants/static?limit=x").await;
        assert_eq!((status, e["field"].as_str()), (400, Some("limit")), "{e}");
    }
}

integration::on_both_backends! {
    async fn a_registered_remote_entrant_plays_ladder_matches_over_websocket(backend: Backend) {
        let s = TestServer::start_on(backend, |c| {
            c.ladder_concurrency = 1;
            c.ladder_agents = vec!["static".into()];
            c.deadline_ms = 500;
        })
        .await;
        let (status, r) = post(&s, "/ladder/entrants", r#"{"name": "bob"}"#).await;
        assert_eq!(status, 201, "{r}");
        let token = r["token"].as_str().unwrap().to_string();
        assert_eq!(r["room"], format!("ladder:{token}"));
        assert!(token.len() >= 32);
        const MATCHES: usize = 3;
        let mut seats = Vec::new();
        for _ in 0..2 {
            let (url, room) = (s.ws_url(), r["room"].as_str().unwrap().to_string());
            seats.push(tokio::spawn(async move {
                let mut c = Client::connect(&url).await;
                let mut ends = Vec::new();
                for _ in 0..MATCHES {
                    let reply = c.join(Some(&room)).await;
                    assert_eq!(reply["intent"], 13, "{reply}");
                    let id = c.wait_start().await;
                    let agent = agents::registry::create("smart_simple", 1).unwrap();
                    let end = c.play(ws_client::engine_policy(agent)).await;
                    ends.push((id, end.reward.expect("match_end"), end.agent.unwrap()));
                }
                ends
            }));
        }
        let mut ids = Vec::new();
        for seat in seats {
            let ends = tokio::time::timeout(Duration::from_secs(60), seat)
                .await
                .expect("the remote entrant's matches end in time")
                .unwrap();
            ids.push(ends);
        }
        // Both connections played the same matches, as teammates.
        for (a, b) in ids[0].iter().zip(&ids[1]) {
            assert_eq!(a.0, b.0);
            assert_eq!(a.1, b.1, "teammates share the reward");
            assert_eq!((a.2 - 10) % 2, (b.2 - 10) % 2, "seats of one side");
            assert_ne!(a.2, b.2);
        }
        let l = ladder_until(&s, 10, |l| l["matches"].as_u64() >= Some(MATCHES as u64)).await;
        let bob = entrant(&l, "bob");
        assert_eq!(bob["kind"], "remote");
        assert_eq!(bob["games"], MATCHES);
        assert!(bob.get("token").is_none() && bob.get("token_hash").is_none());
        let (_, h) = get(&s, "/ladder/entrants/bob").await;
        let history = h["history"].as_array().unwrap();
        assert_eq!(history.len(), MATCHES);
        for row in history {
            assert_eq!(row["opponent"], "static");
            let id = row["match_id"].as_str().unwrap();
            assert!(ids[0].iter().any(|(m, _, _)| m == id));
            let (_, m) = get(&s, &format!("/matches/{id}")).await;
            let side = row["side"].as_u64().unwrap() as usize;
            assert_eq!(m["seats"][side], "remote", "{m}");
            assert_eq!(m["seats"][side + 2], "remote", "{m}");
            assert_eq!(m["seats"][1 - side], "static", "{m}");
        }
        assert_eq!(s.check_ladder().await.matches, MATCHES as u64);
    }
}

integration::on_both_backends! {
    async fn wrong_tokens_and_third_connections_are_refused_and_registration_names_the_field(backend: Backend) {
        // No hosted entrant: a remote entrant waits with nobody to play.
        let s = TestServer::start_on(backend, |c| {
            c.ladder_concurrency = 1;
            c.ladder_agents = vec!["none".into()];
        })
        .await;
        for (body, status, field) in [
            ("nope", 400, Value::Null),
            ("[1]", 400, Value::Null),
            (r#"{}"#, 400, json!("name")),
            (r#"{"name": 3}"#, 400, json!("name")),
            (r#"{"name": "a b"}"#, 400, json!("name")),
            (r#"{"name": ""}"#, 400, json!("name")),
            (r#"{"name": "ppo:x"}"#, 400, json!("name")),
            (r#"{"name": "x", "colour": 1}"#, 400, json!("colour")),
            (r#"{"name": "simple"}"#, 409, json!("name")),
        ] {
            let (got, e) = post(&s, "/ladder/entrants", body).await;
            assert_eq!(got, status, "{body}: {e}");
            assert_eq!(e["field"], field, "{body}: {e}");
            assert!(e["error"].as_str().is_some_and(|m| !m.is_empty()));
        }
        let (status, r) = post(&s, "/ladder/entrants", r#"{"name": "eve"}"#).await;
        assert_eq!(status, 201, "{r}");
        let (status, e) = post(&s, "/ladder/entrants", r#"{"name": "eve"}"#).await;
        assert_eq!((status, e["field"].as_str()), (409, Some("name")), "{e}");

        let mut wrong = Client::connect(&s.ws_url()).await;
        let reply = wrong.join(Some("ladder:not-a-token")).await;
        assert_eq!(reply["intent"], 11, "{reply}");
        assert!(reply["error"]
            .as_str()
            .unwrap()
            .contains("unknown ladder token"));
        // The connection goes on: with the right token it is registered.
        let room = r["room"].as_str().unwrap();
        assert_eq!(wrong.join(Some(room)).await["intent"], 13);
        let mut second = Client::connect(&s.ws_url()).await;
        assert_eq!(second.join(Some(room)).await["intent"], 13);
        let mut third = Client::connect(&s.ws_url()).await;
        let reply = third.join(Some(room)).await;
        assert_eq!(reply["intent"], 11, "{reply}");
        assert!(reply["error"]
            .as_str()
            .unwrap()
            .contains("already connected"));
        let (_, e) = get(&s, "/ladder/entrants/eve").await;
        assert_eq!(e["connected"], true, "{e}");
        drop(second);
        let until = Instant::now() + Duration::from_secs(10);
        loop {
            let (_, e) = get(&s, "/ladder/entrants/eve").await;
            if e["connected"] == false {
                break;
            }
            assert!(Instant::now() < until, "a closed connection still counts");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        // Nobody to play: no match was made.
        assert_eq!(get(&s, "/ladder").await.1["matches"], 0);
    }
}

/// The next text message of a spectator socket, parsed (`None` once it closes).
async fn next(ws: &mut ws_client::Ws) -> Option<Value> {
    match tokio::time::timeout(Duration::from_secs(30), ws.next()).await {
        Ok(Some(Ok(Message::Text(t)))) => Some(serde_json::from_str::<Value>(&t).unwrap()),
        Ok(Some(Ok(Message::Close(_)))) | Ok(None) => None,
        other => panic!("spectator got {other:?}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn spectators_follow_a_live_match_and_replays_play_again_for_the_viewer() {
    let s = TestServer::start().await;
    let (status, m) = post(
        &s,
        "/matches",
        r#"{"seats": ["simple", "simple", "simple", "simple"], "seed": 5, "step_ms": 4}"#,
    )
    .await;
    assert_eq!(status, 201, "{m}");
    let id = m["id"].as_str().unwrap().to_string();
    let url = format!("ws://{}/spectate/{id}", s.running.addr);
    let (mut ws, _) = tokio_tungstenite::connect_async(&url)
        .await
        .expect("spectate");
    let first = next(&mut ws).await.unwrap();
    assert_eq!(first["type"], "match", "{first}");
    let mut steps = Vec::new();
    let end = loop {
        let msg = next(&mut ws).await.expect("the end comes before the close");
        match msg["type"].as_str() {
            Some("state") => {
                let st = &msg["state"];
                assert_eq!(st["board"].as_array().unwrap().len(), 121);
                assert_eq!(st["agents"].as_array().unwrap().len(), 4);
                steps.push(st["step"].as_u64().unwrap());
            }
            Some("end") => break msg,
            other => panic!("unexpected {other:?}: {msg}"),
        }
    };
    assert!(steps.len() > 10, "{steps:?}");
    assert!(steps.windows(2).all(|w| w[0] < w[1]), "{steps:?}");
    assert_eq!(end["match"]["status"], "finished", "{end}");
    let total = end["match"]["steps"].as_u64().unwrap();
    assert_eq!(*steps.last().unwrap(), total);

    let (status, r) = get(&s, &format!("/replays/{id}/states")).await;
    assert_eq!(status, 200, "{r}");
    let states = r["states"].as_array().unwrap();
    assert_eq!(states.len() as u64, total + 1);
    assert_eq!(states[0]["step"], 0);
    assert_eq!(states.last().unwrap()["step"], total);
    assert_eq!(r["agents"], json!(["simple", "simple", "simple", "simple"]));

    // A finished match: the end at once. An unknown one: an error.
    let (mut ws, _) = tokio_tungstenite::connect_async(&url).await.unwrap();
    let Some(Ok(Message::Text(t))) = ws.next().await else {
        panic!("no answer")
    };
    assert_eq!(serde_json::from_str::<Value>(&t).unwrap()["type"], "end");
    let bad = format!("ws://{}/spectate/nope", s.running.addr);
    let (mut ws, _) = tokio_tungstenite::connect_async(&bad).await.unwrap();
    let Some(Ok(Message::Text(t))) = ws.next().await else {
        panic!("no answer")
    };
    let v: Value = serde_json::from_str(&t).unwrap();
    assert_eq!(v["type"], "error", "{v}");
    let (status, e) = get(&s, "/replays/nope/states").await;
    assert_eq!((status, e["field"].as_str()), (404, Some("id")), "{e}");
    let (status, e) = post(
        &s,
        "/matches",
        r#"{"seats": ["simple", "simple", "simple", "simple"], "step_ms": 99999}"#,
    )
    .await;
    assert_eq!((status, e["field"].as_str()), (400, Some("step_ms")), "{e}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn vs_rooms_take_a_relaxed_deadline_for_humans() {
    let s = TestServer::start().await;
    let mut c = Client::connect(&s.ws_url()).await;
    let reply = c.join(Some("vs:static?deadline_ms=0")).await;
    assert_eq!(reply["intent"], 11, "{reply}");
    assert!(reply["error"].as_str().unwrap().contains("deadline_ms"));
    let reply = c.join(Some("vs:static?deadline_ms=2500")).await;
    assert_eq!(reply["intent"], 13, "{reply}");
    let id = c.wait_start().await;
    let (_, m) = get(&s, &format!("/matches/{id}")).await;
    assert_eq!(m["deadline_ms"], 2500, "{m}");
    assert_eq!(m["seats"][1], "static");
    // Silent for a while: the step waits for us (a person thinking), up to the deadline.
    let first = c.recv().await;
    assert!(matches!(first, ws_client::Frame::Gz(_)));
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert_eq!(get(&s, &format!("/matches/{id}")).await.1["step"], 0);
}

#[tokio::test]
async fn the_viewer_pages_are_served() {
    let s = TestServer::start().await;
    for path in [
        "/viewer/",
        "/viewer/ladder",
        "/viewer/match/abc",
        "/viewer/play",
    ] {
        let r = reqwest::get(s.url(path)).await.unwrap();
        assert_eq!(r.status().as_u16(), 200, "{path}");
        let text = r.text().await.unwrap();
        assert!(text.contains("/viewer/static/app.js"), "{path}");
    }
    let r = reqwest::get(s.url("/viewer/static/app.js")).await.unwrap();
    assert!(r.headers()["content-type"]
        .to_str()
        .unwrap()
        .contains("javascript"));
    assert!(r.text().await.unwrap().contains("drawBoard"));
    let r = reqwest::get(s.url("/viewer/static/style.css"))
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 200);
    // /ladder is a page for a browser and JSON otherwise.
    let page = reqwest::Client::new()
        .get(s.url("/ladder"))
        .header("accept", "text/html,application/xhtml+xml")
        .send()
        .await
        .unwrap();
    assert!(page.text().await.unwrap().contains("<html"));
    let (status, l) = get(&s, "/ladder").await;
    assert_eq!(status, 200);
    assert_eq!(l["concurrency"], 0);
    assert_eq!(l["entrants"], json!([]));
}

integration::on_both_backends! {
    async fn each_version_of_a_hot_swapped_policy_is_its_own_entrant(backend: Backend) {
        use features::NUM_FEATURES;
        use integration::onnx::Mlp;
        let (v1, v2) = (
            Mlp::random(NUM_FEATURES, &[16], true, 1),
            Mlp::random(NUM_FEATURES, &[16], true, 2),
        );
        let s = TestServer::start_on(backend, |c| {
            c.admin_token = Some("t0ken".into());
            c.ladder_concurrency = 1;
            c.ladder_agents = vec!["static".into(), "ppo:*".into()];
            v1.write(&c.policies.join("tiny.onnx")).unwrap();
        })
        .await;
        let first = format!("ppo:tiny@{}", policy::content_hash(&v1.to_bytes()));
        ladder_until(&s, 30, |l| {
            l["entrants"]
                .as_array()
                .unwrap()
                .iter()
                .any(|e| e["name"] == first.as_str() && e["games"].as_u64() >= Some(2))
        })
        .await;
        let r = reqwest::Client::new()
            .put(s.url("/admin/policies/tiny"))
            .header("authorization", "Bearer t0ken")
            .body(v2.to_bytes())
            .send()
            .await
            .unwrap();
        assert_eq!(r.status().as_u16(), 200);
        let second = format!("ppo:tiny@{}", policy::content_hash(&v2.to_bytes()));
        let l = ladder_until(&s, 30, |l| {
            l["entrants"]
                .as_array()
                .unwrap()
                .iter()
                .any(|e| e["name"] == second.as_str() && e["games"].as_u64() >= Some(2))
        })
        .await;
        let old = entrant(&l, &first);
        assert_eq!(old["active"], false, "{old}");
        assert_eq!(old["agent"], "ppo:tiny");
        let new = entrant(&l, &second);
        assert_eq!(new["active"], true, "{new}");
        assert_eq!(new["version"], policy::content_hash(&v2.to_bytes()));
        // The old version plays no more: its games stay as they were.
        let games = old["games"].as_u64().unwrap();
        tokio::time::sleep(Duration::from_millis(300)).await;
        let (_, again) = get(&s, &format!("/ladder/entrants/{first}")).await;
        assert_eq!(again["games"].as_u64().unwrap(), games);
        s.check_ladder().await;
    }
}
