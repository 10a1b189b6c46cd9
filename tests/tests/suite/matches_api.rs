//! `POST /matches`, `GET /matches`, `GET /matches/<id>`, `GET /replays/<id>` against the
//! real server: hosted matches that finish and store their replays, remote seats filled
//! over WebSocket, errors that name the bad field, and a restart on the same data.

use integration::ws_client::{self, Client};
use integration::TestServer;
use rules::replay::Replay;
use rules::{Config, Game};
use serde_json::{json, Value};
use std::time::Duration;

async fn post(s: &TestServer, body: &str) -> (u16, Value) {
    let r = reqwest::Client::new()
        .post(s.url("/matches"))
        .header("content-type", "application/json")
        .body(body.to_string())
        .send()
        .await
        .expect("POST /matches");
    let status = r.status().as_u16();
    (status, r.json().await.expect("a JSON answer"))
}

async fn get(s: &TestServer, path: &str) -> (u16, Value) {
    let r = reqwest::get(s.url(path)).await.expect("GET");
    let status = r.status().as_u16();
    (status, r.json().await.expect("a JSON answer"))
}

async fn replay(s: &TestServer, id: &str) -> Replay {
    let (status, v) = get(s, &format!("/replays/{id}")).await;
    assert_eq!(status, 200, "{v}");
    serde_json::from_value(v).expect("an engine replay")
}

