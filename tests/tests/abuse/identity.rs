//! Identity and quotas against hostile clients (see `docs/security.md`): API keys made by
//! the operator or by self-registration, stored hashed and refused once revoked; anonymous
//! clients counted per address, or refused with `--anonymous deny`; each quota (request
//! rate, sockets, waiting and running matches, `/act` sessions, ladder entrants) answered
//! 429 with `Retry-After` and the quota's name, or `fail` on the socket, without touching
//! other clients; owners shown by name only; a match request cancelled halfway leaves no
//! match waiting forever. Every loop is bounded; everything runs on loopback.

use integration::ws_client::{Client, Frame};
use integration::TestServer;
use serde_json::{json, Value};
use std::net::IpAddr;
use std::time::Duration;
use tokio::io::AsyncWriteExt;

const ADMIN: &str = "abuse-admin";

/// A request's status, `Retry-After` and JSON body.
async fn send(req: reqwest::RequestBuilder) -> (u16, Option<u64>, Value) {
    let r = req.send().await.expect("request");
    let status = r.status().as_u16();
    let retry = r
        .headers()
        .get("retry-after")
        .and_then(|v| v.to_str().ok()?.parse().ok());
    let text = r.text().await.expect("body");
    let v = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{status} {text:?}: {e}"));
    (status, retry, v)
}

/// An HTTP client sending from `from` (a loopback address: 127.0.0.x) with `key`.
fn client(from: &str, key: Option<&str>) -> reqwest::Client {
    let mut headers = reqwest::header::HeaderMap::new();
    if let Some(k) = key {
        headers.insert("authorization", format!("Bearer {k}").parse().unwrap());
    }
    reqwest::Client::builder()
        .local_address(from.parse::<IpAddr>().unwrap())
        .default_headers(headers)
        .build()
        .unwrap()
}

async fn make_key(s: &TestServer, name: &str) -> String {
    let (status, _, v) = send(
        client("127.0.0.1", Some(ADMIN))
            .post(s.url("/admin/keys"))
            .json(&json!({ "name": name })),
    )
    .await;
    assert_eq!(status, 201, "{v}");
    v["key"].as_str().unwrap().to_string()
}

