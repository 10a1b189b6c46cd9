//! Radio games (`PommeRadioCompetition-v2`) through the server, against a real server on
//! a real port: a WebSocket client's words (`"act": [action, word, word]`, as the
//! reference's IonPlayer sends an agent's radio action) reach its teammate in the next
//! observation, hosted agents that talk (`talker`) talk, replays record the words and
//! play again to the recorded end, the HTTP agent protocol and `/act` answer an agent's
//! words for radio observations and only for them.

use integration::ws_client::{Client, Move, Turn};
use integration::{recorded, TestServer};
use rules::replay::Replay;
use serde_json::{json, Value};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// What a seat heard, turn by turn: the turn id and the observation's message.
type Heard = Vec<(String, [u8; 2])>;

/// The words seat 0 sends at its `i`-th turn.
fn words(i: usize) -> [u8; 2] {
    [(i % 8) as u8, ((i * 3 + 1) % 8) as u8]
}

fn message_of(t: &Turn) -> [u8; 2] {
    let m = t.frame["o"]["message"]
        .as_array()
        .unwrap_or_else(|| panic!("a radio observation has a message: {}", t.raw));
    [m[0].as_u64().unwrap() as u8, m[1].as_u64().unwrap() as u8]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_clients_words_reach_its_teammate_and_the_replay_plays_them_again() {
    let s = TestServer::start().await;
    let m = s
        .post_json(
            "/matches",
            &json!({"env": "radio", "seats": ["remote", "talker", "remote", "simple"],
                    "seed": 3, "deadline_ms": 5000}),
        )
        .await;
    let id = m["id"].as_str().unwrap().to_string();
    // Seat 0 talks (a new pair of words every turn) and walks about; seat 2, its
    // teammate, stays silent and notes what it hears.
    let sent: Arc<Mutex<HashMap<String, [u8; 2]>>> = Arc::default();
    let heard: Arc<Mutex<Heard>> = Arc::default();
    let mut tasks = Vec::new();
    for seat in [0usize, 2] {
        let mut c = Client::connect(&s.ws_url()).await;
        assert_eq!(
            c.join(m["join"][seat / 2]["room"].as_str()).await["intent"],
            13
        );
        let (sent, heard) = (sent.clone(), heard.clone());
        tasks.push(tokio::spawn(async move {
            c.wait_start().await;
            c.play(move |t: &Turn| {
                assert_eq!(t.frame["o"]["game_env"], "pommerman.envs.v2:Pomme");
                if seat == 0 {
                    let w = words(t.index);
                    sent.lock().unwrap().insert(t.turn_id.to_string(), w);
                    Move::Talk([1, 2, 3, 4][t.index % 4], w)
                } else {
                    heard
                        .lock()
                        .unwrap()
                        .push((t.turn_id.to_string(), message_of(t)));
                    Move::Act(0)
                }
            })
            .await
        }));
    }
    for t in tasks {
        let end = t.await.unwrap();
        assert!(end.unexpected.is_empty(), "{:?}", end.unexpected);
    }
    let record = s.finished(&id, 10).await;
    assert_eq!(record["env"], "PommeRadioCompetition-v2");

    // Each observation of seat 2 carries what seat 0 sent in the step before it (silence
    // before the first step, and once seat 0 no longer answers).
    let sent = sent.lock().unwrap().clone();
    let heard = heard.lock().unwrap().clone();
    assert!(heard.len() > 5, "{} turns", heard.len());
    let mut words_heard = 0;
    for (i, (_, got)) in heard.iter().enumerate() {
        let expected = match i {
            0 => [0, 0],
            _ => sent.get(&heard[i - 1].0).copied().unwrap_or([0, 0]),
        };
        assert_eq!(*got, expected, "seat 2's turn {i}");
        words_heard += usize::from(*got != [0, 0]);
    }
    assert!(words_heard > 2, "only {words_heard} messages heard");

    // The replay holds every step's words: seat 0's, the talker's, SimpleAgent's silence.
    let replay: Replay =
        serde_json::from_value(s.get_json(&format!("/replays/{id}")).await).expect("a replay");
    assert_eq!(replay.messages.len(), replay.actions.len());
    let talker_spoke = replay.messages.iter().filter(|m| m[1].is_some()).count();
    assert!(talker_spoke > 0);
    assert!(replay.messages.iter().all(|m| m[3].is_none()));
    for (step, m) in replay.messages.iter().enumerate().take(heard.len()) {
        if let Some(w) = m[0] {
            assert_eq!(Some(&w), sent.get(&heard[step].0), "step {step}");
        }
    }
    // Played again with its words, it ends as recorded; without them it would not keep
    // the state's radio (checked against the viewer's states).
    let (state, outcome) = replay.resimulate().expect("the replay plays again");
    assert_eq!(state.step_count, replay.steps);
    assert_eq!(outcome.unwrap().rewards().to_vec(), replay.reward);
    let views = s.get_json(&format!("/replays/{id}/states")).await;
    let states = views["states"].as_array().unwrap();
    assert_eq!(states.len(), replay.actions.len() + 1);
    assert_eq!(states[0]["radio"], json!([[0, 0], [0, 0], [0, 0], [0, 0]]));
    for (step, m) in replay.messages.iter().enumerate() {
        let want: Vec<[u8; 2]> = m.iter().map(|w| w.unwrap_or([0, 0])).collect();
        let alive_before = states[step]["agents"].as_array().unwrap();
        for seat in 0..4 {
            let said = if alive_before[seat]["alive"] == true {
                want[seat]
            } else {
                [0, 0]
            };
            assert_eq!(states[step + 1]["radio"][seat], json!(said), "step {step}");
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hosted_radio_matches_record_the_talkers_words_and_team_games_none() {
    let s = TestServer::start().await;
    let radio = s
        .post_json(
            "/matches",
            &json!({"env": "radio", "seats": ["talker", "simple", "talker", "simple"], "seed": 9}),
        )
        .await;
    let team = s
        .post_json(
            "/matches",
            &json!({"seats": ["talker", "simple", "talker", "simple"], "seed": 9}),
        )
        .await;
    for (m, radio) in [(&radio, true), (&team, false)] {
        let id = m["id"].as_str().unwrap();
        s.finished(id, 10).await;
        let raw = s.get_json(&format!("/replays/{id}")).await;
        assert_eq!(raw.get("messages").is_some(), radio, "{id}");
        let replay: Replay = serde_json::from_value(raw).unwrap();
        if radio {
            let first = &replay.messages[0];
            assert!(first[0].is_some() && first[2].is_some(), "{first:?}");
            assert!(first[1].is_none() && first[3].is_none(), "{first:?}");
            assert!(replay
                .messages
                .iter()
                .flatten()
                .flatten()
                .all(|w| w.iter().all(|&x| x < 8)));
        }
        let (state, _) = replay.resimulate().unwrap();
        assert_eq!(state.step_count, replay.steps);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_agent_protocol_and_act_answer_words_for_radio_observations_only() {
    let s = TestServer::start().await;
    let http = reqwest::Client::new();
    // Observations the reference made in a radio game and in a team game.
    let radio_obs = recorded("radio_mixed.jsonl.gz", 1).remove(0).2;
    assert!(radio_obs["message"].is_array());
    let team_obs = recorded("team_mixed.jsonl.gz", 1).remove(0).2;

    // The reference's HttpAgent form: the observation and the action space as JSON strings.
    let action = |agent: &str, obs: &Value, space: &str| {
        let body = json!({"obs": obs.to_string(), "action_space": space});
        let req = http
            .post(s.url(&format!("/agents/{agent}/action")))
            .json(&body);
        async move {
            let r = req.send().await.unwrap();
            assert_eq!(r.status(), 200);
            r.text().await.unwrap()
        }
    };
    let said = action("talker", &radio_obs, "[6, 8, 8]").await;
    let v: Value = serde_json::from_str(&said).unwrap();
    let a = v["action"].as_array().unwrap_or_else(|| panic!("{said}"));
    assert_eq!(a.len(), 3);
    assert!(a[0].as_u64().unwrap() < 6 && a[1].as_u64().unwrap() < 8);
    // Flask's jsonify: compact, one newline.
    assert_eq!(
        said,
        format!("{{\"action\":[{},{},{}]}}\n", a[0], a[1], a[2])
    );
    let bare = action("talker", &team_obs, "6").await;
    assert!(
        serde_json::from_str::<Value>(&bare).unwrap()["action"].is_u64(),
        "{bare}"
    );
    let simple = action("simple", &radio_obs, "[6, 8, 8]").await;
    assert!(
        serde_json::from_str::<Value>(&simple).unwrap()["action"].is_u64(),
        "{simple}"
    );

    // `/act`: a `message` for the talker on a radio observation, none otherwise.
    let act = |body: Value| {
        let req = http.post(s.url("/act")).json(&body);
        async move {
            let r = req.send().await.unwrap();
            assert_eq!(r.status(), 200);
            r.json::<Value>().await.unwrap()
        }
    };
    let r = act(json!({"agent": "talker", "obs": radio_obs, "seed": 4})).await;
    let m = r["message"].as_array().unwrap_or_else(|| panic!("{r}"));
    assert!(
        m.len() == 2 && m.iter().all(|w| w.as_u64().unwrap() < 8),
        "{r}"
    );
    for body in [
        json!({"agent": "talker", "obs": team_obs}),
        json!({"agent": "simple", "obs": radio_obs}),
    ] {
        let r = act(body).await;
        assert!(r.get("message").is_none(), "{r}");
    }
    let r = http
        .post(s.url("/act/batch"))
        .json(&json!({"agent": "talker", "obs": [radio_obs, team_obs]}))
        .send()
        .await
        .unwrap();
    let r: Value = r.json().await.unwrap();
    assert_eq!(r["actions"].as_array().unwrap().len(), 2);
    assert!(
        r["messages"][0].is_array() && r["messages"][1].is_null(),
        "{r}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_radio_actions_are_answered_fail_naming_the_word() {
    let s = TestServer::start().await;
    let mut c = Client::connect(&s.ws_url()).await;
    c.send_json(&json!({"intent": 5, "act": [1, 9, 0], "turn_id": "t"}))
        .await;
    let v = c.recv_json().await;
    let text = v.to_string();
    assert!(text.contains("9 is not a word 0..=7"), "{text}");
}
