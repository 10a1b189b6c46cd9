//! The `search` agent hosted by the server: it plays in matches (here `vs:` rooms and
//! `POST /matches`), each of its seats taking one of the server's `--search-seats` for as
//! long as its match runs; a match that would seat one more is refused naming the flag,
//! and `/act` refuses it, as its moves are milliseconds of CPU each.

use integration::ws_client::{self, Client};
use integration::TestServer;
use serde_json::{json, Value};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn search_seats_are_bounded_server_wide_and_given_back_when_the_match_ends() {
    let s = TestServer::start_with(|c| {
        c.search_ms = 2;
        c.search_seats = 3;
    })
    .await;
    let agents = s.get_json("/agents").await;
    assert!(
        agents.to_string().contains("\"search\""),
        "GET /agents lists it: {agents}"
    );
    // Three search seats: the server's all. The client answers nothing, so each step
    // waits out the room's deadline and the match runs on while the others are refused.
    let mut first = Client::connect(&s.ws_url()).await;
    let reply = first.join(Some("vs:search?deadline_ms=200")).await;
    assert_eq!(reply["intent"], 13, "{reply}");
    let id = first.wait_start().await;
    let mut second = Client::connect(&s.ws_url()).await;
    let refused = second.join(Some("vs:search")).await;
    assert_eq!(refused["intent"], 11, "{refused}");
    assert!(
        refused["error"]
            .as_str()
            .unwrap()
            .contains("--search-seats"),
        "{refused}"
    );
    let r = reqwest::Client::new()
        .post(s.url("/matches"))
        .json(&json!({"seats": ["search", "simple", "simple", "simple"]}))
        .send()
        .await
        .unwrap();
    let status = r.status().as_u16();
    let body: Value = r.json().await.unwrap();
    assert!((400..500).contains(&status), "{status} {body}");
    assert!(body.to_string().contains("--search-seats"), "{body}");
    // The first match plays to its end; its seats come back.
    let end = first
        .play(|t| {
            if t.index < 3 {
                ws_client::Move::Silent
            } else {
                ws_client::stop(t)
            }
        })
        .await;
    assert!(end.reward.is_some(), "{end:?}");
    let m = s.finished(&id, 120).await;
    assert_eq!(m["seats"], json!(["remote", "search", "search", "search"]));
    for seat in 1..4 {
        let t = &m["timings"]["seats"][seat];
        assert_eq!(
            (&t["kind"], &t["agent"]),
            (&json!("hosted"), &json!("search")),
            "{t}"
        );
    }
    let reply = second.join(Some("vs:search?deadline_ms=200")).await;
    assert_eq!(reply["intent"], 13, "seats given back: {reply}");
    // Per request, it is refused with the reason.
    let r = reqwest::Client::new()
        .post(s.url("/act"))
        .json(&json!({"agent": "search", "obs": integration::reference_observation_strings()[0]}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 400);
    let body: Value = r.json().await.unwrap();
    assert!(body.to_string().contains("plays only in matches"), "{body}");
}
