//! HTTP seats: the server in the reference's `DockerAgent` role, calling agent servers of
//! the docker-agent protocol. A real server on a real port seats our own `--agent-port`
//! routes by URL in full matches and ladder games, with their timings recorded where the
//! WebSocket players' are; a stub agent server (a few lines of HTTP/1.1 over TCP, below)
//! records every request it gets and answers late, too big or malformed on purpose; and
//! every refusal (hosts not listed, loopback behind a listed name, keys without the right,
//! anonymous callers) is a 4xx naming its reason.

use integration::ws_client::{self, Client};
use integration::{on_both_backends, TestServer};
use serde_json::{json, Value};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};

const ADMIN: &str = "seat-admin";

/// `POST path` with `body` and, if any, `Authorization: Bearer auth`: status and JSON.
async fn post(s: &TestServer, path: &str, auth: Option<&str>, body: &Value) -> (u16, Value) {
    send(s, reqwest::Method::POST, path, auth, body).await
}

async fn send(
    s: &TestServer,
    method: reqwest::Method,
    path: &str,
    auth: Option<&str>,
    body: &Value,
) -> (u16, Value) {
    let mut req = reqwest::Client::new()
        .request(method, s.url(path))
        .json(body);
    if let Some(a) = auth {
        req = req.header("authorization", format!("Bearer {a}"));
    }
    let r = req.send().await.expect("request");
    let status = r.status().as_u16();
    (status, r.json().await.expect("a JSON answer"))
}

/// A server listing loopback for HTTP seats, with the admin token and `agents` agent ports.
async fn seat_server(agents: &[&str], edit: impl FnOnce(&mut server::ServerConfig)) -> TestServer {
    TestServer::start_with(|c| {
        c.admin_token = Some(ADMIN.into());
        c.http_seat_hosts = vec!["127.0.0.1".into()];
        c.agent_ports = agents.iter().map(|a| (0, a.to_string())).collect();
        edit(c);
    })
    .await
}

