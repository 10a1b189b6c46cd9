//! Two replicas on one PostgreSQL database behind a real nginx configured as
//! `docs/deploy.md` says (`integration::nginx`): `/act` sessions sent with their
//! `X-Pommer-Session` header stay on one replica (no 409, both replicas used); the same
//! session without the header lands on the other replica too and is refused there with a
//! 409 that names it, never played by a fresh agent; WebSocket upgrades pass through.

use integration::nginx::Nginx;
use integration::ws_client::Client;
use integration::{reference_observation_strings, Backend, TestServer};
use serde_json::{json, Value};

async fn act(
    http: &reqwest::Client,
    url: &str,
    body: &Value,
    header: Option<&str>,
) -> (u16, Value) {
    let mut r = http.post(url).json(body);
    if let Some(session) = header {
        r = r.header("X-Pommer-Session", session);
    }
    let r = r.send().await.expect("POST /act");
    (r.status().as_u16(), r.json().await.expect("a JSON answer"))
}

fn act_requests(s: &TestServer) -> u64 {
    s.running.state.metrics.counter(
        "http_requests_total",
        &server::metrics::label("route", "/act"),
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sessions_routed_by_their_header_stay_on_one_replica_and_websockets_pass() {
    let dir = tempfile::tempdir().unwrap();
    let at = Backend::Postgres.fresh(dir.path()).await;
    let a = TestServer::start_with(|c| c.database = Some(at.clone())).await;
    let b = TestServer::start_with(|c| c.database = Some(at.clone())).await;
    let nginx = Nginx::start(&[a.running.addr, b.running.addr]);
    let url = format!("http://{}/act", nginx.addr);
    let http = reqwest::Client::new();
    let observations = reference_observation_strings();

    // 32 sessions of 5 requests each, through nginx, with the header.
    for i in 0..32 {
        let session = format!("game-{i}");
        for obs in observations.iter().take(5) {
            let body = json!({"agent": "simple", "obs": obs, "session": session});
            let (status, reply) = act(&http, &url, &body, Some(&session)).await;
            assert_eq!(status, 200, "session {session}: {reply}");
        }
    }
    let (on_a, on_b) = (act_requests(&a), act_requests(&b));
    assert_eq!(on_a + on_b, 160);
    assert!(
        on_a > 0 && on_b > 0,
        "both replicas serve: {on_a} and {on_b}"
    );

    // Without the header nginx spreads the requests, and the replica that does not hold
    // the session says so.
    let body = json!({"agent": "simple", "obs": observations[0], "session": "headless"});
    let mut refused = Vec::new();
    for _ in 0..20 {
        let (status, reply) = act(&http, &url, &body, None).await;
        match status {
            200 => {}
            409 => refused.push(reply),
            _ => panic!("{status}: {reply}"),
        }
    }
    assert!(
        !refused.is_empty(),
        "20 requests never reached the other replica"
    );
    let why = refused[0]["error"].as_str().unwrap();
    assert!(
        why.contains("session 'headless' is held by replica") && why.contains("X-Pommer-Session"),
        "{why}"
    );
    assert_eq!(refused[0]["field"], "session");

    // The reference's WebSocket protocol through nginx: `check` is answered.
    let mut ws = Client::connect(&format!("ws://{}/", nginx.addr)).await;
    let reply = ws.check().await;
    assert_eq!(reply["intent"], 10, "{reply}");
}
