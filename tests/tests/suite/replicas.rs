//! Replicas: several server processes on one PostgreSQL database, each test with two or
//! three in-process servers on one scratch database. What they share, proven here:
//!
//! - the truth: a match made on one replica is listed, shown and replayed by the other
//!   with the same JSON; a ladder entrant registered on one is on the other's
//!   leaderboard, its name taken there too, and its token joins its ladder room there;
//! - API keys: a key made on one replica is accepted by the other at once, and one
//!   revoked before the other ever saw it is refused there;
//! - per-key quotas of what lasts (waiting matches, ladder entrants): the limit holds
//!   across replicas, and a place given back on one (a waiting match that expires) is
//!   taken on the other;
//! - the ladder: both replicas start matches, every rating chain stays unbroken with
//!   each game counted once, and no entrant ever plays two matches at once;
//! - policies: a model uploaded to one replica is served by the other within seconds,
//!   at the same version, and so is the next one;
//! - `/act` sessions live on the replica that opened them: the same session on another
//!   replica is a 409 naming both, never a fresh agent in its place;
//! - a replica that stops frees what it held (session claims, quota places, its
//!   waiting matches) for the others at once.
//!
//! Request rates, sockets and `/act` sessions are per replica by design: they are held
//! by one process, and a load balancer routes a session's requests to one replica.

use features::{featurize, NUM_FEATURES};
use integration::onnx::{argmax, margin, Mlp};
use integration::{reference_observation_strings, ws_client, Backend, TestServer};
use rules::Observation;
use serde_json::{json, Value};
use server::db::Location;
use server::metrics::label;
use server::ServerConfig;
use std::collections::HashMap;
use std::time::{Duration, Instant};

const ADMIN: &str = "replicas-admin";

/// A fresh scratch database in the test cluster, for the replicas of one test.
async fn database() -> Location {
    Backend::Postgres.fresh(std::path::Path::new(".")).await
}

/// A replica on the database `at`, with the test defaults changed by `edit`.
async fn replica(at: &Location, edit: impl FnOnce(&mut ServerConfig)) -> TestServer {
    TestServer::start_with(|c| {
        c.database = Some(at.clone());
        edit(c);
    })
    .await
}

/// Its replica name.
fn name(s: &TestServer) -> String {
    s.running.state.db.replica().to_string()
}

/// A request's status and JSON body.
async fn send(req: reqwest::RequestBuilder) -> (u16, Value) {
    let r = req.send().await.expect("request");
    let status = r.status().as_u16();
    let text = r.text().await.expect("body");
    let v = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{status} {text:?}: {e}"));
    (status, v)
}

/// An HTTP client sending `Authorization: Bearer KEY` (anonymous without one).
fn client(key: Option<&str>) -> reqwest::Client {
    let mut headers = reqwest::header::HeaderMap::new();
    if let Some(k) = key {
        headers.insert("authorization", format!("Bearer {k}").parse().unwrap());
    }
    reqwest::Client::builder()
        .default_headers(headers)
        .build()
        .unwrap()
}

async fn get(s: &TestServer, path: &str) -> (u16, Value) {
    send(client(None).get(s.url(path))).await
}

/// Makes API key `key_name` on `s` with the admin token.
async fn make_key(s: &TestServer, key_name: &str) -> String {
    let (status, v) = send(
        client(Some(ADMIN))
            .post(s.url("/admin/keys"))
            .json(&json!({ "name": key_name })),
    )
    .await;
    assert_eq!(status, 201, "{v}");
    v["key"].as_str().unwrap().to_string()
}

/// `POST /act` of `agent` on one observation, with `session` if given.
async fn act(
    s: &TestServer,
    key: Option<&str>,
    agent: &str,
    session: Option<&str>,
) -> (u16, Value) {
    let obs = &reference_observation_strings()[0];
    let mut body = json!({"agent": agent, "obs": obs});
    if let Some(id) = session {
        body["session"] = json!(id);
    }
    send(client(key).post(s.url("/act")).json(&body)).await
}

/// `POST /matches` of `seats` with `key`.
async fn make_match(s: &TestServer, key: Option<&str>, seats: [&str; 4]) -> (u16, Value) {
    send(
        client(key)
            .post(s.url("/matches"))
            .json(&json!({ "seats": seats })),
    )
    .await
}

