//! The HTTP edges of a server on the open internet: an empty admin token turns the admin
//! routes off; a refused or oversized body is answered before it is sent; JSON routes take
//! only `application/json`; requests that change anything from other web origins are
//! refused (WebSocket upgrades too), with CORS for `--allowed-origin`; every error, the router's and axum's
//! extractors' too, is `{"error": ...}` JSON.

use integration::TestServer;
use serde_json::{json, Value};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

const TOKEN: &str = "edge-token";

/// Sends `head` (request line and headers, without the blank line) and then `body` over a
/// fresh connection, and reads the answer: its status and its body as JSON, and how long it
/// took. The connection stays open, so an answer that waits for the rest of a declared body
/// never comes (the read gives up after 5 s).
async fn raw(addr: std::net::SocketAddr, head: &str, body: &[u8]) -> (u16, Value, Duration) {
    let mut tcp = TcpStream::connect(addr).await.expect("connect");
    let started = Instant::now();
    let head = format!("{head}\r\nHost: {addr}\r\n\r\n");
    tcp.write_all(head.as_bytes()).await.expect("send the head");
    tcp.write_all(body).await.expect("send the body");
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    let answer = loop {
        let n = tokio::time::timeout(Duration::from_secs(5), tcp.read(&mut buf))
            .await
            .expect("an answer within 5 s")
            .expect("read");
        got.extend_from_slice(&buf[..n]);
        if let Some(answer) = complete(&got) {
            break answer;
        }
        assert!(
            n > 0,
            "closed before a whole answer: {:?}",
            String::from_utf8_lossy(&got)
        );
    };
    (answer.0, answer.1, started.elapsed())
}

/// The status and JSON body of `bytes`, once they hold a whole answer with a
/// `Content-Length`.
fn complete(bytes: &[u8]) -> Option<(u16, Value)> {
    let text = std::str::from_utf8(bytes).ok()?;
    let (head, body) = text.split_once("\r\n\r\n")?;
    let status = head.split(' ').nth(1)?.parse().ok()?;
    let length: usize = head.lines().find_map(|l| {
        let (k, v) = l.split_once(':')?;
        k.eq_ignore_ascii_case("content-length")
            .then(|| v.trim().parse().ok())?
    })?;
    (body.len() >= length).then(|| (status, serde_json::from_str(&body[..length]).expect("JSON")))
}

/// A request with `content_type` (none if `None`) and `body`: its status and JSON body.
async fn send(
    req: reqwest::RequestBuilder,
    content_type: Option<&str>,
    body: &str,
) -> (u16, Value) {
    let req = match content_type {
        Some(ct) => req.header("content-type", ct),
        None => req,
    };
    let r = req.body(body.to_string()).send().await.expect("request");
    let status = r.status().as_u16();
    let ct = r.headers().get("content-type").cloned();
    let text = r.text().await.expect("body");
    assert_eq!(
        ct.as_ref().and_then(|v| v.to_str().ok()),
        Some("application/json"),
        "{status} {text}"
    );
    (status, serde_json::from_str(&text).expect("JSON"))
}

fn policies_in(server: &TestServer) -> Vec<String> {
    match std::fs::read_dir(&server.running.state.config.policies) {
        Ok(dir) => dir
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect(),
        Err(_) => Vec::new(),
    }
}

#[tokio::test]
async fn an_empty_admin_token_turns_the_admin_routes_off() {
    let server = TestServer::start_with(|c| c.admin_token = Some(String::new())).await;
    let client = reqwest::Client::new();
    let url = server.url("/admin/policies/x");
    for auth in [None, Some("Bearer "), Some("Bearer")] {
        let mut req = client.put(&url);
        if let Some(a) = auth {
            req = req.header("authorization", a);
        }
        let (status, e) = send(req, Some("application/octet-stream"), "not a model").await;
        assert_eq!(status, 403, "{auth:?} {e}");
        assert!(
            e["error"].as_str().unwrap().contains("--admin-token"),
            "{e}"
        );
    }
    assert_eq!(policies_in(&server), Vec::<String>::new());
}

#[tokio::test]
async fn a_refused_upload_is_answered_before_its_body_is_sent() {
    let server = TestServer::start_with(|c| {
        c.admin_token = Some(TOKEN.into());
        c.max_policy_bytes = 64 << 20;
    })
    .await;
    let addr = server.running.addr;
    // 50 MiB (within the limit) or 100 MiB (over it) declared, a few bytes sent: the
    // answer must not wait for the rest.
    let right = format!("\r\nAuthorization: Bearer {TOKEN}");
    for (length, auth, want) in [
        (50 << 20, "", 401),
        (50 << 20, "\r\nAuthorization: Bearer wrong", 401),
        (100 << 20, "\r\nAuthorization: Bearer wrong", 401),
        (100 << 20, &right as &str, 413),
    ] {
        let head = format!("PUT /admin/policies/x HTTP/1.1\r\nContent-Length: {length}{auth}");
        let (status, e, took) = raw(addr, &head, b"ONNX").await;
        assert_eq!(status, want, "{auth:?} {e}");
        assert!(e["error"].is_string(), "{e}");
        assert!(took < Duration::from_secs(2), "{auth:?} took {took:?}");
    }
    assert_eq!(policies_in(&server), Vec::<String>::new());
}