integration::on_both_backends! {
    async fn hosted_matches_finish_and_store_replays_that_resimulate(backend: Backend) {
        let s = TestServer::start_on(backend, |_| {}).await;
        let body = r#"{"env": "team", "seats": ["simple", "static", "simple", "static"], "seed": 7}"#;
        let (status, created) = post(&s, body).await;
        assert_eq!(status, 201, "{created}");
        let id = created["id"].as_str().unwrap().to_string();
        assert_eq!(created["status"], "running");
        assert_eq!(created["seed"], 7);
        assert_eq!(created["env"], "PommeTeamCompetition-v0");
        assert_eq!(created["source"], "api");
        assert!(created["room"].is_null());

        let m = s.finished(&id, 30).await;
        assert_eq!(m["seats"], json!(["simple", "static", "simple", "static"]));
        let r = replay(&s, &id).await;
        let (_, outcome) = r.resimulate().unwrap();
        let outcome = outcome.unwrap();
        assert_eq!(json!(outcome.rewards()), m["rewards"]);
        assert_eq!(outcome.info.result.name(), m["result"]);
        assert_eq!(json!(outcome.info.winners.to_vec()), m["winners"]);
        assert_eq!(r.steps as u64, m["steps"].as_u64().unwrap());
        assert_eq!(r.agents, ["simple", "static", "simple", "static"]);
        // The board of seed 7.
        let game = Game::new(Config::team()).unwrap();
        assert_eq!(r.board, game.new_initial_state(7).board.to_rows());
        assert!(m["timings"]["wall_ms"].as_f64().unwrap() > 0.0);
        assert_eq!(m["timings"]["seats"][0]["kind"], "hosted");

        // The same seed plays the same game again.
        let (_, again) = post(&s, body).await;
        let id2 = again["id"].as_str().unwrap().to_string();
        let m2 = s.finished(&id2, 30).await;
        assert_eq!(m2["steps"], m["steps"]);
        assert_eq!(replay(&s, &id2).await.actions, r.actions);

        // Listed, most recent first; limit and offset.
        let (_, list) = get(&s, "/matches").await;
        let ids: Vec<&str> = list["matches"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["id"].as_str().unwrap())
            .collect();
        assert_eq!(ids, [id2.as_str(), id.as_str()]);
        let (_, one) = get(&s, "/matches?limit=1&offset=1").await;
        assert_eq!(one["matches"][0]["id"], id);

        // FFA and 1v1 with a random seed.
        let (status, ffa) = post(
            &s,
            r#"{"env": "ffa", "seats": ["static", "random", "static", "random"]}"#,
        )
        .await;
        assert_eq!(status, 201, "{ffa}");
        let m = s.finished(ffa["id"].as_str().unwrap(), 30).await;
        assert_eq!(m["env"], "PommeFFACompetition-v0");
        let (status, duel) = post(
            &s,
            r#"{"env": "OneVsOne-v0", "seats": ["simple", "simple"]}"#,
        )
        .await;
        assert_eq!(status, 201, "{duel}");
        let id = duel["id"].as_str().unwrap();
        s.finished(id, 30).await;
        replay(&s, id).await.resimulate().unwrap();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_requests_are_answered_4xx_naming_the_field() {
    let s = TestServer::start().await;
    let cases: [(&str, Option<&str>, &str); 11] = [
        ("{", None, "not JSON"),
        ("[]", None, "object"),
        (
            r#"{"seats": ["static"], "env": "chess"}"#,
            Some("env"),
            "unknown env 'chess'",
        ),
        (r#"{"env": 3, "seats": []}"#, Some("env"), "string"),
        (r#"{}"#, Some("seats"), "missing"),
        (r#"{"seats": "static"}"#, Some("seats"), "list"),
        (
            r#"{"seats": ["static", "static", "static"]}"#,
            Some("seats"),
            "4 seats, 3 given",
        ),
        (
            r#"{"seats": ["static", "simpel", "static", "static"]}"#,
            Some("seats[1]"),
            "unknown agent 'simpel'",
        ),
        (
            r#"{"seats": ["static", 1, "static", "static"]}"#,
            Some("seats[1]"),
            "agent name",
        ),
        (
            r#"{"seats": ["static", "static", "static", "static"], "seed": -1}"#,
            Some("seed"),
            "integer",
        ),
        (
            r#"{"seats": ["static", "static", "static", "static"], "deadline_ms": 0}"#,
            Some("deadline_ms"),
            "1..=",
        ),
    ];
    for (body, field, words) in cases {
        let (status, v) = post(&s, body).await;
        assert_eq!(status, 400, "{body} -> {v}");
        assert_eq!(v["field"].as_str(), field, "{body} -> {v}");
        assert!(
            v["error"].as_str().unwrap().contains(words),
            "{body} -> {v}"
        );
    }
    let (_, v) = post(&s, r#"{"seats": ["static", "simpel", "static", "static"]}"#).await;
    let known: Vec<&str> = v["known"]
        .as_array()
        .unwrap()
        .iter()
        .map(|k| k.as_str().unwrap())
        .collect();
    assert!(
        known.contains(&"simple") && known.contains(&"static"),
        "{v}"
    );
    let (status, v) = post(
        &s,
        r#"{"seats": ["static", "static", "static", "static"], "sead": 1}"#,
    )
    .await;
    assert_eq!((status, v["field"].as_str()), (400, Some("sead")));

    let (status, v) = get(&s, "/matches/0000000000").await;
    assert_eq!(status, 404);
    assert_eq!(v["error"], "no match '0000000000'");
    let (status, _) = get(&s, "/replays/0000000000").await;
    assert_eq!(status, 404);
    let (status, v) = get(&s, "/matches?limit=abc").await;
    assert_eq!((status, v["field"].as_str()), (400, Some("limit")));
    let (status, _) = get(&s, "/matches?limit=5000").await;
    assert_eq!(status, 400);
}

integration::on_both_backends! {
    async fn remote_seats_are_filled_by_websocket_players_joining_the_match_room(backend: Backend) {
        let s = TestServer::start_on(backend, |_| {}).await;
        let (status, created) = post(
            &s,
            r#"{"seats": ["remote", "static", "remote", "static"], "deadline_ms": 2000, "seed": 3}"#,
        )
        .await;
        assert_eq!(status, 201, "{created}");
        let id = created["id"].as_str().unwrap().to_string();
        assert_eq!(created["status"], "waiting");
        assert_eq!(created["room"], format!("match:{id}"));
        assert_eq!(created["owner"], "anonymous");
        let join = created["join"].as_array().unwrap();
        let token_seats: Vec<u64> = join.iter().map(|j| j["seat"].as_u64().unwrap()).collect();
        assert_eq!(token_seats, [0, 2], "a token per remote seat");
        let rooms: Vec<String> = join
            .iter()
            .map(|j| {
                let token = j["token"].as_str().unwrap();
                assert_eq!(token.len(), 32);
                assert_eq!(j["room"], format!("match:{id}:{token}"));
                j["room"].as_str().unwrap().to_string()
            })
            .collect();
        let (_, shown) = get(&s, &format!("/matches/{id}")).await;
        assert_eq!(shown["status"], "waiting");
        let (_, listed) = get(&s, "/matches").await;
        for token in join.iter().map(|j| j["token"].as_str().unwrap()) {
            for seen in [&shown, &listed] {
                assert!(!seen.to_string().contains(token), "a token shown: {seen}");
            }
        }
        let (status, _) = get(&s, &format!("/replays/{id}")).await;
        assert_eq!(status, 404);
        // Without a seat's token, or with a made-up one, the match is not joined.
        let mut outsider = Client::connect(&s.ws_url()).await;
        for room in [
            format!("match:{id}"),
            format!("match:{id}:{}", "0".repeat(32)),
        ] {
            let reply = outsider.join(Some(&room)).await;
            assert_eq!(reply["intent"], 11, "{reply}");
            assert!(
                reply["error"].as_str().unwrap().contains("token"),
                "{reply}"
            );
        }

        let mut tasks = Vec::new();
        // Joined in the reverse order: each token seats its own seat.
        for room in rooms.iter().rev() {
            let mut c = Client::connect(&s.ws_url()).await;
            let reply = c.join(Some(room)).await;
            assert_eq!(reply["intent"], 13, "{reply}");
            assert_eq!(reply["mode"], "PommeTeamCompetition-v0");
            tasks.push(tokio::spawn(async move {
                let match_id = c.wait_start().await;
                let mut seat = None;
                let end = c
                    .play(|t| {
                        seat = Some(t.seat());
                        ws_client::suicide(t)
                    })
                    .await;
                (match_id, seat, end)
            }));
        }
        let mut seats = Vec::new();
        for t in tasks {
            let (match_id, seat, end) = t.await.unwrap();
            assert_eq!(match_id, id);
            assert_eq!(end.reward, Some(-1), "both bombed themselves");
            seats.push(seat.unwrap());
        }
        assert_eq!(
            seats,
            [2, 0],
            "each token's seat, whatever the order of joining"
        );
        let m = s.finished(&id, 30).await;
        assert_eq!(m["winners"], json!([1, 3]));
        assert_eq!(m["seed"], 3);
        let r = replay(&s, &id).await;
        assert_eq!(r.agents, ["remote", "static", "remote", "static"]);
        r.resimulate().unwrap();
        // The room is gone once the match started.
        let mut late = Client::connect(&s.ws_url()).await;
        assert_eq!(late.join(Some(&rooms[0])).await["intent"], 11);

        // A one-vs-one match: the client is told its mode and sees a 1v1 game.
        let (_, duel) = post(
            &s,
            r#"{"env": "1v1", "seats": ["static", "remote"], "deadline_ms": 2000}"#,
        )
        .await;
        let reply = late.join(duel["join"][0]["room"].as_str()).await;
        assert_eq!(reply["mode"], "OneVsOne-v0");
        late.wait_start().await;
        let end = late
            .play(|t| {
                assert_eq!(t.obs()["game_type"], 4);
                assert_eq!(t.obs()["board"].as_array().unwrap().len(), 8);
                ws_client::suicide(t)
            })
            .await;
        assert_eq!((end.reward, end.agent), (Some(-1), Some(11)));
    }
}

integration::on_both_backends! {
    async fn a_restarted_server_still_lists_old_matches_and_serves_their_replays(backend: Backend) {
        let first = TestServer::start_on(backend, |_| {}).await;
        let data_dir = first.running.state.config.data_dir.clone();
        // The same database and replica name: a restart of this server.
        let (database, replica) = {
            let c = &first.running.state.config;
            (c.database.clone(), c.replica.clone())
        };
        let (_, m) = post(
            &first,
            r#"{"seats": ["static", "static", "static", "static"], "seed": 1}"#,
        )
        .await;
        let done = m["id"].as_str().unwrap().to_string();
        let before = first.finished(&done, 30).await;
        assert!(
            before.get("step").is_none(),
            "a finished record has no live step: {before}"
        );
        let (_, w) = post(
            &first,
            r#"{"seats": ["remote", "static", "static", "static"]}"#,
        )
        .await;
        let waiting = w["id"].as_str().unwrap().to_string();
        let old = replay(&first, &done).await;
        let TestServer { running, dir } = first;
        running.shutdown();
        tokio::time::sleep(Duration::from_millis(50)).await;

        let second = TestServer::start_with(|c| {
            c.data_dir = data_dir.clone();
            c.database = database;
            c.replica = replica;
        })
        .await;
        let (_, list) = get(&second, "/matches").await;
        let list = list["matches"].as_array().unwrap();
        assert_eq!(list.len(), 2);
        assert_eq!(list[0]["id"], waiting);
        assert_eq!(
            list[0]["status"], "expired",
            "it never started; the server stopped"
        );
        assert_eq!(list[1], before);
        assert_eq!(replay(&second, &done).await, old);
        drop(dir);
    }
}

integration::on_both_backends! {
    async fn a_match_whose_players_do_not_all_join_expires(backend: Backend) {
        let s = TestServer::start_with(|c| c.join_timeout_s = 1).await;
        let (status, created) =
            post(&s, r#"{"seats": ["remote", "static", "remote", "static"]}"#).await;
        assert_eq!(status, 201, "{created}");
        let id = created["id"].as_str().unwrap().to_string();
        let room = created["join"][0]["room"].as_str().unwrap();
        // One of the two remote players joins; the other never comes.
        let mut c = Client::connect(&s.ws_url()).await;
        assert_eq!(c.join(Some(room)).await["intent"], 13);
        let told = c.recv_json().await;
        assert_eq!(told["intent"], 11, "{told}");
        assert!(
            told["error"].as_str().unwrap().contains("expired"),
            "{told}"
        );
        let (status, m) = get(&s, &format!("/matches/{id}")).await;
        assert_eq!(
            (status, m["status"].as_str()),
            (200, Some("expired")),
            "{m}"
        );
        // The player is free again: it can play another match on the same connection.
        assert_eq!(c.join(Some("vs:static")).await["intent"], 13);
        assert!(!c.wait_start().await.is_empty());
        // A room of an expired match is no longer open.
        let mut late = Client::connect(&s.ws_url()).await;
        let reply = late.join(Some(room)).await;
        assert_eq!(reply["intent"], 11, "{reply}");
    }
}