fn agent_url(s: &TestServer, i: usize) -> String {
    format!("http://{}", s.running.agent_addrs[i].1)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_match_seats_our_agent_port_by_url_and_records_its_timings() {
    let s = seat_server(&["simple"], |_| {}).await;
    let url = agent_url(&s, 0);
    let (status, m) = post(
        &s,
        "/matches",
        Some(ADMIN),
        &json!({"seats": [{"http": url}, "simple", "static", "simple"], "seed": 5}),
    )
    .await;
    assert_eq!(status, 201, "{m}");
    assert_eq!(m["status"], "running");
    assert_eq!(m["seats"][0], json!(url), "{m}");
    assert_eq!(m["deadline_ms"], 150, "the reference DockerAgent's timeout");
    let id = m["id"].as_str().unwrap();
    let done = s.finished(id, 120).await;
    let seat = &done["timings"]["seats"][0];
    assert_eq!(seat["kind"], "http", "{seat}");
    assert_eq!(seat["url"], json!(url));
    let on_time = seat["on_time"].as_u64().unwrap();
    let missing = seat["missing"].as_u64().unwrap();
    assert!(on_time > 10, "{seat}");
    assert!(
        missing * 50 <= on_time,
        "at most 2% late on loopback: {seat}"
    );
    assert!(seat["p50_reply_ms"].as_f64().unwrap() > 0.0, "{seat}");
    assert!(seat["p99_reply_ms"].as_f64().unwrap() >= seat["p50_reply_ms"].as_f64().unwrap());
    assert_eq!(seat["left_at_step"], Value::Null, "{seat}");
    // The WebSocket players' timing fields, for the HTTP seat too.
    for key in ["stale", "repeated", "mean_reply_ms"] {
        assert!(seat.get(key).is_some(), "{key}: {seat}");
    }
    let metrics = &s.running.state.metrics;
    assert_eq!(
        metrics.counter("http_seat_connections_total", ""),
        1,
        "ping, init_agent, every action, episode_end and shutdown on one kept-alive connection"
    );
    assert_eq!(
        metrics.counter("http_seat_calls_total", "outcome=\"answered\""),
        on_time
    );
    // The agent port played it: its SimpleAgent was made, asked and shut down. A request
    // is counted once its handler returns, which can be just after the match saw the
    // answer: read the counters until the last call is in (on a loaded machine, a while).
    let served = |text: &str| text.contains("agent_port/shutdown");
    let until = Instant::now() + Duration::from_secs(30);
    let mut text = String::new();
    while !served(&text) && Instant::now() < until {
        text = reqwest::get(s.url("/metrics"))
            .await
            .unwrap()
            .text()
            .await
            .unwrap();
        if !served(&text) {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }
    for route in ["init_agent", "action", "episode_end", "shutdown"] {
        assert!(
            text.contains(&format!("agent_port/{route}")),
            "{route} not served:\n{text}"
        );
    }
    // The replay holds the seat's URL and plays again exactly.
    let replay = s.get_json(&format!("/replays/{id}")).await;
    assert_eq!(replay["agents"][0], json!(url), "{}", replay["agents"]);
}

/// What the stub agent server heard: per request its method and path, and its body.
type Heard = Arc<Mutex<Vec<(String, String)>>>;

/// How the stub answers its `n`th `/action` (from 0).
#[derive(Clone, Copy)]
enum Answer {
    Act(u8),
    /// Up, with the radio words 7 and 2: `[1, 7, 2]`.
    Talk,
    /// After this long.
    Late(Duration),
    /// A body over the server's limit.
    Huge,
    Malformed,
    /// `500 Internal Server Error`.
    Error,
}

/// An agent server of the docker-agent protocol on a free port that records each request
/// and answers `/action` as `plan` says; its address and what it heard.
async fn stub(plan: fn(usize) -> Answer) -> (String, Heard) {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let heard: Heard = Arc::default();
    let log = heard.clone();
    tokio::spawn(async move {
        let actions = Arc::new(std::sync::atomic::AtomicUsize::new(0));
        while let Ok((conn, _)) = listener.accept().await {
            tokio::spawn(serve_stub(conn, log.clone(), actions.clone(), plan));
        }
    });
    (format!("http://{addr}"), heard)
}

async fn serve_stub(
    mut conn: TcpStream,
    log: Heard,
    actions: Arc<std::sync::atomic::AtomicUsize>,
    plan: fn(usize) -> Answer,
) {
    let mut buf = Vec::new();
    loop {
        let head_end = loop {
            if let Some(i) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
                break i + 4;
            }
            let mut chunk = [0u8; 4096];
            match conn.read(&mut chunk).await {
                Ok(0) | Err(_) => return,
                Ok(n) => buf.extend_from_slice(&chunk[..n]),
            }
        };
        let head = String::from_utf8_lossy(&buf[..head_end]).to_string();
        let len: usize = head
            .lines()
            .find_map(|l| {
                let (k, v) = l.split_once(':')?;
                k.eq_ignore_ascii_case("content-length")
                    .then(|| v.trim().parse().unwrap())
            })
            .unwrap_or(0);
        while buf.len() < head_end + len {
            let mut chunk = [0u8; 65536];
            match conn.read(&mut chunk).await {
                Ok(0) | Err(_) => return,
                Ok(n) => buf.extend_from_slice(&chunk[..n]),
            }
        }
        let body = String::from_utf8_lossy(&buf[head_end..head_end + len]).to_string();
        buf.drain(..head_end + len);
        let line = head.lines().next().unwrap_or_default().to_string();
        let route = line.split(' ').take(2).collect::<Vec<_>>().join(" ");
        let json_type = head
            .to_ascii_lowercase()
            .contains("content-type: application/json");
        log.lock().unwrap().push((route.clone(), body.clone()));
        let mut status = "200 OK";
        let answer = if route == "POST /action" {
            assert!(json_type, "{head}");
            let n = actions.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
            match plan(n) {
                Answer::Act(a) => format!("{{\"action\": {a}}}"),
                Answer::Talk => "{\"action\": [1, 7, 2]}".to_string(),
                Answer::Late(d) => {
                    tokio::time::sleep(d).await;
                    "{\"action\": 1}".to_string()
                }
                Answer::Huge => format!("{{\"action\": 1, \"pad\": \"{}\"}}", "x".repeat(100_000)),
                Answer::Malformed => "<html>500 Internal Server Error</html>".to_string(),
                Answer::Error => {
                    status = "500 Internal Server Error";
                    "{\"error\": \"the agent crashed\"}".to_string()
                }
            }
        } else {
            "{\"success\":true}\n".to_string()
        };
        let reply = format!(
            "HTTP/1.1 {status}\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{answer}",
            answer.len()
        );
        if conn.write_all(reply.as_bytes()).await.is_err() {
            return;
        }
    }
}

/// The per-move deadline of the match [`mostly_up`] plays.
const STUB_DEADLINE_MS: u64 = 2000;

/// Late for the first 3 actions, then 3 too big, 3 malformed, 3 failed (500), then Up (1)
/// always.
fn mostly_up(n: usize) -> Answer {
    match n {
        0..=2 => Answer::Late(Duration::from_millis(STUB_DEADLINE_MS + 300)),
        3..=5 => Answer::Huge,
        6..=8 => Answer::Malformed,
        9..=11 => Answer::Error,
        _ => Answer::Act(1),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn requests_are_the_reference_dockeragents_and_late_big_or_bad_answers_play_stop() {
    let (url, heard) = stub(mostly_up).await;
    let s = seat_server(&[], |_| {}).await;
    let (status, m) = post(
        &s,
        "/matches",
        Some(ADMIN),
        &json!({"seats": ["static", {"http": url}, "static", "static"], "seed": 3,
                "deadline_ms": STUB_DEADLINE_MS}),
    )
    .await;
    assert_eq!(status, 201, "{m}");
    let id = m["id"].as_str().unwrap().to_string();
    let done = s.finished(&id, 120).await;
    let seat = &done["timings"]["seats"][1];
    assert_eq!(seat["kind"], "http");
    assert_eq!(seat["missing"], 3, "3 late: {seat}");
    assert_eq!(
        seat["failed"], 9,
        "3 too big, 3 malformed, 3 failed: {seat}"
    );
    let steps = done["steps"].as_u64().unwrap();
    // A failed answer plays Stop at once: the match waited out the deadline only for the
    // three late ones (the nine failed would add 18 s).
    let waits = &done["timings"]["remote_wait_ms"];
    let waited_ms = waits["mean"].as_f64().unwrap() * waits["steps"].as_f64().unwrap();
    let late_ms = 3.0 * STUB_DEADLINE_MS as f64;
    assert!(
        waited_ms < late_ms + 6000.0,
        "waited {waited_ms} ms in all, {late_ms} of them for the late answers: {waits}"
    );
    // Each request as the reference sends it, in its order.
    let heard = heard.lock().unwrap().clone();
    let routes: Vec<&str> = heard.iter().map(|(r, _)| r.as_str()).collect();
    assert_eq!(routes[0], "GET /ping");
    assert_eq!(
        heard[1],
        (
            "POST /init_agent".into(),
            r#"{"id": "1", "game_type": "2"}"#.into()
        )
    );
    let n = routes.len();
    assert_eq!(routes[n - 2..], ["POST /episode_end", "POST /shutdown"]);
    assert_eq!(heard[n - 1].1, "{}");
    let reward = &heard[n - 2].1;
    let rewards = done["rewards"].as_array().unwrap();
    assert_eq!(*reward, format!("{{\"reward\": \"{}\"}}", rewards[1]));
    let acts = &heard[2..n - 2];
    assert!(acts.iter().all(|(r, _)| r == "POST /action"));
    // One request per step the seat was alive (a dead seat is not asked).
    let replay = s.get_json(&format!("/replays/{id}")).await;
    let asked = acts.len() as u64;
    assert!(asked <= steps && asked > 12, "{asked} of {steps}");
    for (i, (_, body)) in acts.iter().enumerate() {
        let b: Value = serde_json::from_str(body).unwrap();
        assert_eq!(b["action_space"], "6");
        let obs: Value = serde_json::from_str(b["obs"].as_str().unwrap()).unwrap();
        assert_eq!(obs["step_count"], i, "{body}");
        assert!(
            body.starts_with("{\"obs\": \"{\\\"alive\\\": [10, 11, 12, 13], \\\"board\\\": [["),
            "Python's json.dumps of the reference's dict: {}",
            &body[..120.min(body.len())]
        );
        assert!(body.ends_with("\", \"action_space\": \"6\"}"), "{body}");
        // What the seat played: Stop for the twelve answers that failed, Up for the rest.
        let played = &replay["actions"][i][1];
        assert_eq!(
            *played,
            if i < 12 { json!(0) } else { json!(1) },
            "step {i}"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_seat_that_never_answers_plays_stop_and_the_match_ends() {
    // A port nothing listens on.
    let gone = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let url = format!("http://{}", gone.local_addr().unwrap());
    drop(gone);
    let s = seat_server(&[], |c| c.http_seat_wait_s = 1).await;
    let (status, m) = post(
        &s,
        "/matches",
        Some(ADMIN),
        &json!({"seats": [{"http": url}, "static", "static", "static"], "seed": 1}),
    )
    .await;
    assert_eq!(status, 201, "{m}");
    let done = s.finished(m["id"].as_str().unwrap(), 60).await;
    let seat = &done["timings"]["seats"][0];
    assert_eq!(
        (seat["left_at_step"].clone(), seat["on_time"].clone()),
        (json!(0), json!(0)),
        "{seat}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ladder_entrants_by_url_play_ladder_games_with_their_timings() {
    let s = seat_server(&["simple", "simple"], |c| {
        c.ladder_concurrency = 1;
        c.ladder_agents = vec!["static".into()];
    })
    .await;
    let urls = [agent_url(&s, 0), agent_url(&s, 1)];
    let (status, e) = post(
        &s,
        "/ladder/entrants",
        Some(ADMIN),
        &json!({"name": "docker-simple", "http": urls}),
    )
    .await;
    assert_eq!(status, 201, "{e}");
    assert_eq!(e, json!({"name": "docker-simple", "http": urls}));
    let until = Instant::now() + Duration::from_secs(120);
    let entrant = loop {
        let e = s.get_json("/ladder/entrants/docker-simple").await;
        if e["games"].as_u64().unwrap_or(0) >= 2 {
            break e;
        }
        assert!(Instant::now() < until, "no ladder games: {e}");
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    assert_eq!(
        (entrant["kind"].clone(), entrant["active"].clone()),
        (json!("http"), json!(true))
    );
    let played = entrant["history"][0]["match_id"]
        .as_str()
        .unwrap()
        .to_string();
    let m = s.get_json(&format!("/matches/{played}")).await;
    assert_eq!(m["source"], "ladder");
    let http: Vec<&Value> = m["timings"]["seats"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| t["kind"] == "http")
        .collect();
    assert_eq!(http.len(), 2, "both of the entrant's seats: {m}");
    let mut seen: Vec<&str> = http.iter().map(|t| t["url"].as_str().unwrap()).collect();
    seen.sort();
    let mut want: Vec<&str> = urls.iter().map(String::as_str).collect();
    want.sort();
    assert_eq!(seen, want);
    assert!(
        http.iter().all(|t| t["on_time"].as_u64().unwrap() > 0),
        "{m}"
    );
    s.check_ladder().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn without_listed_hosts_every_http_seat_is_refused_naming_the_flag() {
    let s = TestServer::start_with(|c| c.admin_token = Some(ADMIN.into())).await;
    let body = json!({"seats": [{"http": "http://127.0.0.1:10080"}, "simple", "simple", "simple"]});
    let (status, e) = post(&s, "/matches", Some(ADMIN), &body).await;
    assert_eq!(status, 403, "{e}");
    assert_eq!(e["field"], "seats[0]");
    assert!(
        e["error"].as_str().unwrap().contains("--http-seat-hosts"),
        "{e}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hosts_not_listed_and_loopback_behind_a_listed_name_are_refused() {
    let s = seat_server(&[], |c| {
        c.http_seat_hosts = vec!["localhost".into(), "127.0.0.1:9".into()];
    })
    .await;
    let seat = |url: &str| json!({"seats": [{"http": url}, "simple", "simple", "simple"]});
    for (url, status, says) in [
        (
            "http://agents.example.org:10080",
            403,
            "is not listed in --http-seat-hosts",
        ),
        ("http://10.1.2.3:10080", 403, "is not listed"),
        (
            "http://127.0.0.1:10",
            403,
            "host 127.0.0.1:10 is not listed",
        ),
        // Listed by name only: the name resolves to loopback, which is not listed so.
        ("http://localhost:8", 403, "is a loopback address"),
        ("https://127.0.0.1:9", 400, "https is not supported"),
        ("http://user:pw@127.0.0.1:9", 400, "user or password"),
    ] {
        let (got, e) = post(&s, "/matches", Some(ADMIN), &seat(url)).await;
        assert_eq!(got, status, "{url}: {e}");
        assert!(e["error"].as_str().unwrap().contains(says), "{url}: {e}");
        assert_eq!(e["field"], "seats[0]", "{e}");
    }
    // The same agent server at two seats.
    let url = "http://127.0.0.1:9";
    let (got, e) = post(
        &s,
        "/matches",
        Some(ADMIN),
        &json!({"seats": [{"http": url}, "simple", {"http": url}, "simple"]}),
    )
    .await;
    assert_eq!((got, e["field"].clone()), (400, json!("seats[2]")), "{e}");
    // Ladder entrants are checked alike.
    let (got, e) = post(
        &s,
        "/ladder/entrants",
        Some(ADMIN),
        &json!({"name": "x", "http": ["http://localhost:8", "http://127.0.0.1:9"]}),
    )
    .await;
    assert_eq!((got, e["field"].clone()), (403, json!("http[0]")), "{e}");
}

on_both_backends! {
    async fn only_the_admin_and_keys_given_the_right_may_name_http_seats(backend: Backend) {
        let s = TestServer::start_on(backend, |c| {
            c.admin_token = Some(ADMIN.into());
            c.http_seat_hosts = vec!["127.0.0.1".into()];
            c.agent_ports = vec![(0, "static".into())];
        })
        .await;
        let url = agent_url(&s, 0);
        let body = json!({"seats": [{"http": url}, "static", "static", "static"], "seed": 2});
        let (status, e) = post(&s, "/matches", None, &body).await;
        assert_eq!(status, 403, "anonymous: {e}");
        assert!(e["error"].as_str().unwrap().contains("the admin token or an API key with the 'http_seats' permission"), "{e}");
        let (_, made) = post(&s, "/admin/keys", Some(ADMIN), &json!({"name": "bob"})).await;
        let key = made["key"].as_str().unwrap().to_string();
        let (status, e) = post(&s, "/matches", Some(&key), &body).await;
        assert_eq!(status, 403, "a key without the right: {e}");
        assert!(e["error"].as_str().unwrap().contains("API key 'bob' may not name HTTP seats"), "{e}");
        let entrant = json!({"name": "bobs", "http": [url, "http://127.0.0.1:9"]});
        let (status, _) = post(&s, "/ladder/entrants", Some(&key), &entrant).await;
        assert_eq!(status, 403);
        // The operator gives the right; it counts at once.
        let permit = |p: Value| json!({"permissions": p});
        let path = "/admin/keys/bob/permissions";
        let (status, e) = send(&s, reqwest::Method::PUT, path, Some(&key), &permit(json!(["http_seats"]))).await;
        assert_eq!(status, 401, "only with the admin token: {e}");
        let (status, e) = send(&s, reqwest::Method::PUT, path, Some(ADMIN), &permit(json!(["fly"]))).await;
        assert_eq!((status, e["field"].clone()), (400, json!("permissions")), "{e}");
        let (status, e) = send(&s, reqwest::Method::PUT, "/admin/keys/nobody/permissions", Some(ADMIN), &permit(json!([]))).await;
        assert_eq!(status, 404, "{e}");
        let (status, e) = send(&s, reqwest::Method::PUT, path, Some(ADMIN), &permit(json!(["http_seats"]))).await;
        assert_eq!(status, 200, "{e}");
        assert_eq!(e, json!({"name": "bob", "permissions": ["http_seats"]}));
        let listed = reqwest::Client::new()
            .get(s.url("/admin/keys"))
            .header("authorization", format!("Bearer {ADMIN}"))
            .send().await.unwrap().json::<Value>().await.unwrap();
        assert_eq!(listed["keys"][0]["permissions"], json!(["http_seats"]), "{listed}");
        let (status, m) = post(&s, "/matches", Some(&key), &body).await;
        assert_eq!(status, 201, "{m}");
        assert_eq!(m["owner"], "bob");
        s.finished(m["id"].as_str().unwrap(), 120).await;
        // Taken away, refused again at once.
        let (status, _) = send(&s, reqwest::Method::PUT, path, Some(ADMIN), &permit(json!([]))).await;
        assert_eq!(status, 200);
        let (status, _) = post(&s, "/matches", Some(&key), &body).await;
        assert_eq!(status, 403);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn http_seats_count_against_the_running_matches_quota() {
    let (url, _) = stub(|_| Answer::Late(Duration::from_millis(400))).await;
    let s = seat_server(&[], |c| c.key_quotas.running_matches = 1).await;
    let (_, made) = post(&s, "/admin/keys", Some(ADMIN), &json!({"name": "carol"})).await;
    let key = made["key"].as_str().unwrap().to_string();
    let (status, _) = send(
        &s,
        reqwest::Method::PUT,
        "/admin/keys/carol/permissions",
        Some(ADMIN),
        &json!({"permissions": ["http_seats"]}),
    )
    .await;
    assert_eq!(status, 200);
    let body = json!({"seats": [{"http": url}, "static", "static", "static"], "deadline_ms": 50});
    let (status, m) = post(&s, "/matches", Some(&key), &body).await;
    assert_eq!(status, 201, "{m}");
    let (status, e) = post(&s, "/matches", Some(&key), &body).await;
    assert_eq!(
        (status, e["quota"].clone()),
        (429, json!("running_matches")),
        "{e}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn in_radio_games_the_action_space_is_a_tuple_and_a_list_answer_talks() {
    let (url, heard) = stub(|_| Answer::Talk).await;
    let s = seat_server(&[], |_| {}).await;
    let (status, m) = post(
        &s,
        "/matches",
        Some(ADMIN),
        &json!({"env": "radio", "seats": [{"http": url}, "static", "static", "static"],
                "seed": 6, "deadline_ms": 500}),
    )
    .await;
    assert_eq!(status, 201, "{m}");
    let id = m["id"].as_str().unwrap().to_string();
    let done = s.finished(&id, 120).await;
    let heard = heard.lock().unwrap().clone();
    assert_eq!(heard[1].1, r#"{"id": "0", "game_type": "3"}"#);
    let acts: Vec<&(String, String)> = heard.iter().filter(|(r, _)| r == "POST /action").collect();
    assert!(!acts.is_empty());
    assert!(acts
        .iter()
        .all(|(_, b)| b.ends_with("\", \"action_space\": \"[6, 8, 8]\"}")));
    let on_time = done["timings"]["seats"][0]["on_time"].as_u64().unwrap() as usize;
    assert_eq!(on_time, acts.len(), "{}", done["timings"]);
    let replay = s.get_json(&format!("/replays/{id}")).await;
    for step in 0..acts.len() {
        assert_eq!(replay["actions"][step][0], json!(1), "step {step}");
        assert_eq!(replay["messages"][step][0], json!([7, 2]), "step {step}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_vs_room_seats_agent_servers_by_url_for_whoever_may_name_them() {
    let s = seat_server(&["simple", "simple"], |_| {}).await;
    let (a, b) = (agent_url(&s, 0), agent_url(&s, 1));
    let room = format!("vs:{a},static,{b}");
    // Anonymous callers may not name agent servers; the refusal says who may.
    let mut anon = Client::connect(&s.ws_url()).await;
    let reply = anon.join(Some(&room)).await;
    assert_eq!(reply["intent"], 11, "{reply}");
    assert!(
        reply["error"].as_str().unwrap().contains("admin token"),
        "{reply}"
    );
    // One agent server for several seats, or a host not listed, is refused by name.
    let mut c = Client::connect(&format!("{}?key={ADMIN}", s.ws_url())).await;
    for (bad, says) in [
        (format!("vs:{a}"), "plays one agent"),
        (format!("vs:{a},static,{a}"), "plays another seat already"),
        (
            "vs:http://10.1.2.3:1,static,static".to_string(),
            "not listed",
        ),
        (format!("vs:{a},static"), "three seats"),
    ] {
        let reply = c.join(Some(&bad)).await;
        assert_eq!(reply["intent"], 11, "{bad}: {reply}");
        assert!(
            reply["error"].as_str().unwrap().contains(says),
            "{bad}: {reply}"
        );
    }
    // The admin's client plays the two agent servers and a hosted agent to the end.
    let reply = c.join(Some(&room)).await;
    assert_eq!(reply["intent"], 13, "{reply}");
    let id = c.wait_start().await;
    let end = c.play(ws_client::stop).await;
    assert!(end.reward.is_some(), "{end:?}");
    let m = s.finished(&id, 120).await;
    assert_eq!(m["seats"], json!(["remote", a, "static", b]), "{m}");
    assert_eq!(m["source"], "vs");
    assert_eq!(m["deadline_ms"], 150, "the reference DockerAgent's timeout");
    for (seat, url) in [(1, &a), (3, &b)] {
        let t = &m["timings"]["seats"][seat];
        assert_eq!(
            (&t["kind"], &t["url"]),
            (&json!("http"), &json!(url)),
            "{t}"
        );
        assert!(t["on_time"].as_u64().unwrap() > 0, "{t}");
    }
    assert_eq!(
        s.running
            .state
            .metrics
            .counter("http_seat_connections_total", ""),
        2,
        "one kept-alive connection per agent server"
    );
}