#[tokio::test]
async fn every_body_limit_holds_before_reading_and_while_streaming() {
    let server = TestServer::start_with(|c| c.max_frame_bytes = 1000).await;
    let addr = server.running.addr;
    for path in [
        "/matches",
        "/ladder/entrants",
        "/act",
        "/act/batch",
        "/agents/simple/action",
    ] {
        let head = format!(
            "POST {path} HTTP/1.1\r\nContent-Type: application/json\r\nContent-Length: 1000000"
        );
        let (status, e, took) = raw(addr, &head, b"{").await;
        assert_eq!(status, 413, "{path} {e}");
        assert!(e["error"].as_str().unwrap().contains("1000 bytes"), "{e}");
        assert!(took < Duration::from_secs(2), "{path} took {took:?}");
    }
    // A chunked body declares no length: it is refused once it passes the limit.
    let chunk = vec![b' '; 1500];
    let mut body = format!("{:x}\r\n", chunk.len()).into_bytes();
    body.extend_from_slice(&chunk);
    body.extend_from_slice(b"\r\n0\r\n\r\n");
    let head =
        "POST /matches HTTP/1.1\r\nContent-Type: application/json\r\nTransfer-Encoding: chunked";
    let (status, e, _) = raw(addr, head, &body).await;
    assert_eq!(status, 413, "{e}");
}

#[tokio::test]
async fn json_routes_take_only_application_json() {
    let server = TestServer::start().await;
    let client = reqwest::Client::new();
    let obs = integration::reference_observation_strings().remove(0);
    let act = json!({"agent": "simple", "obs": obs}).to_string();
    let batch = json!({"agent": "simple", "obs": [obs]}).to_string();
    let new_match = r#"{"seats": ["simple", "simple", "simple", "simple"], "step_ms": 0}"#;
    let cases: [(&str, &str, Option<&str>); 6] = [
        ("/matches", new_match, Some("text/plain")),
        ("/matches", new_match, None),
        (
            "/ladder/entrants",
            "name=somebody",
            Some("application/x-www-form-urlencoded"),
        ),
        ("/act", &act, Some("text/plain;charset=UTF-8")),
        ("/act", &act, Some("application/jsonx")),
        (
            "/act/batch",
            &batch,
            Some("multipart/form-data; boundary=x"),
        ),
    ];
    for (path, body, ct) in cases {
        let (status, e) = send(client.post(server.url(path)), ct, body).await;
        assert_eq!(status, 415, "{path} {ct:?} {e}");
        let why = e["error"].as_str().unwrap();
        assert!(
            why.contains("Content-Type") && why.contains("application/json"),
            "{e}"
        );
    }
    let listed = server.get_json("/matches").await;
    assert_eq!(
        listed["matches"],
        json!([]),
        "a refused POST created nothing"
    );
    for (path, body, created) in [
        ("/matches", new_match, 201),
        ("/ladder/entrants", r#"{"name": "somebody"}"#, 201),
        ("/act", &act as &str, 200),
        ("/act/batch", &batch, 200),
    ] {
        for ct in ["application/json", "Application/JSON; charset=utf-8"] {
            let body = if path == "/ladder/entrants" && ct != "application/json" {
                r#"{"name": "somebody-else"}"#
            } else {
                body
            };
            let (status, e) = send(client.post(server.url(path)), Some(ct), body).await;
            assert_eq!(status, created, "{path} {ct} {e}");
        }
    }
    // The reference's agent protocol takes its body whatever the Content-Type says.
    let init = r#"{"id": 0, "game_type": 1}"#;
    let (status, e) = send(
        client.post(server.url("/agents/simple/init_agent")),
        Some("text/plain"),
        init,
    )
    .await;
    assert_eq!(status, 200, "{e}");
}

#[tokio::test]
async fn other_origins_cannot_change_anything_and_allowed_ones_get_cors() {
    let viewer = "https://viewer.example";
    let server = TestServer::start_with(|c| c.allowed_origins = vec![viewer.into()]).await;
    let client = reqwest::Client::new();
    let body = r#"{"seats": ["simple", "simple", "simple", "simple"]}"#;
    let post = |origin: &str| client.post(server.url("/matches")).header("origin", origin);
    for evil in ["http://evil", "null", "http://127.0.0.1.evil"] {
        let (status, e) = send(post(evil), Some("application/json"), body).await;
        assert_eq!(status, 403, "{evil} {e}");
        assert!(e["error"].as_str().unwrap().contains(evil), "{e}");
    }
    let (status, e) = send(
        client
            .put(server.url("/admin/policies/x"))
            .header("origin", "http://evil"),
        None,
        "x",
    )
    .await;
    assert_eq!(status, 403, "{e}");
    assert_eq!(server.get_json("/matches").await["matches"], json!([]));

    // Reading stays open to every origin.
    let r = client
        .get(server.url("/matches"))
        .header("origin", "http://evil")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 200);
    assert!(r.headers().get("access-control-allow-origin").is_none());

    // The server's own origin, and an allowed one (with its CORS answer), may create.
    let own = format!("http://{}", server.running.addr);
    let (status, e) = send(post(&own), Some("application/json"), body).await;
    assert_eq!(status, 201, "{e}");
    let r = post(viewer)
        .header("content-type", "application/json")
        .body(body)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 201);
    assert_eq!(r.headers()["access-control-allow-origin"], viewer);

    // Browsers ask before a JSON POST: only the allowed origin is told yes.
    for (origin, allowed) in [(viewer, true), ("http://evil", false)] {
        let r = client
            .request(reqwest::Method::OPTIONS, server.url("/matches"))
            .header("origin", origin)
            .header("access-control-request-method", "POST")
            .header("access-control-request-headers", "content-type")
            .send()
            .await
            .unwrap();
        let allow = r.headers().get("access-control-allow-origin");
        assert_eq!(allow.is_some(), allowed, "{origin}: {:?}", r.headers());
    }

    // A page of another site cannot open a WebSocket to play either; the server's own
    // pages (the viewer's Play page) and allowed ones can.
    let addr = server.running.addr;
    for (origin, want) in [
        ("http://evil".to_string(), 403),
        (format!("http://{addr}"), 101),
        (viewer.to_string(), 101),
    ] {
        let head = format!(
            "GET / HTTP/1.1\r\nHost: {addr}\r\nOrigin: {origin}\r\nUpgrade: websocket\r\n\
             Connection: Upgrade\r\nSec-WebSocket-Version: 13\r\n\
             Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\r\n"
        );
        let mut tcp = TcpStream::connect(addr).await.unwrap();
        tcp.write_all(head.as_bytes()).await.unwrap();
        let mut buf = [0u8; 512];
        let n = tokio::time::timeout(Duration::from_secs(5), tcp.read(&mut buf))
            .await
            .expect("an answer")
            .unwrap();
        let status = String::from_utf8_lossy(&buf[..n]);
        assert!(
            status.starts_with(&format!("HTTP/1.1 {want}")),
            "{origin}: {status}"
        );
    }
}

