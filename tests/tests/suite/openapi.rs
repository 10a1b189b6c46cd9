//! The API description against the running server: `/openapi.json` is the document the
//! router is made from; every documented route answers (not 404-no-route, not 405) with
//! one of its documented statuses, on the main port and, for the agent protocol, at the
//! root of an `--agent-port`; every other method on a documented path is refused 405, so
//! no route hides behind a documented path; real answers and the bodies sent validate
//! against their schemas; the WebSocket messages of a real match validate against
//! `/schemas/ws.json`.

use integration::ws_client::{Client, Frame};
use integration::{reference_observation_strings, TestServer};
use serde_json::{json, Value};
use std::time::Duration;

const TOKEN: &str = "openapi-test-admin";

/// Methods a path may have (HEAD and OPTIONS are axum's and CORS's own answers).
const METHODS: [&str; 5] = ["get", "post", "put", "delete", "patch"];

async fn server() -> TestServer {
    TestServer::start_with(|c| {
        c.admin_token = Some(TOKEN.into());
        c.agent_ports = vec![(0, "simple".into())];
    })
    .await
}

/// A validator of `schema`, its `$ref`s resolved in `doc`'s components.
fn validator(doc: &Value, schema: &Value) -> jsonschema::Validator {
    let root = json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "components": doc["components"],
        "allOf": [schema],
    });
    jsonschema::validator_for(&root).unwrap_or_else(|e| panic!("schema {schema}: {e}"))
}

/// Fails with every error of `v` against `schema`, naming `what`.
fn check(doc: &Value, schema: &Value, v: &Value, what: &str) {
    let errors: Vec<String> = validator(doc, schema)
        .iter_errors(v)
        .map(|e| format!("{e} at {}", e.instance_path))
        .collect();
    assert!(
        errors.is_empty(),
        "{what}: {errors:#?}\nvalue: {}",
        truncate(v)
    );
}

fn truncate(v: &Value) -> String {
    let s = v.to_string();
    s.chars().take(600).collect()
}

/// The documented operation `method path`.
fn operation<'a>(doc: &'a Value, method: &str, path: &str) -> &'a Value {
    let op = &doc["paths"][path][method];
    assert!(op.is_object(), "{method} {path} is not documented");
    op
}

/// The documented JSON schema of `method path`'s answer `status`.
fn response_schema<'a>(doc: &'a Value, method: &str, path: &str, status: u16) -> &'a Value {
    let r = &operation(doc, method, path)["responses"][status.to_string()];
    assert!(
        r.is_object(),
        "{method} {path}: status {status} is not documented"
    );
    let s = &r["content"]["application/json"]["schema"];
    assert!(s.is_object(), "{method} {path} {status}: no JSON schema");
    s
}

/// A request of `method` to `url` with a JSON `body`.
async fn send(method: &str, url: &str, body: Option<&Value>, token: bool) -> reqwest::Response {
    let m = reqwest::Method::from_bytes(method.to_uppercase().as_bytes()).unwrap();
    // Redirects are answers too (`/viewer` → `/viewer/`).
    let client = reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .unwrap();
    let mut r = client.request(m, url);
    if let Some(b) = body {
        r = r.json(b);
    }
    if token {
        r = r.bearer_auth(TOKEN);
    }
    r.send()
        .await
        .unwrap_or_else(|e| panic!("{method} {url}: {e}"))
}

/// Calls documented `method path` (the template, `{param}`s filled in as `at`) with
/// `body`, checks the body against the request schema and the answer against the
/// documented one; the answer.
async fn call(
    s: &TestServer,
    doc: &Value,
    method: &str,
    path: &str,
    at: &str,
    body: Option<Value>,
) -> (u16, Value) {
    let op = operation(doc, method, path);
    if let Some(b) = &body {
        let schema = &op["requestBody"]["content"]["application/json"]["schema"];
        check(doc, schema, b, &format!("{method} {path}'s request body"));
    }
    let r = send(
        method,
        &s.url(at),
        body.as_ref(),
        path.starts_with("/admin"),
    )
    .await;
    let status = r.status().as_u16();
    let text = r.text().await.unwrap();
    let v: Value = serde_json::from_str(&text)
        .unwrap_or_else(|e| panic!("{method} {at} {status}: not JSON ({e}): {text}"));
    check(
        doc,
        response_schema(doc, method, path, status),
        &v,
        &format!("{method} {at} answered {status}"),
    );
    (status, v)
}