/// Polls `f` every 50 ms until it gives `Some` (at most `secs`); what it gave.
async fn until<T>(secs: u64, what: &str, mut f: impl AsyncFnMut() -> Option<T>) -> T {
    let end = Instant::now() + Duration::from_secs(secs);
    loop {
        if let Some(v) = f().await {
            return v;
        }
        assert!(Instant::now() < end, "not within {secs} s: {what}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

fn assert_quota((status, v): (u16, Value), quota: &str) {
    assert_eq!(status, 429, "{v}");
    assert_eq!(v["quota"], quota, "{v}");
    assert!(v["error"].as_str().unwrap().contains(quota), "{v}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_match_and_a_ladder_entrant_made_on_one_replica_are_the_others_truth_too() {
    let at = database().await;
    let a = replica(&at, |_| {}).await;
    let b = replica(&at, |_| {}).await;
    assert_ne!(name(&a), name(&b));

    let (status, m) = make_match(&a, None, ["static"; 4]).await;
    assert_eq!(status, 201, "{m}");
    let id = m["id"].as_str().unwrap().to_string();
    // Listed by the other at once, while it runs.
    let (status, listed) = get(&b, "/matches").await;
    assert_eq!(status, 200, "{listed}");
    assert!(
        listed["matches"]
            .as_array()
            .unwrap()
            .iter()
            .any(|m| m["id"] == id),
        "{listed:#}"
    );
    let path = format!("/matches/{id}");
    let finished = until(20, "the match finishes", async || {
        let (_, m) = get(&a, &path).await;
        (m["status"] == "finished").then_some(m)
    })
    .await;
    let (status, on_b) = get(&b, &path).await;
    assert_eq!(status, 200, "{on_b}");
    assert_eq!(on_b, finished);
    assert_eq!(
        on_b["seats"],
        json!(["static", "static", "static", "static"])
    );
    assert_eq!(on_b["owner"], "anonymous");
    assert!(on_b["steps"].as_u64().unwrap() > 0, "{on_b}");
    let replay = format!("/replays/{id}");
    let (status, replay_a) = get(&a, &replay).await;
    assert_eq!(status, 200, "{replay_a}");
    let (status, replay_b) = get(&b, &replay).await;
    assert_eq!(status, 200, "{replay_b}");
    assert_eq!(replay_a, replay_b);
    assert_eq!(replay_b["agents"].as_array().unwrap().len(), 4);
    let (_, list_a) = get(&a, "/matches?limit=10").await;
    let (_, list_b) = get(&b, "/matches?limit=10").await;
    assert_eq!(list_a, list_b);

    // A ladder entrant registered on one replica.
    let (status, r) = send(
        client(None)
            .post(a.url("/ladder/entrants"))
            .json(&json!({"name": "carol"})),
    )
    .await;
    assert_eq!(status, 201, "{r}");
    let (status, board) = get(&b, "/ladder").await;
    assert_eq!(status, 200, "{board}");
    let carol = board["entrants"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["name"] == "carol")
        .unwrap_or_else(|| panic!("no carol on the other replica: {board:#}"));
    assert_eq!(carol["kind"], "remote");
    assert_eq!(carol["owner"], "anonymous");
    let (status, e) = get(&b, "/ladder/entrants/carol").await;
    assert_eq!(status, 200, "{e}");
    assert_eq!(
        (e["games"].as_u64(), e["history"].clone()),
        (Some(0), json!([]))
    );
    assert_eq!(e["rating"], carol["rating"]);
    // Its name is taken on the other replica too.
    let (status, e) = send(
        client(None)
            .post(b.url("/ladder/entrants"))
            .json(&json!({"name": "carol"})),
    )
    .await;
    assert_eq!((status, e["field"].as_str()), (409, Some("name")), "{e}");
    // Its token joins its ladder room on the other replica: both seats wait there.
    let room = r["room"].as_str().unwrap();
    let mut seats = Vec::new();
    for _ in 0..2 {
        let mut c = ws_client::Client::connect(&b.ws_url()).await;
        let reply = c.join(Some(room)).await;
        assert_eq!(
            reply["intent"], 13,
            "joining {room} on the other replica: {reply}"
        );
        seats.push(c);
    }
    let (_, e) = get(&b, "/ladder/entrants/carol").await;
    assert_eq!(e["connected"], true, "{e}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_key_made_on_one_replica_is_accepted_by_the_other_and_a_revoked_one_refused() {
    let at = database().await;
    let edit = |c: &mut ServerConfig| {
        c.admin_token = Some(ADMIN.into());
        c.anonymous = server::config::Anonymous::Deny;
    };
    let a = replica(&at, edit).await;
    let b = replica(&at, edit).await;
    // Without a key, the other replica refuses to play.
    let (status, v) = act(&b, None, "simple", None).await;
    assert_eq!(status, 401, "{v}");
    let key = make_key(&a, "alice").await;
    let (status, v) = act(&b, Some(&key), "simple", None).await;
    assert_eq!(status, 200, "a key made on the other replica: {v}");
    assert!(v["action"].as_u64().unwrap() < 6, "{v}");
    let (status, m) = make_match(&b, Some(&key), ["static"; 4]).await;
    assert_eq!(status, 201, "{m}");
    assert_eq!(m["owner"], "alice", "{m}");
    // A key revoked on one replica before the other saw it is refused there.
    let gone = make_key(&a, "bob").await;
    let (status, v) = send(client(Some(ADMIN)).delete(a.url("/admin/keys/bob"))).await;
    assert_eq!(status, 200, "{v}");
    let (status, v) = act(&b, Some(&gone), "simple", None).await;
    assert_eq!(status, 401, "a revoked key on the other replica: {v}");
    assert!(v["error"].as_str().unwrap().contains("revoked"), "{v}");
    // The keys the other replica lists are the same.
    let (_, listed_a) = send(client(Some(ADMIN)).get(a.url("/admin/keys"))).await;
    let (_, listed_b) = send(client(Some(ADMIN)).get(b.url("/admin/keys"))).await;
    assert_eq!(listed_a, listed_b);
    assert_eq!(listed_b["keys"].as_array().unwrap().len(), 2, "{listed_b}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn per_key_quotas_hold_across_replicas_and_places_given_back_are_taken_there() {
    let at = database().await;
    let limits = |c: &mut ServerConfig| {
        c.admin_token = Some(ADMIN.into());
        c.key_quotas.waiting_matches = 1;
        c.key_quotas.ladder_entrants = 1;
    };
    // A's waiting matches expire after a second; b's wait.
    let a = replica(&at, |c| {
        limits(c);
        c.join_timeout_s = 1;
    })
    .await;
    let b = replica(&at, limits).await;
    let key = make_key(&a, "k").await;
    let waiting = ["remote", "static", "static", "static"];
    let (status, m) = make_match(&a, Some(&key), waiting).await;
    assert_eq!(status, 201, "{m}");
    assert_eq!(m["status"], "waiting", "{m}");
    assert_quota(make_match(&b, Some(&key), waiting).await, "waiting_matches");
    // Another client is not counted with it.
    let (status, other) = make_match(&b, None, waiting).await;
    assert_eq!(status, 201, "{other}");
    // Once a's match expires, its place is taken on b.
    let t = Instant::now();
    let on_b = until(
        10,
        "b takes the place a's expired match gave back",
        async || {
            let (status, m) = make_match(&b, Some(&key), waiting).await;
            match status {
                201 => Some(m),
                429 => None,
                _ => panic!("{status} {m}"),
            }
        },
    )
    .await;
    eprintln!(
        "the place came back on the other replica in {:.1} s",
        t.elapsed().as_secs_f64()
    );
    let (_, first) = get(&b, &format!("/matches/{}", m["id"].as_str().unwrap())).await;
    assert_eq!(first["status"], "expired", "{first}");
    assert_eq!(on_b["status"], "waiting", "{on_b}");
    // Now b holds it: a refuses.
    assert_quota(make_match(&a, Some(&key), waiting).await, "waiting_matches");

    // Ladder entrants, counted in the database.
    let register = |s: &TestServer, entrant: &str| {
        client(Some(&key))
            .post(s.url("/ladder/entrants"))
            .json(&json!({ "name": entrant }))
    };
    let (status, r) = send(register(&a, "first")).await;
    assert_eq!(status, 201, "{r}");
    assert_quota(send(register(&b, "second")).await, "ladder_entrants");
    let (status, _) = get(&b, "/ladder/entrants/second").await;
    assert_eq!(status, 404);
}

/// The ladder matches of `matches` (a `GET /matches` answer) per entrant, as
/// (started, finished) times: a running match ends at `i64::MAX`.
fn ladder_spans(matches: &Value) -> HashMap<String, Vec<(i64, i64, String)>> {
    let mut spans: HashMap<String, Vec<(i64, i64, String)>> = HashMap::new();
    for m in matches["matches"].as_array().unwrap() {
        if m["source"] != "ladder"
            || !["running", "finished"].contains(&m["status"].as_str().unwrap())
        {
            continue;
        }
        let start = m["started_at_ms"].as_i64().expect("a started ladder match");
        let end = m["finished_at_ms"].as_i64().unwrap_or(i64::MAX);
        let seats = m["seats"].as_array().unwrap();
        // Seats 0 and 2 are one entrant, 1 and 3 the other.
        assert_eq!(seats[0], seats[2], "{m}");
        assert_eq!(seats[1], seats[3], "{m}");
        assert_ne!(seats[0], seats[1], "{m}");
        for side in &seats[..2] {
            let id = m["id"].as_str().unwrap().to_string();
            spans
                .entry(side.as_str().unwrap().to_string())
                .or_default()
                .push((start, end, id));
        }
    }
    spans
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_ladder_runs_on_both_replicas_with_every_rating_chain_unbroken_and_no_entrant_twice() {
    // Seven hosted entrants (the engine's five and the two shipped policies), so that
    // three matches can run at once: concurrency 2 on each replica makes both play and
    // compete for every entrant a match frees.
    const AGENTS: [&str; 7] = [
        "static",
        "random",
        "simple",
        "smart_simple",
        "smart_simple_nobomb",
        "ppo:agent0",
        "ppo:ppo18",
    ];
    const MATCHES: u64 = 60;
    let at = database().await;
    let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../policies");
    let ladder = |c: &mut ServerConfig| {
        c.policies = shipped.clone();
        c.ladder_concurrency = 2;
        c.ladder_agents = AGENTS.map(String::from).to_vec();
    };
    let a = replica(&at, ladder).await;
    let b = replica(&at, ladder).await;
    let t = Instant::now();
    let mut on_a = false;
    let board = until(60, "the ladder's matches", async || {
        // Asks each replica in turn.
        on_a = !on_a;
        let (status, l) = get(if on_a { &a } else { &b }, "/ladder").await;
        assert_eq!(status, 200, "{l}");
        (l["matches"].as_u64().unwrap() >= MATCHES).then_some(l)
    })
    .await;
    eprintln!(
        "{} ladder matches on two replicas in {:.1} s",
        board["matches"],
        t.elapsed().as_secs_f64()
    );
    let ladder_label = label("source", "ladder");
    let started = |s: &TestServer| {
        s.running
            .state
            .metrics
            .counter("matches_started_total", &ladder_label)
    };
    let (on_a, on_b) = (started(&a), started(&b));
    eprintln!("ladder matches started: {on_a} on a, {on_b} on b");
    assert!(on_a > 0 && on_b > 0, "a {on_a}, b {on_b}");
    // Every rating chain unbroken and every game counted once, while both run.
    let checked = a.check_ladder().await;
    assert_eq!(checked.entrants, AGENTS.len());
    assert!(checked.matches >= MATCHES, "{checked:?}");
    // No entrant was in two matches at once, on either replica.
    let (status, listed) = get(&b, "/matches?limit=1000").await;
    assert_eq!(status, 200);
    let spans = ladder_spans(&listed);
    let mut seen = 0;
    for (entrant, mut mine) in spans {
        let agent = entrant.split('@').next().unwrap();
        assert!(AGENTS.contains(&agent), "{entrant}");
        mine.sort();
        for w in mine.windows(2) {
            assert!(
                w[1].0 >= w[0].1,
                "{entrant} played {} and {} at once: {w:?}",
                w[0].2,
                w[1].2
            );
        }
        seen += mine.len();
    }
    assert!(seen as u64 >= 2 * MATCHES, "{seen} entrant-matches");
    // An entrant's history is the same on both: the other replica, asked later, shows
    // what the first showed, with at most the matches recorded since in front (newest
    // first; the ladder goes on playing meanwhile).
    let (_, board_a) = get(&a, "/ladder/entrants/static?limit=1000").await;
    let (_, board_b) = get(&b, "/ladder/entrants/static?limit=1000").await;
    let (seen_a, seen_b) = (
        board_a["history"].as_array().unwrap(),
        board_b["history"].as_array().unwrap(),
    );
    assert!(!seen_a.is_empty() && seen_b.len() >= seen_a.len());
    assert_eq!(&seen_b[seen_b.len() - seen_a.len()..], &seen_a[..]);
}

fn mlp(seed: u64) -> Mlp {
    Mlp::random(NUM_FEATURES, &[64, 32], true, seed)
}

/// The version `s` lists for agent `ppo:x`, if it hosts one.
async fn listed_version(s: &TestServer) -> Option<String> {
    let (_, agents) = get(s, "/agents").await;
    agents["agents"]
        .as_array()?
        .iter()
        .find(|a| a["name"] == "ppo:x")
        .map(|a| a["version"].as_str().unwrap().to_string())
}

/// The first reference observation on which `m`'s best action is clear, with that action.
fn clear_choice(m: &Mlp) -> (String, u64) {
    reference_observation_strings()
        .into_iter()
        .find_map(|s| {
            let mut row = vec![0.0; NUM_FEATURES];
            featurize(&Observation::from_json(&s).unwrap(), &mut row);
            let logits = m.compute_logits(&row);
            (margin(&logits) > 1e-3).then(|| (s, argmax(&logits) as u64))
        })
        .expect("an observation with a clear best action")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_policy_uploaded_to_one_replica_is_served_by_the_other_at_the_same_version() {
    let at = database().await;
    let a = replica(&at, |c| c.admin_token = Some(ADMIN.into())).await;
    let b = replica(&at, |_| {}).await;
    assert_eq!(listed_version(&b).await, None);
    for seed in [1, 2] {
        let model = mlp(seed);
        let (status, v) = send(
            client(Some(ADMIN))
                .put(a.url("/admin/policies/x"))
                .body(model.to_bytes()),
        )
        .await;
        assert_eq!(status, 200, "{v}");
        let version = v["version"].as_str().unwrap().to_string();
        assert_eq!(version, policy::content_hash(&model.to_bytes()));
        let t = Instant::now();
        until(5, "the other replica hosts the upload", async || {
            (listed_version(&b).await.as_deref() == Some(version.as_str())).then_some(())
        })
        .await;
        eprintln!(
            "version {version} served by the other replica after {:.2} s",
            t.elapsed().as_secs_f64()
        );
        // It plays there: the model's own best action, at that version.
        let (obs, want) = clear_choice(&model);
        let (status, r) = send(
            client(None)
                .post(b.url("/act"))
                .json(&json!({"agent": "ppo:x", "obs": obs})),
        )
        .await;
        assert_eq!(status, 200, "{r}");
        assert_eq!(r["version"], version, "{r}");
        assert_eq!(r["action"], want, "{r}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_act_session_lives_on_the_replica_that_opened_it() {
    let at = database().await;
    let a = replica(&at, |_| {}).await;
    let b = replica(&at, |_| {}).await;
    let (status, v) = act(&a, None, "simple", Some("s1")).await;
    assert_eq!(status, 200, "{v}");
    // The same client's session on the other replica: refused, naming both replicas.
    let (status, e) = act(&b, None, "simple", Some("s1")).await;
    assert_eq!(status, 409, "{e}");
    assert_eq!(e["field"], "session", "{e}");
    let why = e["error"].as_str().unwrap();
    assert!(why.contains("'s1'"), "{why}");
    assert!(why.contains(&name(&a)) && why.contains(&name(&b)), "{why}");
    // Another session is the other replica's own; the first goes on where it was.
    let (status, v) = act(&b, None, "simple", Some("s2")).await;
    assert_eq!(status, 200, "{v}");
    for _ in 0..3 {
        let (status, v) = act(&a, None, "simple", Some("s1")).await;
        assert_eq!(status, 200, "{v}");
    }
    let (status, e) = act(&a, None, "simple", Some("s2")).await;
    assert_eq!(status, 409, "{e}");
    // Without a session, any replica answers.
    let (status, v) = act(&b, None, "simple", None).await;
    assert_eq!(status, 200, "{v}");
    // A heartbeat later (which keeps the live sessions' claims), still held.
    tokio::time::sleep(Duration::from_millis(server::db::HEARTBEAT_MS + 500)).await;
    let (status, e) = act(&b, None, "simple", Some("s1")).await;
    assert_eq!(status, 409, "{e}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sessions_opened_while_heartbeats_run_keep_their_claims() {
    let at = database().await;
    let many = |c: &mut ServerConfig| c.anonymous_quotas.act_sessions = 100_000;
    let a = replica(&at, many).await;
    let b = replica(&at, many).await;
    // Sessions opened on a without a pause, across more than one of its heartbeats
    // (each drops the claims of sessions it does not hold).
    let a = std::sync::Arc::new(a);
    let end = Instant::now() + Duration::from_millis(server::db::HEARTBEAT_MS + 700);
    let openers = (0..4).map(|t| {
        let a = a.clone();
        tokio::spawn(async move {
            let mut opened = Vec::new();
            while Instant::now() < end {
                let id = format!("t{t}-{}", opened.len());
                let (status, v) = act(&a, None, "simple", Some(&id)).await;
                assert_eq!(status, 200, "{v}");
                opened.push(id);
            }
            opened
        })
    });
    let mut opened = Vec::new();
    for o in openers {
        opened.extend(o.await.unwrap());
    }
    eprintln!("{} sessions opened on a", opened.len());
    let mut taken = Vec::new();
    for id in &opened {
        let (status, v) = act(&b, None, "simple", Some(id)).await;
        match status {
            409 => {}
            200 => taken.push(id.clone()),
            _ => panic!("{status} {v}"),
        }
    }
    assert!(
        taken.is_empty(),
        "{} of {} sessions alive on a were taken by b: {taken:?}",
        taken.len(),
        opened.len()
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replica_that_stops_frees_its_sessions_places_and_matches_at_once() {
    let at = database().await;
    let edit = |c: &mut ServerConfig| {
        c.admin_token = Some(ADMIN.into());
        c.key_quotas.waiting_matches = 1;
    };
    let a = replica(&at, edit).await;
    let c = replica(&at, edit).await;
    let key = make_key(&a, "k").await;
    let waiting = ["remote", "static", "static", "static"];
    let (status, m) = make_match(&c, Some(&key), waiting).await;
    assert_eq!(status, 201, "{m}");
    let (status, v) = act(&c, None, "simple", Some("s7")).await;
    assert_eq!(status, 200, "{v}");
    // While c runs, what it holds is refused on a.
    assert_quota(make_match(&a, Some(&key), waiting).await, "waiting_matches");
    let (status, e) = act(&a, None, "simple", Some("s7")).await;
    assert_eq!(status, 409, "{e}");
    let TestServer { running, dir } = c;
    let drained = running.drain(Duration::from_secs(1)).await;
    eprintln!("c drained in {:.2} s", drained.took.as_secs_f64());
    drop(dir);
    // At once: no waiting for c's heartbeat to go stale.
    let (status, v) = act(&a, None, "simple", Some("s7")).await;
    assert_eq!(status, 200, "the session c held: {v}");
    let (status, v) = make_match(&a, Some(&key), waiting).await;
    assert_eq!(status, 201, "the quota place c held: {v}");
    // C's waiting match is marked expired by a's next heartbeat.
    let path = format!("/matches/{}", m["id"].as_str().unwrap());
    until(
        server::db::HEARTBEAT_MS / 1000 + 3,
        "c's waiting match expired",
        async || {
            let (_, m) = get(&a, &path).await;
            (m["status"] == "expired").then_some(())
        },
    )
    .await;
}