#[tokio::test]
async fn every_error_is_json() {
    let server = TestServer::start_with(|c| c.max_frame_bytes = 100).await;
    let client = reqwest::Client::new();
    let cases = [
        (reqwest::Method::GET, "/matches/%FF%FE", 400),
        (reqwest::Method::GET, "/replays/%FF", 400),
        (reqwest::Method::GET, "/replays/%FF/states", 400),
        (reqwest::Method::GET, "/ladder/entrants/%C3%28", 400),
        (reqwest::Method::POST, "/agents/%FF/action", 400),
        (reqwest::Method::GET, "/no/such/route", 404),
        (reqwest::Method::DELETE, "/matches", 405),
        // A WebSocket route asked without the upgrade.
        (reqwest::Method::GET, "/", 400),
    ];
    for (method, path, want) in cases {
        let (status, e) = send(client.request(method.clone(), server.url(path)), None, "").await;
        assert_eq!(status, want, "{method} {path} {e}");
        assert!(!e["error"].as_str().unwrap().is_empty(), "{e}");
    }
    let big = format!(r#"{{"seats": ["{}"]}}"#, "x".repeat(200));
    let (status, e) = send(
        client.post(server.url("/matches")),
        Some("application/json"),
        &big,
    )
    .await;
    assert_eq!(status, 413, "{e}");
    assert!(e["error"].is_string(), "{e}");
}

#[tokio::test]
async fn a_body_trickled_in_is_answered_408_at_the_body_timeout() {
    let server = TestServer::start_with(|c| c.body_read_timeout_ms = 300).await;
    let addr = server.running.addr;
    // The head says 100 bytes; ten come, then nothing.
    let head = "POST /matches HTTP/1.1\r\nContent-Type: application/json\r\nContent-Length: 100";
    let (status, v, took) = raw(addr, head, b"{\"seats\": ").await;
    assert_eq!(status, 408, "{v}");
    assert!(
        v["error"].as_str().unwrap().contains("body-read-timeout"),
        "{v}"
    );
    assert!(took >= Duration::from_millis(250), "{took:?}");
    assert!(took < Duration::from_secs(4), "{took:?}");
}
