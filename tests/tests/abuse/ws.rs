//! WebSocket connections that cost little and do not linger: a connection to `ws://ADDR/`
//! that joins no room is closed `--ws-join-timeout-s` after its last request (with `fail`
//! saying why, then a Close frame), one waiting in a room or playing never is, and
//! messages larger than the small read buffer still arrive while those over
//! `--max-frame-bytes` close the connection. (What the connections cost in memory is
//! measured by `examples/ws_idle.rs`, not asserted here: RSS inside a test is noise.)

use futures_util::StreamExt;
use integration::ws_client::{team1_suicides, Client, Frame};
use integration::TestServer;
use serde_json::{json, Value};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use tokio_tungstenite::tungstenite::Message;

/// A server whose idle connections are closed after `secs`.
async fn server(secs: u64) -> TestServer {
    TestServer::start_with(|c| c.ws_join_timeout_s = secs).await
}

/// The `fail` that closes an idle connection, then the Close frame (code 1008); panics on
/// anything else. How long it took from `since`.
async fn expect_idle_close(c: &mut Client, since: Instant) -> Duration {
    let fail = c.recv_json().await;
    let took = since.elapsed();
    assert_eq!(fail["intent"], 11, "expected fail, got {fail}");
    let why = fail["error"].as_str().unwrap_or_default();
    assert!(
        why.contains("joined no room") && why.contains("--ws-join-timeout-s"),
        "the fail names the timeout: {why}"
    );
    match tokio::time::timeout(Duration::from_secs(5), c.ws.next()).await {
        Ok(Some(Ok(Message::Close(Some(frame))))) => {
            assert_eq!(frame.code, CloseCode::Policy, "{frame:?}")
        }
        other => panic!("expected a Close frame after the fail, got {other:?}"),
    }
    took
}

#[tokio::test]
async fn a_connection_that_joins_no_room_is_closed_after_the_timeout() {
    let s = server(1).await;
    let t = Instant::now();
    let mut c = Client::connect(&s.ws_url()).await;
    let took = expect_idle_close(&mut c, t).await;
    assert!(
        took >= Duration::from_millis(950) && took < Duration::from_secs(4),
        "closed after {took:?}, the timeout is 1 s"
    );
    // And counts it.
    let metrics = reqwest::get(s.url("/metrics")).await.unwrap().text().await;
    let metrics = metrics.unwrap();
    assert!(metrics.contains("pommer_ws_errors_total{kind=\"join_timeout\"} 1"));
}

#[tokio::test]
async fn a_connection_waiting_in_a_room_is_not_closed() {
    let s = server(1).await;
    let mut c = Client::connect(&s.ws_url()).await;
    assert_eq!(c.join(Some("abuse-wait")).await["intent"], 13);
    assert_eq!(c.recv_within(Duration::from_secs(3)).await, None);
    // Still registered, still answered.
    assert_eq!(c.check().await["players"], 1);
}

#[tokio::test]
async fn a_replay_request_restarts_the_clock() {
    let s = server(2).await;
    let t = Instant::now();
    let mut c = Client::connect(&s.ws_url()).await;
    tokio::time::sleep(Duration::from_millis(1500)).await;
    // The reference's client opens a socket just to ask for a replay.
    let asked = Instant::now();
    assert_eq!(c.replay("no-such-match").await, json!([11]));
    let took = expect_idle_close(&mut c, asked).await;
    assert!(
        took >= Duration::from_millis(1900) && t.elapsed() >= Duration::from_millis(3400),
        "closed {took:?} after the replay request, {:?} after connecting; the timeout is 2 s",
        t.elapsed()
    );
}

#[tokio::test]
async fn players_are_not_timed_out_and_a_match_end_restarts_the_clock() {
    let s = server(1).await;
    // Steps of 250 ms: team 1 blows itself up in about ten, so the match lasts longer than
    // the timeout.
    let created = s
        .post_json(
            "/matches",
            &json!({"seats": ["remote", "remote", "remote", "remote"], "step_ms": 250}),
        )
        .await;
    let rooms: Vec<String> = created["join"]
        .as_array()
        .expect("a room per remote seat")
        .iter()
        .map(|j| j["room"].as_str().expect("room").to_string())
        .collect();
    assert_eq!(rooms.len(), 4, "{created}");
    let mut tasks = Vec::new();
    for room in rooms {
        let url = s.ws_url();
        tasks.push(tokio::spawn(async move {
            let mut c = Client::connect(&url).await;
            assert_eq!(c.join(Some(&room)).await["intent"], 13);
            c.wait_start().await;
            let started = Instant::now();
            let end = c.play(team1_suicides).await;
            let played = started.elapsed();
            assert!(end.reward.is_some() && end.unexpected.is_empty(), "{end:?}");
            let ended = Instant::now();
            let idle = expect_idle_close(&mut c, ended).await;
            (played, idle)
        }));
    }
    for t in tasks {
        let (played, idle) = t.await.expect("a client");
        assert!(
            played > Duration::from_millis(1500),
            "the match took {played:?}"
        );
        assert!(
            idle >= Duration::from_millis(950) && idle < Duration::from_secs(4),
            "closed {idle:?} after match_end, the timeout is 1 s"
        );
    }
}

#[tokio::test]
async fn a_timeout_of_zero_closes_nothing() {
    let s = server(0).await;
    let mut c = Client::connect(&s.ws_url()).await;
    assert_eq!(c.recv_within(Duration::from_millis(2500)).await, None);
    assert_eq!(c.check().await["intent"], 10);
}

#[tokio::test]
async fn messages_larger_than_the_read_buffer_arrive_and_those_over_the_limit_close() {
    let s = TestServer::start_with(|c| c.max_frame_bytes = 64 << 10).await;
    let mut c = Client::connect(&s.ws_url()).await;
    // Ten times the read buffer, under the frame limit: answered.
    let padded = json!({"intent": 0, "pad": "x".repeat(40_000)});
    c.send_json(&padded).await;
    let v: Value = c.recv_json().await;
    assert_eq!(v["intent"], 10, "{v}");
    // Over the limit: the connection closes, the server goes on.
    c.send_text(&"x".repeat(70_000)).await;
    assert_eq!(c.recv().await, Frame::Closed);
    let mut other = Client::connect(&s.ws_url()).await;
    assert_eq!(other.check().await["intent"], 10);
}
