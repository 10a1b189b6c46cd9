//! The reference's WebSocket match protocol (IonPlayer) against the real server on a real
//! port: whole matches spoken byte for byte, our rooms with hosted agents, many matches at
//! once, deadlines, disconnects, stale turns, bad input, limits and replays.
//!
//! `cargo test --release --workspace --test suite -- ws_protocol:: --nocapture` also prints the
//! speed of a match of four clients that answer at once.

use integration::ws_client::{self, Client, Frame, MatchEnd, Move, Turn};
use integration::TestServer;
use rules::replay::Replay;
use rules::{Config, State};
use serde_json::{json, Value};
use server::ws::protocol;
use std::time::{Duration, Instant};

const ENV: &str = "PommeTeamCompetition-v0";

async fn server(deadline_ms: u64) -> TestServer {
    TestServer::start_with(|c| c.deadline_ms = deadline_ms).await
}

/// FNV-1a (64 bit), as `tools/fnv1a.py` computes it.
fn fnv(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// What the reference server's `resolve_classes` + `rapidjson.dumps` make of an
/// observation that `PommermanJSONEncoder` wrote as `py` (items as ids): items by name,
/// no spaces.
fn as_reference_server_writes(py: &str) -> String {
    fn name(id: &Value) -> Value {
        let id = id.as_u64().unwrap() as u8;
        Value::from(rules::Item::from_id(id).unwrap().name())
    }
    let mut v: Value = serde_json::from_str(py).unwrap();
    v["teammate"] = name(&v["teammate"]);
    let enemies: Vec<Value> = v["enemies"].as_array().unwrap().iter().map(name).collect();
    v["enemies"] = Value::from(enemies);
    v.to_string()
}

/// Observation frames of the reference's own states, as our server writes them, against
/// the frames the reference server writes (its `match.py` on the same states: 62 frames of
/// 18 team, FFA and 1v1 states, dead seats included, turn id `ab12c`; the length and
/// FNV-1a of the frames joined by newlines, which `python3 tools/ws_golden.py` computes
/// from the fixture with the standard library only, as that script's comment explains) and
/// against the reference's observation JSON turned as `resolve_classes` turns it.
#[test]
fn obs_frames_are_the_reference_servers_bytes() {
    let text = std::fs::read_to_string(integration::fixtures().join("reference_json.jsonl"))
        .expect("fixture");
    let mut frames = Vec::new();
    for line in text.lines() {
        let rec: Value = serde_json::from_str(line).unwrap();
        let config = Config::by_name(rec["env"].as_str().unwrap()).unwrap();
        let state = State::from_json_value(rec["state_info"].clone(), config.rules).unwrap();
        for seat in 0..config.num_agents() {
            let ours = if state.agents[seat].alive {
                let obs = state.observation(seat);
                let f = protocol::obs_frame_json(&obs, "ab12c");
                let expected = format!(
                    "{{\"o\":{},\"i\":\"ab12c\",\"d\":false}}",
                    as_reference_server_writes(rec["obs_json"][seat].as_str().unwrap())
                );
                assert_eq!(f, expected, "{} seat {seat}", rec["game"]);
                let gz = protocol::obs_frame(&obs, "ab12c");
                assert_eq!(ws_client::gunzip(&gz).as_deref(), Some(f.as_str()));
                f
            } else {
                assert_eq!(
                    ws_client::gunzip(&protocol::dead_frame()).as_deref(),
                    Some(protocol::DEAD_FRAME_JSON)
                );
                protocol::DEAD_FRAME_JSON.to_string()
            };
            frames.push(ours);
        }
    }
    assert_eq!(frames.len(), 62);
    assert_eq!(
        frames
            .iter()
            .filter(|f| f.as_str() == r#"{"d":true}"#)
            .count(),
        5
    );
    let joined = frames.join("\n");
    assert_eq!(joined.len(), 138_679);
    assert_eq!(fnv(joined.as_bytes()), 0x6441_6f6d_f6d4_910c);
}

/// Checks one observation frame as a client got it: the compact form, its keys in the
/// reference's order, the turn id's form, and that our server writes the observation the
/// engine reads from it back to the same bytes.
fn check_frame(t: &Turn) {
    assert!(t.raw.starts_with(r#"{"o":{"alive":["#), "{}", t.raw);
    assert!(t
        .raw
        .ends_with(&format!(r#","i":"{}","d":false}}"#, t.turn_id)));
    assert_eq!(
        t.frame.to_string(),
        t.raw,
        "compact, as rapidjson writes it"
    );
    let keys: Vec<&str> = t
        .obs()
        .as_object()
        .unwrap()
        .keys()
        .map(|k| k.as_str())
        .collect();
    assert_eq!(
        keys,
        [
            "alive",
            "board",
            "bomb_blast_strength",
            "bomb_life",
            "bomb_moving_direction",
            "flame_life",
            "game_type",
            "game_env",
            "position",
            "blast_strength",
            "can_kick",
            "teammate",
            "ammo",
            "enemies",
            "step_count"
        ]
    );
    assert_eq!(t.turn_id.len(), 5);
    assert!(t.turn_id.bytes().all(|b| b.is_ascii_hexdigit()));
    let obs = rules::Observation::from_json(t.obs_text).expect("the engine reads it");
    assert_eq!(protocol::obs_frame_json(&obs, t.turn_id), t.raw);
}

/// Seat 1 bombs itself at once, seat 3 five turns later, seats 0 and 2 stay: team 0 wins
/// after about 15 steps and seat 1 sees a few dead frames.
fn staggered(t: &Turn) -> Move {
    check_frame(t);
    let seat = t.seat();
    let bomb_at = match seat {
        1 => Some(0),
        3 => Some(5),
        _ => None,
    };
    Move::Act(if bomb_at.is_some_and(|i| t.index >= i) {
        5
    } else {
        0
    })
}

fn resimulate(replay: &Replay) -> Vec<i8> {
    let (_, outcome) = replay.resimulate().expect("the replay re-simulates");
    let outcome = outcome.expect("steps");
    assert!(outcome.done);
    assert_eq!(outcome.rewards(), replay.reward.as_slice());
    assert_eq!(outcome.info.result.name(), replay.result);
    assert_eq!(outcome.info.winners.to_vec(), replay.winners);
    replay.reward.clone()
}

async fn get_json(url: &str) -> Value {
    let r = reqwest::get(url).await.expect("GET");
    assert!(r.status().is_success(), "GET {url}: {}", r.status());
    r.json().await.expect("JSON")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn four_clients_play_a_public_match_byte_for_byte_and_fetch_its_replay() {
    let s = server(2000).await;
    let mut clients = Vec::new();
    for i in 0..4 {
        let mut c = Client::connect(&s.ws_url()).await;
        let check = c.check().await;
        assert_eq!(check, json!({"intent": 10, "players": i, "matches": 0}));
        let reply = c.join(None).await;
        let text = reply.to_string();
        assert_eq!(reply["intent"], 13, "{text}");
        let id = c.player_id.clone().unwrap();
        assert_eq!(id.len(), 36, "a UUID");
        assert_eq!(
            text,
            format!(r#"{{"intent":13,"player_id":"{id}","mode":"{ENV}"}}"#)
        );
        clients.push(c);
    }
    let mut tasks = Vec::new();
    for mut c in clients {
        tasks.push(tokio::spawn(async move {
            // match_start, byte for byte.
            let start = match c.recv().await {
                Frame::Text(t) => t,
                other => panic!("{other:?}"),
            };
            let v: Value = serde_json::from_str(&start).unwrap();
            let id = v["match_id"].as_str().unwrap().to_string();
            assert_eq!(start, format!(r#"{{"intent":4,"match_id":"{id}"}}"#));
            assert_eq!(id.len(), 10);
            c.match_id = Some(id.clone());
            let end = c.play(staggered).await;
            (id, end, c)
        }));
    }
    let mut ends: Vec<(String, MatchEnd, Client)> = Vec::new();
    for t in tasks {
        ends.push(t.await.unwrap());
    }
    let id = ends[0].0.clone();
    assert!(ends.iter().all(|(i, _, _)| *i == id), "one match");
    let mut rewards = [0i64; 4];
    for (_, end, _) in &ends {
        assert!(end.unexpected.is_empty(), "{:?}", end.unexpected);
        let agent = end.agent.unwrap();
        let seat = (agent - 10) as usize;
        rewards[seat] = end.reward.unwrap();
        assert_eq!(
            end.end_text.as_deref().unwrap(),
            format!(
                r#"{{"intent":6,"reward":{},"agent":{agent}}}"#,
                rewards[seat]
            )
        );
        let first: Value = serde_json::from_str(end.first_frame.as_ref().unwrap()).unwrap();
        assert_eq!(ws_client::seat_of(&first["o"]), seat);
        assert_eq!(first["o"]["step_count"], 0);
        // Turn ids change every step.
        assert!(end.turn_ids.windows(2).all(|w| w[0] != w[1]));
        if seat == 1 {
            assert!(end.dead_frames >= 3, "seat 1 is dead for a few steps");
        } else {
            assert_eq!(end.dead_frames, 0);
        }
    }
    assert_eq!(rewards, [1, -1, 1, -1], "team 0 wins");

    // The record.
    let m = get_json(&s.url(&format!("/matches/{id}"))).await;
    assert_eq!(m["status"], "finished");
    assert_eq!(m["result"], "Win");
    assert_eq!(m["winners"], json!([0, 2]));
    assert_eq!(m["source"], "public");
    assert_eq!(m["seats"], json!(["remote", "remote", "remote", "remote"]));
    assert_eq!(m["env"], ENV);
    let seats = m["timings"]["seats"].as_array().unwrap();
    assert!(
        seats.iter().all(|s| s["missing"] == 0 && s["stale"] == 0),
        "{m}"
    );

    // The replay over WebSocket (as the reference client asks for it) and over HTTP.
    let c = &mut ends[0].2;
    let answer = c.replay(&id).await;
    assert_eq!(answer[0], 10);
    let ws_replay: Replay = serde_json::from_value(answer[1].clone()).unwrap();
    assert_eq!(resimulate(&ws_replay), vec![1, -1, 1, -1]);
    assert_eq!(ws_replay.mode, ENV);
    assert_eq!(ws_replay.actions[0][1], 5, "seat 1 bombed first");
    assert_eq!(ws_replay.steps as u64, m["steps"].as_u64().unwrap());
    let http: Replay =
        serde_json::from_value(get_json(&s.url(&format!("/replays/{id}"))).await).unwrap();
    assert_eq!(http, ws_replay);
    // Unknown and malformed replay ids: `[11]`.
    assert_eq!(c.replay("0000000000").await, json!([11]));
    assert_eq!(c.replay("../pommer").await, json!([11]));
    // The connection is free for another match.
    assert_eq!(
        c.check().await,
        json!({"intent": 10, "players": 0, "matches": 0})
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_vs_room_seats_the_client_against_three_hosted_agents() {
    let s = server(2000).await;
    let mut c = Client::connect(&s.ws_url()).await;
    let reply = c.join(Some("vs:simple")).await;
    assert_eq!(reply["intent"], 13);
    assert_eq!(reply["mode"], ENV);
    let id = c.wait_start().await;
    let end = c
        .play(|t| {
            check_frame(t);
            assert_eq!(t.seat(), 0);
            ws_client::suicide(t)
        })
        .await;
    assert_eq!(end.agent, Some(10));
    let m = get_json(&s.url(&format!("/matches/{id}"))).await;
    assert_eq!(m["seats"], json!(["remote", "simple", "simple", "simple"]));
    assert_eq!(m["source"], "vs");
    assert_eq!(m["room"], "vs:simple");
    assert_eq!(m["rewards"][0].as_i64(), end.reward);
    assert!(end.dead_frames > 0 || m["steps"].as_u64() == Some(end.obs_frames as u64));
    let replay: Replay =
        serde_json::from_value(get_json(&s.url(&format!("/replays/{id}"))).await).unwrap();
    assert_eq!(resimulate(&replay)[0] as i64, end.reward.unwrap());
    // An unknown agent is refused, naming the known ones.
    let reply = c.join(Some("vs:nobody")).await;
    assert_eq!(reply["intent"], 11);
    assert!(
        reply["error"].as_str().unwrap().contains("simple"),
        "{reply}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_team_room_seats_two_clients_as_teammates_against_hosted_agents() {
    let s = server(2000).await;
    let mut tasks = Vec::new();
    for _ in 0..2 {
        let mut c = Client::connect(&s.ws_url()).await;
        let reply = c.join(Some("team:static:t1")).await;
        assert_eq!(reply["intent"], 13);
        tasks.push(tokio::spawn(async move {
            let id = c.wait_start().await;
            // The client plays the engine's SimpleAgent on the frames it gets.
            let mut simple =
                ws_client::engine_policy(agents::registry::create("simple", 1).unwrap());
            let mut seat = None;
            let end = c
                .play(|t| {
                    if t.index < 3 {
                        check_frame(t);
                    }
                    seat = Some(t.seat());
                    simple(t)
                })
                .await;
            (id, seat.unwrap(), end)
        }));
    }
    let mut seats = Vec::new();
    let mut id = String::new();
    for t in tasks {
        let (i, seat, end) = t.await.unwrap();
        assert_eq!(end.agent, Some(10 + seat as i64));
        seats.push(seat);
        id = i;
    }
    seats.sort();
    assert_eq!(seats, [0, 2]);
    let m = get_json(&s.url(&format!("/matches/{id}"))).await;
    assert_eq!(m["seats"], json!(["remote", "static", "remote", "static"]));
    assert_eq!(m["source"], "team");
    assert_eq!(m["status"], "finished");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sixty_four_clients_play_sixteen_matches_at_once() {
    // Sixty-four sockets from one address: more than the anonymous quota allows.
    let s = TestServer::start_with(|c| {
        c.deadline_ms = 5000;
        c.anonymous_quotas.sockets = 64;
    })
    .await;
    let t0 = Instant::now();
    let mut tasks = Vec::new();
    for _ in 0..64 {
        let url = s.ws_url();
        tasks.push(tokio::spawn(async move {
            let mut c = Client::connect(&url).await;
            let reply = c.join(None).await;
            assert_eq!(reply["intent"], 13, "{reply}");
            let id = c.wait_start().await;
            let end = c.play(ws_client::team1_suicides).await;
            (id, end)
        }));
    }
    let mut by_match: std::collections::HashMap<String, Vec<MatchEnd>> = Default::default();
    for t in tasks {
        let (id, end) = t.await.unwrap();
        by_match.entry(id).or_default().push(end);
    }
    assert_eq!(by_match.len(), 16);
    for ends in by_match.values() {
        assert_eq!(ends.len(), 4);
        let mut agents: Vec<i64> = ends.iter().map(|e| e.agent.unwrap()).collect();
        agents.sort();
        assert_eq!(agents, [10, 11, 12, 13]);
        for e in ends {
            let expected = if e.agent.unwrap() % 2 == 0 { 1 } else { -1 };
            assert_eq!(e.reward, Some(expected));
        }
    }
    let list = get_json(&s.url("/matches?limit=100")).await;
    let list = list["matches"].as_array().unwrap();
    assert_eq!(list.len(), 16);
    assert!(list.iter().all(|m| m["status"] == "finished"));
    println!(
        "64 clients, 16 matches: {:.2} s",
        t0.elapsed().as_secs_f64()
    );
}

/// Creates a match of four remote seats and joins it with four clients in seat order.
async fn remote_match(s: &TestServer, deadline_ms: u64) -> (String, Vec<Client>) {
    let r = reqwest::Client::new()
        .post(s.url("/matches"))
        .json(
            &json!({"seats": ["remote", "remote", "remote", "remote"], "deadline_ms": deadline_ms}),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let m: Value = r.json().await.unwrap();
    let id = m["id"].as_str().unwrap().to_string();
    assert_eq!(m["room"], format!("match:{id}"));
    let mut clients = Vec::new();
    for seat in 0..4 {
        let mut c = Client::connect(&s.ws_url()).await;
        assert_eq!(c.join(m["join"][seat]["room"].as_str()).await["intent"], 13);
        clients.push(c);
    }
    (id, clients)
}

/// Plays `policies[seat]` on the clients of [`remote_match`]; their ends and the record.
async fn play_all(
    s: &TestServer,
    id: &str,
    clients: Vec<Client>,
    policies: [fn(&Turn) -> Move; 4],
) -> (Vec<MatchEnd>, Value, Replay) {
    let mut tasks = Vec::new();
    for (mut c, policy) in clients.into_iter().zip(policies) {
        tasks.push(tokio::spawn(async move {
            c.wait_start().await;
            c.play(policy).await
        }));
    }
    let mut ends = Vec::new();
    for t in tasks {
        ends.push(t.await.unwrap());
    }
    // The disconnected client's match may still be storing its result.
    let mut m = Value::Null;
    for _ in 0..200 {
        m = get_json(&s.url(&format!("/matches/{id}"))).await;
        if m["status"] == "finished" {
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert_eq!(m["status"], "finished", "{m}");
    let replay: Replay =
        serde_json::from_value(get_json(&s.url(&format!("/replays/{id}"))).await).unwrap();
    resimulate(&replay);
    (ends, m, replay)
}

fn suicide(t: &Turn) -> Move {
    ws_client::suicide(t)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_never_answers_plays_stop_and_the_match_ends() {
    let s = server(100).await;
    let (id, clients) = remote_match(&s, 20).await;
    let silent: fn(&Turn) -> Move = |_| Move::Silent;
    let t0 = Instant::now();
    let (ends, m, replay) = play_all(
        &s,
        &id,
        clients,
        [silent, suicide, ws_client::stop, suicide],
    )
    .await;
    let steps = m["steps"].as_u64().unwrap() as usize;
    assert!(steps < 30, "{steps}");
    // Each step waited for the silent seat until the deadline.
    assert!(t0.elapsed() >= Duration::from_millis(20 * steps as u64 - 20));
    assert_eq!(ends[0].reward, Some(1), "its team won all the same");
    assert_eq!(ends[0].obs_frames, steps);
    assert!(replay.actions.iter().all(|a| a[0] == 0), "Stop throughout");
    assert!(replay.actions.iter().any(|a| a[1] == 5));
    let t = &m["timings"]["seats"][0];
    assert_eq!(t["missing"].as_u64(), Some(steps as u64), "{t}");
    assert_eq!(t["on_time"], 0);
    assert_eq!(m["deadline_ms"], 20);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_disconnects_plays_stop_and_the_others_finish() {
    let s = server(100).await;
    let (id, clients) = remote_match(&s, 50).await;
    // Seat 0 moves (Left, Right, ...) for three turns, then leaves.
    let leaver: fn(&Turn) -> Move = |t| {
        if t.index == 3 {
            Move::Disconnect
        } else {
            Move::Act(if t.index % 2 == 0 { 3 } else { 4 })
        }
    };
    let (ends, m, replay) = play_all(
        &s,
        &id,
        clients,
        [leaver, suicide, ws_client::stop, suicide],
    )
    .await;
    assert!(ends[0].disconnected);
    assert_eq!(ends[0].obs_frames, 4);
    for e in &ends[1..] {
        assert!(e.reward.is_some(), "the others get match_end");
    }
    assert_eq!(ends[1].reward, Some(-1));
    assert_eq!(ends[2].reward, Some(1));
    assert_eq!(m["winners"], json!([0, 2]));
    assert_eq!(m["timings"]["seats"][0]["left_at_step"], 3, "{m}");
    // Its moves count while it plays (those in time), Stop after it left.
    let moves = replay.actions.iter().filter(|a| a[0] != 0).count();
    assert_eq!(json!(moves), m["timings"]["seats"][0]["on_time"], "{m}");
    assert!(
        replay.actions[3..].iter().all(|a| a[0] == 0),
        "Stop after leaving"
    );
    // The server still serves.
    let mut c = Client::connect(&s.ws_url()).await;
    assert_eq!(c.check().await["intent"], 10);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stale_turn_ids_play_as_stop() {
    let s = server(100).await;
    let (id, clients) = remote_match(&s, 20).await;
    // Bombs every turn, but with the previous turn's id (or a made-up one).
    let stale: fn(&Turn) -> Move = |t| Move::ActWithTurn(5, format!("x{}", &t.turn_id[1..]));
    let (ends, m, replay) =
        play_all(&s, &id, clients, [stale, suicide, ws_client::stop, suicide]).await;
    let steps = m["steps"].as_u64().unwrap();
    assert!(replay.actions.iter().all(|a| a[0] == 0), "no bomb was laid");
    assert_eq!(ends[0].reward, Some(1));
    let t = &m["timings"]["seats"][0];
    assert_eq!(t["missing"].as_u64(), Some(steps), "{t}");
    // One stale answer a step (the last step's may come after the end).
    let stale = t["stale"].as_u64().unwrap();
    assert!(stale == steps || stale + 1 == steps, "{t}");
    let metrics = reqwest::get(s.url("/metrics"))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(
        metrics.contains("pommer_remote_actions_total{outcome=\"stale\"}"),
        "{metrics}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbage_and_unknown_intents_are_answered_fail_and_the_connection_stays_usable() {
    let s = TestServer::start_with(|c| c.max_frame_bytes = 4096).await;
    let mut c = Client::connect(&s.ws_url()).await;
    let bad = [
        "not json",
        "",
        "[1, 2]",
        "{}",
        r#"{"intent": "0"}"#,
        r#"{"intent": 99}"#,
        r#"{"intent": 4, "match_id": "x"}"#,
        r#"{"intent": 10}"#,
        r#"{"intent": 3}"#,
        r#"{"intent": 3, "room": 7}"#,
        r#"{"intent": 5, "act": 9, "turn_id": "abcde"}"#,
        r#"{"intent": 5, "act": 1}"#,
    ];
    for text in bad {
        c.send_text(text).await;
        let reply = c.recv_json().await;
        assert_eq!(reply["intent"], 11, "{text} -> {reply}");
        assert!(reply["error"].is_string(), "{reply}");
    }
    c.send_binary(vec![0x1f, 0x8b, 0, 1, 2]).await;
    assert_eq!(c.recv_json().await["intent"], 11);
    // Well-formed but out of place: an action outside a match is dropped silently.
    c.send_json(
        &json!({"intent": 5, "act": 1, "turn_id": "abcde", "match_id": "m", "player_id": "p"}),
    )
    .await;
    // Ping (defined by the reference, unanswered there) and check.
    c.send_json(&json!({"intent": 1})).await;
    assert_eq!(c.recv_json().await, json!({"intent": 10}));
    assert_eq!(
        c.check().await,
        json!({"intent": 10, "players": 0, "matches": 0})
    );
    // Messages may come in binary frames too.
    c.send_binary(br#"{"intent":0}"#.to_vec()).await;
    assert_eq!(c.recv_json().await["intent"], 10);
    // A room of a match that does not exist.
    assert_eq!(c.join(Some("match:nope")).await["intent"], 11);
    // Joining twice from one connection.
    assert_eq!(c.join(Some("r1")).await["intent"], 13);
    assert_eq!(c.join(Some("r2")).await["intent"], 11);
    assert_eq!(c.check().await["players"], 1);
    // A frame over max_frame_bytes closes that connection (1009), not the server.
    let mut big = Client::connect(&s.ws_url()).await;
    big.send_text(&"x".repeat(10_000)).await;
    assert_eq!(big.recv().await, Frame::Closed);
    assert_eq!(c.check().await["players"], 1);
    drop(c);
    let mut c = Client::connect(&s.ws_url()).await;
    for _ in 0..100 {
        if c.check().await["players"] == 0 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    assert_eq!(
        c.check().await["players"],
        0,
        "a waiting player that left is gone"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn joins_past_max_players_or_max_matches_are_answered_full() {
    let s = TestServer::start_with(|c| {
        c.max_players = 3;
        c.max_matches = 1;
        c.deadline_ms = 20;
    })
    .await;
    let mut cs = Vec::new();
    for _ in 0..3 {
        let mut c = Client::connect(&s.ws_url()).await;
        assert_eq!(c.join(Some("room-a")).await["intent"], 13);
        cs.push(c);
    }
    let mut fourth = Client::connect(&s.ws_url()).await;
    let reply = fourth.join(Some("room-a")).await;
    assert_eq!(reply.to_string(), r#"{"intent":12}"#);
    assert_eq!(fourth.join(None).await["intent"], 12);
    // One leaves; the fourth gets its place.
    drop(cs.pop());
    let mut joined = false;
    for _ in 0..100 {
        let r = fourth.join(Some("room-b")).await;
        if r["intent"] == 13 {
            joined = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    assert!(joined);
    drop(cs);
    drop(fourth);

    // One match at most: a vs room whose client never answers keeps it running.
    let mut a = Client::connect(&s.ws_url()).await;
    let mut b = Client::connect(&s.ws_url()).await;
    for _ in 0..100 {
        if b.check().await["players"] == 0 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    assert_eq!(a.join(Some("vs:static")).await["intent"], 13);
    a.wait_start().await;
    assert_eq!(b.check().await["matches"], 1);
    assert_eq!(b.join(None).await["intent"], 12);
    assert_eq!(b.join(Some("vs:static")).await["intent"], 12);
    let r = reqwest::Client::new()
        .post(s.url("/matches"))
        .json(&json!({"seats": ["static", "static", "static", "static"]}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 503);
    // A leaves: its seat plays Stop, the hosted agents finish the match at full speed.
    drop(a);
    let mut joined = false;
    for _ in 0..500 {
        if b.join(Some("vs:static")).await["intent"] == 13 {
            joined = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    assert!(joined, "a place frees up when the match ends");
    b.wait_start().await;
    let end = b.play(ws_client::suicide).await;
    assert_eq!(end.agent, Some(10));
}

/// The speed of one match of four clients that answer at once (Stop, so it lasts its 800
/// steps): steps per second, and how long each step waits for the four answers against
/// how long the clients themselves took.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn four_instant_clients_speed() {
    let s = server(1000).await;
    let (id, clients) = remote_match(&s, 1000).await;
    let t0 = Instant::now();
    let (ends, m, _) = play_all(&s, &id, clients, [ws_client::stop; 4]).await;
    let wall = t0.elapsed().as_secs_f64();
    let steps = m["steps"].as_u64().unwrap() as f64;
    let think: f64 =
        ends.iter().map(|e| e.think.as_secs_f64()).sum::<f64>() * 1e3 / (ends.len() as f64 * steps);
    let w = &m["timings"]["remote_wait_ms"];
    println!(
        "four instant clients: {steps} steps in {wall:.3} s = {:.0} steps/s (server: {} steps/s); \
         per step: wait for all answers mean {} ms, p50 {} ms, p99 {} ms; client's own time {think:.4} ms",
        steps / wall,
        m["timings"]["steps_per_s"],
        w["mean"],
        w["p50"],
        w["p99"]
    );
    assert_eq!(steps, 800.0);
}