fn assert_quota(got: (u16, Option<u64>, Value), quota: &str) {
    let (status, retry, v) = got;
    assert_eq!(status, 429, "{v}");
    assert_eq!(v["quota"], quota, "{v}");
    assert!(v["error"].as_str().unwrap().contains(quota), "{v}");
    assert!(retry.is_some_and(|r| r >= 1), "Retry-After: {retry:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn keys_are_made_shown_once_stored_hashed_and_refused_once_revoked() {
    let s = TestServer::start_with(|c| c.admin_token = Some(ADMIN.into())).await;
    let key = make_key(&s, "alice").await;
    assert!(key.starts_with("pmk_"));
    // A second key of the name is refused; without the token nothing is made.
    let admin = client("127.0.0.1", Some(ADMIN));
    let (status, _, _) = send(
        admin
            .post(s.url("/admin/keys"))
            .json(&json!({"name": "alice"})),
    )
    .await;
    assert_eq!(status, 409);
    let (status, _, _) = send(
        client("127.0.0.1", None)
            .post(s.url("/admin/keys"))
            .json(&json!({"name": "x"})),
    )
    .await;
    assert_eq!(status, 401);
    let (_, _, listed) = send(admin.get(s.url("/admin/keys"))).await;
    assert_eq!(listed["keys"][0]["name"], "alice");
    assert!(
        !listed.to_string().contains(&key[4..20]),
        "a key listed: {listed}"
    );
    let db = std::fs::read(s.dir.path().join("data/pommer.db")).unwrap();
    let text = String::from_utf8_lossy(&db);
    assert!(!text.contains(&key), "the key itself is in the database");

    // The key names its holder: its matches are owned by "alice".
    let alice = client("127.0.0.1", Some(&key));
    let (status, _, m) = send(
        alice
            .post(s.url("/matches"))
            .json(&json!({"seats": ["static", "static", "static", "static"]})),
    )
    .await;
    assert_eq!((status, m["owner"].as_str()), (201, Some("alice")), "{m}");
    // An unknown key is refused, not taken as anonymous.
    let wrong = client("127.0.0.1", Some("pmk_0000"));
    let (status, _, v) = send(wrong.get(s.url("/matches"))).await;
    assert_eq!(
        (status, v["field"].as_str()),
        (401, Some("Authorization")),
        "{v}"
    );
    // A WebSocket client sends it as ?key=.
    let url = format!("{}?key={key}", s.ws_url());
    let mut ws = Client::connect(&url).await;
    assert_eq!(ws.join(Some("vs:static")).await["intent"], 13);

    let (status, _, _) = send(admin.delete(s.url("/admin/keys/alice"))).await;
    assert_eq!(status, 200);
    let (status, _, v) = send(alice.get(s.url("/matches"))).await;
    assert_eq!(status, 401, "{v}");
    let refused = tokio_tungstenite::connect_async(url.as_str()).await;
    assert!(refused.is_err(), "a revoked key's upgrade is refused");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn keys_made_offline_on_the_database_work_on_the_server() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    std::fs::create_dir_all(&data).unwrap();
    // What `server keys create` does, on the database the server then opens.
    let key = {
        let at = server::db::Location::Sqlite(data.join("pommer.db"));
        let db = server::db::Db::open_beside_server(&at).await.unwrap();
        let keys = server::access::keys::Keys::new(db);
        let key = keys
            .create("offline", server::access::keys::Origin::Cli)
            .await
            .unwrap();
        keys.close().await.unwrap();
        key
    };
    let s = TestServer::start_with(|c| {
        c.data_dir = data.clone();
        c.anonymous = server::config::Anonymous::Deny;
    })
    .await;
    let (status, _, m) = send(
        client("127.0.0.1", Some(&key))
            .post(s.url("/matches"))
            .json(&json!({"seats": ["static", "static", "static", "static"]})),
    )
    .await;
    assert_eq!((status, m["owner"].as_str()), (201, Some("offline")), "{m}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn anonymous_deny_lets_strangers_read_but_not_play() {
    let s = TestServer::start_with(|c| {
        c.admin_token = Some(ADMIN.into());
        c.anonymous = server::config::Anonymous::Deny;
    })
    .await;
    let anon = client("127.0.0.1", None);
    let (status, _, _) = send(anon.get(s.url("/matches"))).await;
    assert_eq!(status, 200);
    let (status, _, v) = send(
        anon.post(s.url("/matches"))
            .json(&json!({"seats": ["static", "static", "static", "static"]})),
    )
    .await;
    assert_eq!(status, 401, "{v}");
    assert!(v["error"].as_str().unwrap().contains("API key"), "{v}");
    let (status, _, _) = send(
        anon.post(s.url("/act"))
            .json(&json!({"agent": "static", "obs": {}})),
    )
    .await;
    assert_eq!(status, 401);
    assert!(tokio_tungstenite::connect_async(s.ws_url()).await.is_err());
    let key = make_key(&s, "bob").await;
    let mut ws = Client::connect(&format!("{}?key={key}", s.ws_url())).await;
    assert_eq!(ws.join(Some("vs:static")).await["intent"], 13);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn self_registration_is_off_unless_asked_and_limited_per_address() {
    let off = TestServer::start().await;
    let (status, _, _) = send(
        client("127.0.0.1", None)
            .post(off.url("/keys"))
            .json(&json!({"name": "a"})),
    )
    .await;
    assert_eq!(status, 403);
    let s = TestServer::start_with(|c| {
        c.open_registration = true;
        c.registrations_per_hour = 2;
    })
    .await;
    let here = client("127.0.0.1", None);
    for name in ["r1", "r2"] {
        let (status, _, v) = send(here.post(s.url("/keys")).json(&json!({ "name": name }))).await;
        assert_eq!(status, 201, "{v}");
    }
    // A bad name costs nothing; a third key this hour from this address is refused.
    let (status, _, _) = send(here.post(s.url("/keys")).json(&json!({"name": "a b"}))).await;
    assert_eq!(status, 400);
    assert_quota(
        send(here.post(s.url("/keys")).json(&json!({"name": "r3"}))).await,
        "registrations",
    );
    let there = client("127.0.0.2", None);
    let (status, _, v) = send(there.post(s.url("/keys")).json(&json!({"name": "r3"}))).await;
    assert_eq!(status, 201, "another address: {v}");
    // The registered key works.
    let key = v["key"].as_str().unwrap();
    let (_, _, m) = send(
        client("127.0.0.2", Some(key))
            .post(s.url("/matches"))
            .json(&json!({"seats": ["static", "static", "static", "static"]})),
    )
    .await;
    assert_eq!(m["owner"], "r3");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_request_rate_is_per_client() {
    let s = TestServer::start_with(|c| {
        c.admin_token = Some(ADMIN.into());
        c.anonymous_quotas.rate = 5;
        c.anonymous_quotas.burst = 5;
    })
    .await;
    let key = make_key(&s, "fast").await;
    let anon = client("127.0.0.1", None);
    let mut refused = None;
    for _ in 0..20 {
        let got = send(anon.get(s.url("/matches"))).await;
        if got.0 == 429 {
            refused = Some(got);
            break;
        }
    }
    assert_quota(refused.expect("refused within 20 requests"), "rate");
    // Another address and a key have their own budgets.
    let (status, _, _) = send(client("127.0.0.2", None).get(s.url("/matches"))).await;
    assert_eq!(status, 200);
    for _ in 0..20 {
        let (status, _, _) = send(client("127.0.0.1", Some(&key)).get(s.url("/healthz"))).await;
        assert_eq!(status, 200);
    }
    // Made-up keys cost a database look-up each: ten a minute per address, then 429.
    let guesser = client("127.0.0.4", Some("pmk_guess"));
    let mut answers = Vec::new();
    for _ in 0..20 {
        answers.push(send(guesser.get(s.url("/matches"))).await);
    }
    let statuses: Vec<u16> = answers.iter().map(|a| a.0).collect();
    assert_eq!(statuses[..10], [401; 10], "{statuses:?}");
    let refused = answers.into_iter().find(|a| a.0 == 429).expect("refused");
    assert_quota(refused, "wrong_keys");
    // A key the cache knows still works from that address: it costs no look-up.
    let (status, _, _) = send(client("127.0.0.4", Some(&key)).get(s.url("/healthz"))).await;
    assert_eq!(status, 200);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn waiting_and_running_matches_are_per_client_and_leave_room_for_others() {
    let s = TestServer::start_with(|c| {
        c.anonymous_quotas.waiting_matches = 2;
        c.anonymous_quotas.running_matches = 1;
    })
    .await;
    let anon = client("127.0.0.1", None);
    let remote = json!({"seats": ["remote", "static", "static", "static"]});
    let (status, _, first_waiting) = send(anon.post(s.url("/matches")).json(&remote)).await;
    assert_eq!(status, 201, "{first_waiting}");
    let (status, _, v) = send(anon.post(s.url("/matches")).json(&remote)).await;
    assert_eq!(status, 201, "{v}");
    assert_quota(
        send(anon.post(s.url("/matches")).json(&remote)).await,
        "waiting_matches",
    );
    // Slow matches: one runs, the next is over the quota; every slot is not taken.
    let slow = json!({"seats": ["static", "static", "static", "static"], "step_ms": 5000});
    let (status, _, _) = send(anon.post(s.url("/matches")).json(&slow)).await;
    assert_eq!(status, 201);
    assert_quota(
        send(anon.post(s.url("/matches")).json(&slow)).await,
        "running_matches",
    );
    let other = client("127.0.0.2", None);
    let (status, _, _) = send(other.post(s.url("/matches")).json(&slow)).await;
    assert_eq!(status, 201, "another client still has its own");
    let mut ws = Client::connect(&s.ws_url()).await;
    assert_eq!(
        ws.join(Some("vs:static")).await["intent"],
        13,
        "players still play"
    );
    // A waiting match that starts is no longer waiting: its maker may make another.
    let room = first_waiting["join"][0]["room"].as_str().unwrap();
    let mut player = Client::connect(&s.ws_url()).await;
    assert_eq!(player.join(Some(room)).await["intent"], 13);
    player.wait_start().await;
    let (status, _, v) = send(anon.post(s.url("/matches")).json(&remote)).await;
    assert_eq!(status, 201, "{v}");
    // A match that ends gives its place back.
    let third = client("127.0.0.3", None);
    let fast = json!({"seats": ["static", "static", "static", "static"]});
    let (_, _, m) = send(third.post(s.url("/matches")).json(&fast)).await;
    // Waited for without a short bound: on a loaded machine the match takes a while, and
    // a give-up that posted anyway failed as if the place were not given back.
    s.finished(m["id"].as_str().unwrap(), 120).await;
    let (status, _, v) = send(third.post(s.url("/matches")).json(&fast)).await;
    assert_eq!(status, 201, "{v}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn act_sessions_are_per_client_and_their_own() {
    let s = TestServer::start_with(|c| c.anonymous_quotas.act_sessions = 3).await;
    let obs = integration::simple_game_seen_by_seat_0(1, 1).remove(0);
    let act = |from: &str, session: &str| {
        client(from, None)
            .post(s.url("/act"))
            .json(&json!({"agent": "simple", "obs": obs, "session": session}))
    };
    for i in 0..3 {
        let (status, _, v) = send(act("127.0.0.1", &format!("s{i}"))).await;
        assert_eq!(status, 200, "{v}");
    }
    // Using a session it has costs nothing; a fourth is over the quota.
    let (status, _, _) = send(act("127.0.0.1", "s0")).await;
    assert_eq!(status, 200);
    assert_quota(send(act("127.0.0.1", "s3")).await, "act_sessions");
    // Another client's "s0" is another session, and it has its own quota.
    let (status, _, _) = send(act("127.0.0.2", "s0")).await;
    assert_eq!(status, 200);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ladder_entrants_are_per_client_and_shown_by_owner_name() {
    let s = TestServer::start_with(|c| {
        c.admin_token = Some(ADMIN.into());
        c.anonymous_quotas.ladder_entrants = 2;
    })
    .await;
    let anon = client("127.0.0.1", None);
    for name in ["e1", "e2"] {
        let (status, _, v) = send(
            anon.post(s.url("/ladder/entrants"))
                .json(&json!({ "name": name })),
        )
        .await;
        assert_eq!(status, 201, "{v}");
    }
    assert_quota(
        send(
            anon.post(s.url("/ladder/entrants"))
                .json(&json!({"name": "e3"})),
        )
        .await,
        "ladder_entrants",
    );
    let key = make_key(&s, "carol").await;
    let (status, _, _) = send(
        client("127.0.0.1", Some(&key))
            .post(s.url("/ladder/entrants"))
            .json(&json!({"name": "e3"})),
    )
    .await;
    assert_eq!(status, 201);
    let (_, _, board) = send(anon.get(s.url("/ladder"))).await;
    let owner_of = |name: &str| {
        board["entrants"]
            .as_array()
            .unwrap()
            .iter()
            .find(|e| e["name"] == name)
            .map(|e| e["owner"].clone())
    };
    assert_eq!(owner_of("e1"), Some(json!("anonymous")));
    assert_eq!(owner_of("e3"), Some(json!("carol")));
    let text = board.to_string();
    assert!(
        !text.contains("127.0.0.1") && !text.contains("ip:"),
        "{text}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sockets_over_the_quota_are_told_why_on_the_socket_and_closed() {
    let s = TestServer::start_with(|c| c.anonymous_quotas.sockets = 2).await;
    let mut first = Client::connect(&s.ws_url()).await;
    let _second = Client::connect(&s.ws_url()).await;
    let mut third = Client::connect(&s.ws_url()).await;
    let told = third.recv_json().await;
    assert_eq!(told["intent"], 11, "{told}");
    assert!(
        told["error"].as_str().unwrap().contains("sockets"),
        "{told}"
    );
    assert!(matches!(third.recv().await, Frame::Closed));
    // A spectator's socket counts too.
    let mut spectator = Client::connect(&format!("{}spectate/nope", s.ws_url())).await;
    let told = spectator.recv_json().await;
    assert_eq!(told["type"], "error", "{told}");
    assert!(
        told["error"].as_str().unwrap().contains("sockets"),
        "{told}"
    );
    // The others are not touched; a closed one gives its place back.
    assert_eq!(first.check().await["intent"], 10);
    drop(first);
    let mut again = None;
    for _ in 0..50 {
        let mut c = Client::connect(&s.ws_url()).await;
        if c.recv_within(Duration::from_millis(100)).await.is_none() {
            again = Some(c);
            break;
        }
    }
    let mut again = again.expect("a place once one closed");
    assert_eq!(again.check().await["intent"], 10);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_match_request_cut_off_halfway_leaves_no_match_waiting_forever() {
    let s = TestServer::start_with(|c| {
        c.join_timeout_s = 1;
        c.anonymous_quotas.waiting_matches = 10_000;
        c.anonymous_quotas.rate = 0;
    })
    .await;
    let body = r#"{"seats": ["remote", "static", "static", "static"]}"#;
    let head = format!(
        "POST /matches HTTP/1.1\r\nHost: {}\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n",
        s.running.addr,
        body.len()
    );
    for _ in 0..500 {
        let mut tcp = tokio::net::TcpStream::connect(s.running.addr)
            .await
            .unwrap();
        tcp.write_all(head.as_bytes()).await.unwrap();
        tcp.write_all(body.as_bytes()).await.unwrap();
        // Reset at once: no FIN and wait, an RST while the handler runs. (Deprecated for
        // a linger that blocks the dropping thread; a zero linger does not.)
        #[allow(deprecated)]
        tcp.set_linger(Some(Duration::ZERO)).unwrap();
        drop(tcp);
    }
    // Every match made is seated or expired after the join timeout; none stays waiting.
    tokio::time::sleep(Duration::from_millis(2500)).await;
    let (_, _, list) = send(client("127.0.0.1", None).get(s.url("/matches?limit=1000"))).await;
    let matches = list["matches"].as_array().unwrap();
    let waiting = matches.iter().filter(|m| m["status"] == "waiting").count();
    assert_eq!(waiting, 0, "of {} matches", matches.len());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn each_client_has_its_own_agent_protocol_agent() {
    let s = TestServer::start_with(|c| c.anonymous_quotas.act_sessions = 1).await;
    let base = s.url("/agents/simple");
    let post = |from: &str, op: &str, body: Value| {
        client(from, None)
            .post(format!("{base}/{op}"))
            .header("content-type", "application/json")
            .body(body.to_string())
    };
    let (status, _, _) = send(post("127.0.0.1", "init_agent", json!({"id": "0"}))).await;
    assert_eq!(status, 200);
    let mut local = agents::registry::create("simple", 0).unwrap();
    let game = integration::simple_game_seen_by_seat_0(5, 120);
    let other = integration::simple_game_seen_by_seat_0(6, 1).remove(0);
    for (step, obs) in game.iter().enumerate() {
        let want = local.act(&rules::Observation::from_json(obs).unwrap()).id();
        let (status, _, v) = send(post("127.0.0.1", "action", json!({ "obs": obs }))).await;
        assert_eq!(
            (status, v["action"].as_u64()),
            (200, Some(want as u64)),
            "step {step}"
        );
        // Another client's calls on the same route never touch this client's agent.
        for (op, body) in [
            ("init_agent", json!({"id": "3"})),
            ("action", json!({ "obs": other })),
            ("episode_end", json!({"reward": "1"})),
            ("shutdown", json!({})),
        ] {
            let (status, _, v) = send(post("127.0.0.2", op, body)).await;
            assert_eq!(status, 200, "{op}: {v}");
        }
    }
    // Each agent a client keeps takes a place in its quota, given back at shutdown.
    let random = |op: &str, body: Value| {
        client("127.0.0.1", None)
            .post(s.url(&format!("/agents/random/{op}")))
            .header("content-type", "application/json")
            .body(body.to_string())
    };
    assert_quota(
        send(random("init_agent", json!({"id": "1"}))).await,
        "act_sessions",
    );
    let (status, _, _) = send(post("127.0.0.1", "shutdown", json!({}))).await;
    assert_eq!(status, 200);
    let (status, _, v) = send(random("init_agent", json!({"id": "1"}))).await;
    assert_eq!(status, 200, "{v}");
}