/// `path` with its parameters filled in with values that exist, or ones the route
/// answers as unknown.
fn fill(path: &str) -> String {
    path.replace("/agents/{name}", "/agents/simple")
        .replace("{page}", "ladder")
        .replace("{id}", "nosuchmatch")
        .replace("{name}", "nosuchname")
}

/// Whether an answer is the router's own "no such route" or "wrong method".
async fn unrouted(r: reqwest::Response) -> Option<String> {
    let status = r.status().as_u16();
    let text = r.text().await.unwrap_or_default();
    let ours = text.contains("no route for") || text.contains("does not take");
    (status == 405 || (status == 404 && ours)).then(|| format!("{status} {text}"))
}

#[tokio::test]
async fn every_documented_route_answers_and_no_other_method_does() {
    let s = server().await;
    let r = reqwest::get(s.url("/openapi.json")).await.unwrap();
    assert_eq!(r.status(), 200);
    let text = r.text().await.unwrap();
    assert_eq!(text, server::app::openapi_json());
    let doc: Value = serde_json::from_str(&text).unwrap();
    assert!(
        doc["openapi"].as_str().unwrap().starts_with("3.1"),
        "{}",
        doc["openapi"]
    );
    let paths = doc["paths"].as_object().unwrap();
    let agent_port = s.running.agent_addrs[0].1;
    let mut operations = 0;
    for (path, item) in paths {
        for method in METHODS {
            let url = s.url(&fill(path));
            let body = (method != "get").then(|| json!({}));
            let r = send(method, &url, body.as_ref(), false).await;
            let status = r.status().as_u16();
            let Some(op) = item.get(method) else {
                assert_eq!(
                    status, 405,
                    "{method} {path} is not documented but answers {status}"
                );
                continue;
            };
            operations += 1;
            let documented = op["responses"].as_object().unwrap();
            if let Some(why) = unrouted(r).await {
                panic!("documented {method} {path} is not routed: {why}");
            }
            assert!(
                documented.contains_key(&status.to_string()),
                "{method} {path} answered {status}, documented {:?}",
                documented.keys().collect::<Vec<_>>()
            );
            // The agent protocol is also at the root of each --agent-port.
            if let Some(rest) = path.strip_prefix("/agents/{name}") {
                let url = format!("http://{agent_port}{rest}");
                let r = send(method, &url, body.as_ref(), false).await;
                if let Some(why) = unrouted(r).await {
                    panic!("{method} {rest} on the agent port: {why}");
                }
            }
        }
    }
    // The agent port's router is made from the same routes.
    let root = server::http::agent_protocol::root_routes("simple".into()).into_openapi();
    let mut at_root: Vec<String> = root.paths.paths.keys().cloned().collect();
    let mut nested: Vec<String> = paths
        .keys()
        .filter_map(|p| p.strip_prefix("/agents/{name}").map(str::to_string))
        .collect();
    at_root.sort();
    nested.sort();
    assert_eq!(at_root, nested);
    assert_eq!(nested.len(), 5);
    assert!(operations >= 30, "{operations} operations");
    s.running.shutdown();
}

/// Real requests and answers of each kind, checked against the document.
#[tokio::test]
async fn real_bodies_match_their_schemas() {
    let s = server().await;
    let doc: Value = serde_json::from_str(server::app::openapi_json()).unwrap();
    let (_, agents) = call(&s, &doc, "get", "/agents", "/agents", None).await;
    assert!(agents["agents"].as_array().unwrap().len() >= 4);
    call(&s, &doc, "get", "/healthz", "/healthz", None).await;

    let observations = reference_observation_strings();
    let obs = &observations[0];
    let obs_object: Value = serde_json::from_str(obs).unwrap();
    for body in [
        json!({"agent": "simple", "obs": obs_object}),
        json!({"agent": "smart_simple", "obs": obs, "session": "g1", "seed": 3}),
    ] {
        let (status, a) = call(&s, &doc, "post", "/act", "/act", Some(body)).await;
        assert_eq!(status, 200, "{a}");
    }
    let batch = json!({"agent": "simple", "obs": [obs, obs_object], "sessions": ["b1", null]});
    let (status, _) = call(&s, &doc, "post", "/act/batch", "/act/batch", Some(batch)).await;
    assert_eq!(status, 200);
    let (status, e) = call(
        &s,
        &doc,
        "post",
        "/act",
        "/act",
        Some(json!({"agent": "nobody", "obs": obs})),
    )
    .await;
    assert_eq!((status, e["field"].as_str()), (404, Some("agent")));

    // The agent protocol, as the reference's HttpAgent calls it.
    let base = "/agents/{name}";
    for (op, body) in [
        ("/ping", None),
        ("/init_agent", Some(json!({"id": "0", "game_type": "2"}))),
        ("/action", Some(json!({"obs": obs, "action_space": "6"}))),
        ("/episode_end", Some(json!({"reward": "1"}))),
        ("/shutdown", Some(json!({}))),
    ] {
        let method = if body.is_some() { "post" } else { "get" };
        let path = format!("{base}{op}");
        let (status, _) = call(
            &s,
            &doc,
            method,
            &path,
            &format!("/agents/simple{op}"),
            body,
        )
        .await;
        assert_eq!(status, 200, "{path}");
    }

    // A match of hosted agents, then its record, list, replay and states.
    let new = json!({"env": "team", "seats": ["simple", "random", "simple", "random"], "seed": 7});
    let (status, made) = call(&s, &doc, "post", "/matches", "/matches", Some(new)).await;
    assert_eq!(status, 201, "{made}");
    let id = made["id"].as_str().unwrap().to_string();
    let waiting = json!({"seats": ["remote", "simple", "simple", "simple"]});
    let (status, w) = call(&s, &doc, "post", "/matches", "/matches", Some(waiting)).await;
    assert_eq!((status, w["join"].as_array().map(Vec::len)), (201, Some(1)));
    let bad = json!({"seats": ["simple", "nobody", "simple", "simple"]});
    let (status, e) = call(&s, &doc, "post", "/matches", "/matches", Some(bad)).await;
    assert_eq!((status, e["field"].as_str()), (400, Some("seats[1]")));
    let one = format!("/matches/{id}");
    let mut finished = false;
    for _ in 0..600 {
        let (_, m) = call(&s, &doc, "get", "/matches/{id}", &one, None).await;
        if m["status"] == "finished" {
            finished = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert!(finished, "match {id} did not finish");
    call(&s, &doc, "get", "/matches", "/matches?limit=5", None).await;
    let (status, _) = call(
        &s,
        &doc,
        "get",
        "/replays/{id}",
        &format!("/replays/{id}"),
        None,
    )
    .await;
    assert_eq!(status, 200);
    let states = format!("/replays/{id}/states");
    let (status, _) = call(&s, &doc, "get", "/replays/{id}/states", &states, None).await;
    assert_eq!(status, 200);
    let (status, _) = call(&s, &doc, "get", "/matches/{id}", "/matches/nosuch", None).await;
    assert_eq!(status, 404);

    // The ladder.
    let entrant = json!({"name": "openapi-bot"});
    let (status, r) = call(
        &s,
        &doc,
        "post",
        "/ladder/entrants",
        "/ladder/entrants",
        Some(entrant),
    )
    .await;
    assert_eq!(status, 201, "{r}");
    call(&s, &doc, "get", "/ladder", "/ladder", None).await;
    let path = "/ladder/entrants/{name}";
    let (status, _) = call(&s, &doc, "get", path, "/ladder/entrants/openapi-bot", None).await;
    assert_eq!(status, 200);

    // Keys, with the admin token.
    let key = json!({"name": "openapi-key"});
    let (status, _) = call(&s, &doc, "post", "/admin/keys", "/admin/keys", Some(key)).await;
    assert_eq!(status, 201);
    let (_, keys) = call(&s, &doc, "get", "/admin/keys", "/admin/keys", None).await;
    assert_eq!(keys["keys"].as_array().unwrap().len(), 1);
    let path = "/admin/keys/{name}";
    let (status, _) = call(&s, &doc, "delete", path, "/admin/keys/openapi-key", None).await;
    assert_eq!(status, 200);
    let (status, _) = call(
        &s,
        &doc,
        "post",
        "/keys",
        "/keys",
        Some(json!({"name": "k2"})),
    )
    .await;
    assert_eq!(status, 403);
    s.running.shutdown();
}

/// The WebSocket schemas' validators: `$defs/NAME` of `/schemas/ws.json`.
fn ws_validator(schemas: &Value, name: &str) -> jsonschema::Validator {
    let mut root = schemas.clone();
    root.as_object_mut().unwrap().remove("anyOf");
    root["$ref"] = json!(format!("#/$defs/{name}"));
    jsonschema::validator_for(&root).unwrap()
}

/// What the server sent, as JSON: text frames and gzip binary frames alike.
fn frame_json(f: &Frame) -> Option<Value> {
    match f {
        Frame::Text(t) | Frame::Gz(t) => Some(serde_json::from_str(t).expect("JSON frames")),
        Frame::Binary(_) | Frame::Closed => None,
    }
}

/// Sends `v`, kept in `sent`.
async fn say(c: &mut Client, v: Value, sent: &mut Vec<Value>) {
    c.send_json(&v).await;
    sent.push(v);
}

#[tokio::test]
async fn websocket_messages_match_their_schemas() {
    let s = server().await;
    let schemas: Value = reqwest::get(s.url("/schemas/ws.json"))
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(&schemas, server::ws::schema::document());
    let client_schema = ws_validator(&schemas, "ClientMessage");
    let server_schema = ws_validator(&schemas, "ServerMessage");
    let spectator_schema = ws_validator(&schemas, "SpectatorMessage");
    let mut sent = Vec::new();
    let mut received = Vec::new();
    let mut c = Client::connect(&s.ws_url()).await;
    say(&mut c, json!({"intent": 0}), &mut sent).await;
    received.push(c.recv_json().await);
    say(&mut c, json!({"intent": 1}), &mut sent).await;
    received.push(c.recv_json().await);
    // No room: refused, and no client message of the schema either.
    let no_room = json!({"intent": 3});
    assert!(!client_schema.is_valid(&no_room));
    c.send_json(&no_room).await;
    received.push(c.recv_json().await);
    say(&mut c, json!({"intent": 3, "room": "vs:simple"}), &mut sent).await;
    let reg = c.recv_json().await;
    let player = reg["player_id"].as_str().unwrap().to_string();
    received.push(reg);
    let mut match_id = String::new();
    let mut steps = 0;
    loop {
        let f = c.recv().await;
        let v = frame_json(&f).expect("a JSON frame");
        received.push(v.clone());
        match (v["intent"].as_i64(), &v["i"]) {
            (Some(4), _) => match_id = v["match_id"].as_str().unwrap().to_string(),
            (Some(6), _) => break,
            (_, Value::String(turn)) => {
                // Up and down, then a bomb now and then: the match goes on to its end.
                steps += 1;
                let act = [1, 2, 3, 4, 5][steps % 5];
                let m = json!({"intent": 5, "act": act, "turn_id": turn, "match_id": match_id, "player_id": player});
                say(&mut c, m, &mut sent).await;
            }
            _ => {}
        }
    }
    say(
        &mut c,
        json!({"intent": 7, "replay_id": match_id}),
        &mut sent,
    )
    .await;
    received.push(frame_json(&c.recv().await).unwrap());
    say(
        &mut c,
        json!({"intent": 7, "replay_id": "nosuch"}),
        &mut sent,
    )
    .await;
    received.push(frame_json(&c.recv().await).unwrap());
    assert!(steps > 0);
    for v in &sent {
        let errors: Vec<String> = client_schema
            .iter_errors(v)
            .map(|e| e.to_string())
            .collect();
        assert!(errors.is_empty(), "sent {v}: {errors:?}");
    }
    let mut intents = std::collections::BTreeSet::new();
    for v in &received {
        let errors: Vec<String> = server_schema
            .iter_errors(v)
            .map(|e| e.to_string())
            .collect();
        assert!(errors.is_empty(), "received {}: {errors:?}", truncate(v));
        intents.insert(v["intent"].as_i64().or(v[0].as_i64()).unwrap_or(-1));
    }
    // check/ping, fail, reg, start, observations, end, the replay and its absence.
    assert_eq!(
        intents.into_iter().collect::<Vec<_>>(),
        vec![-1, 4, 6, 10, 11, 13]
    );

    // A spectator of the finished match, and of none.
    for id in [match_id.as_str(), "nosuch"] {
        let url = format!("ws://{}/spectate/{id}", s.running.addr);
        let mut spectator = Client::connect(&url).await;
        let v = frame_json(&spectator.recv().await).unwrap();
        let errors: Vec<String> = spectator_schema
            .iter_errors(&v)
            .map(|e| e.to_string())
            .collect();
        assert!(
            errors.is_empty(),
            "spectator got {}: {errors:?}",
            truncate(&v)
        );
        let want = if id == "nosuch" { "error" } else { "end" };
        assert_eq!(v["type"], want);
    }
    s.running.shutdown();
}

/// `docs/openapi.json` is the served document (for generating clients without a server).
#[test]
fn committed_document_is_current() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/openapi.json");
    let mut served = server::app::openapi_json().to_string();
    served.push('\n');
    if std::env::var_os("POMMER_WRITE_SCHEMAS").is_some() {
        std::fs::write(path, &served).unwrap();
        return;
    }
    let committed = std::fs::read_to_string(path).unwrap_or_default();
    assert!(
        committed == served,
        "docs/openapi.json is out of date: run POMMER_WRITE_SCHEMAS=1 cargo test --release --workspace --test suite -- openapi::committed"
    );
}
