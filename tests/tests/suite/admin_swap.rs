//! `PUT /admin/policies/<name>`: a new checkpoint is checked, saved and swapped in while
//! clients keep asking the policy; no request fails, answers say which version played, a
//! bad model (not ONNX, or NaN logits) or a wrong token changes nothing, and a restart
//! hosts the last version.

use features::{featurize, NUM_FEATURES};
use integration::onnx::{argmax, margin, Mlp};
use integration::{reference_observation_strings, TestServer};
use policy::content_hash;
use rules::Observation;
use serde_json::{json, Value};
use std::collections::BTreeSet;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

const TOKEN: &str = "s3cret-token";

fn mlp(seed: u64) -> Mlp {
    Mlp::random(NUM_FEATURES, &[64, 32], true, seed)
}

async fn put(url: &str, token: Option<&str>, body: Vec<u8>) -> (u16, Value) {
    let mut r = reqwest::Client::new().put(url).body(body);
    if let Some(t) = token {
        r = r.header("authorization", format!("Bearer {t}"));
    }
    let r = r.send().await.expect("PUT");
    (r.status().as_u16(), r.json().await.expect("a JSON answer"))
}

async fn act(client: &reqwest::Client, url: &str, agent: &str, obs: &str) -> (u16, Value) {
    let r = client
        .post(url)
        .json(&json!({"agent": agent, "obs": obs}))
        .send()
        .await
        .expect("POST /act");
    (r.status().as_u16(), r.json().await.expect("a JSON answer"))
}

fn listed_version(agents: &Value) -> Option<String> {
    agents["agents"]
        .as_array()?
        .iter()
        .find(|a| a["name"] == "ppo:tiny")
        .map(|a| a["version"].as_str().unwrap().to_string())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn checkpoints_swap_in_under_load_without_a_failed_request() {
    let (v1, v2, v3) = (mlp(1), mlp(2), mlp(3));
    let server = TestServer::start_with(|c| {
        c.admin_token = Some(TOKEN.into());
        v1.write(&c.policies.join("tiny.onnx")).unwrap();
    })
    .await;
    let admin = server.url("/admin/policies/tiny");
    let observations = Arc::new(reference_observation_strings());

    // Eight clients ask all the time while the swaps happen.
    let stop = Arc::new(AtomicBool::new(false));
    let mut clients = Vec::new();
    for c in 0..8 {
        let (stop, obs, url) = (stop.clone(), observations.clone(), server.url("/act"));
        clients.push(tokio::spawn(async move {
            let client = reqwest::Client::new();
            let mut seen = Vec::new();
            let mut i = c;
            while !stop.load(Ordering::Relaxed) || seen.len() < 20 {
                let (status, reply) = act(&client, &url, "ppo:tiny", &obs[i % obs.len()]).await;
                assert_eq!(status, 200, "{reply}");
                seen.push(reply["version"].as_str().unwrap().to_string());
                i += 1;
            }
            seen
        }));
    }

    let (status, reply) = put(&admin, Some("wrong"), v2.to_bytes()).await;
    assert_eq!(status, 401, "{reply}");
    let (status, reply) = put(&admin, None, v2.to_bytes()).await;
    assert_eq!(status, 401, "{reply}");
    let (status, reply) = put(&admin, Some(TOKEN), b"not a model".to_vec()).await;
    assert_eq!(status, 422, "{reply}");
    assert!(reply["error"]
        .as_str()
        .unwrap()
        .contains("previous version stays"));
    let (status, reply) = put(
        &server.url("/admin/policies/..evil"),
        Some(TOKEN),
        v2.to_bytes(),
    )
    .await;
    assert_eq!(status, 400, "{reply}");
    let agents: Value = reqwest::get(server.url("/agents"))
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(listed_version(&agents), Some(content_hash(&v1.to_bytes())));

    for (next, prev) in [(&v2, &v1), (&v3, &v2)] {
        tokio::time::sleep(std::time::Duration::from_millis(150)).await;
        let (status, reply) = put(&admin, Some(TOKEN), next.to_bytes()).await;
        assert_eq!(status, 200, "{reply}");
        assert_eq!(reply["agent"], "ppo:tiny");
        assert_eq!(reply["version"], content_hash(&next.to_bytes()));
        assert_eq!(reply["previous"], content_hash(&prev.to_bytes()));
    }
    tokio::time::sleep(std::time::Duration::from_millis(150)).await;
    stop.store(true, Ordering::Relaxed);

    let mut versions = BTreeSet::new();
    for c in clients {
        let seen = c.await.unwrap();
        // Versions only move forward for each client.
        let order: Vec<usize> = seen
            .iter()
            .map(|v| {
                [&v1, &v2, &v3]
                    .iter()
                    .position(|m| content_hash(&m.to_bytes()) == *v)
                    .expect("a version that was hosted")
            })
            .collect();
        assert!(order.windows(2).all(|w| w[0] <= w[1]), "{order:?}");
        versions.extend(seen);
    }
    assert!(versions.contains(&content_hash(&v1.to_bytes())));
    assert!(versions.contains(&content_hash(&v3.to_bytes())));

    // The new version plays: its answers are v3's argmax.
    let client = reqwest::Client::new();
    let mut checked = 0;
    for s in observations.iter() {
        let mut row = vec![0.0; NUM_FEATURES];
        featurize(&Observation::from_json(s).unwrap(), &mut row);
        let want = v3.compute_logits(&row);
        let (status, reply) = act(&client, &server.url("/act"), "ppo:tiny", s).await;
        assert_eq!(status, 200);
        assert_eq!(reply["version"], content_hash(&v3.to_bytes()));
        if margin(&want) > 1e-3 {
            assert_eq!(reply["action"], argmax(&want));
            checked += 1;
        }
    }
    assert!(checked >= 20, "{checked}");

    // Saved where a restart finds it.
    let saved = std::fs::read(server.running.state.config.policies.join("tiny.onnx")).unwrap();
    assert_eq!(saved, v3.to_bytes());
    let restarted = TestServer::start_with(|c| {
        c.policies = server.running.state.config.policies.clone();
    })
    .await;
    let agents: Value = reqwest::get(restarted.url("/agents"))
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(listed_version(&agents), Some(content_hash(&v3.to_bytes())));
}

#[tokio::test]
async fn a_new_name_is_hosted_and_without_a_token_the_admin_routes_are_off() {
    let server = TestServer::start_with(|c| c.admin_token = Some(TOKEN.into())).await;
    let model = mlp(4);
    let (status, reply) = put(
        &server.url("/admin/policies/fresh"),
        Some(TOKEN),
        model.to_bytes(),
    )
    .await;
    assert_eq!(status, 200, "{reply}");
    assert_eq!(reply["previous"], Value::Null);
    let agents: Value = reqwest::get(server.url("/agents"))
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert!(agents["agents"]
        .as_array()
        .unwrap()
        .iter()
        .any(|a| a["name"] == "ppo:fresh" && a["version"] == content_hash(&model.to_bytes())));

    // A pinned version answers while it is hosted, and only then.
    let obs = &reference_observation_strings()[0];
    let pinned = format!("ppo:fresh@{}", content_hash(&model.to_bytes()));
    let client = reqwest::Client::new();
    let (status, reply) = act(&client, &server.url("/act"), &pinned, obs).await;
    assert_eq!(status, 200, "{reply}");
    let (status, _) = put(
        &server.url("/admin/policies/fresh"),
        Some(TOKEN),
        mlp(5).to_bytes(),
    )
    .await;
    assert_eq!(status, 200);
    let (status, reply) = act(&client, &server.url("/act"), &pinned, obs).await;
    assert_eq!(status, 404, "{reply}");
    assert!(
        reply["error"]
            .as_str()
            .unwrap()
            .contains("no longer hosted"),
        "{reply}"
    );

    let closed = TestServer::start().await;
    let (status, reply) = put(
        &closed.url("/admin/policies/fresh"),
        Some(TOKEN),
        model.to_bytes(),
    )
    .await;
    assert_eq!(status, 403, "{reply}");
    assert!(reply["error"].as_str().unwrap().contains("--admin-token"));
}

#[tokio::test]
async fn a_policy_with_nan_logits_is_refused_and_the_previous_version_plays_on() {
    let v1 = mlp(6);
    let server = TestServer::start_with(|c| {
        c.admin_token = Some(TOKEN.into());
        v1.write(&c.policies.join("tiny.onnx")).unwrap();
    })
    .await;
    let nan = mlp(7).with_nan_weights();
    let (status, reply) = put(
        &server.url("/admin/policies/tiny"),
        Some(TOKEN),
        nan.to_bytes(),
    )
    .await;
    assert_eq!(status, 422, "{reply}");
    let error = reply["error"].as_str().unwrap();
    assert!(
        error.contains("logits not finite") && error.contains("previous version stays"),
        "{error}"
    );

    // v1 is still listed, saved and playing: its greedy actions, its version.
    let v1_version = content_hash(&v1.to_bytes());
    let agents = server.get_json("/agents").await;
    assert_eq!(listed_version(&agents), Some(v1_version.clone()));
    let saved = std::fs::read(server.running.state.config.policies.join("tiny.onnx")).unwrap();
    assert_eq!(saved, v1.to_bytes());
    let client = reqwest::Client::new();
    let mut checked = 0;
    for s in reference_observation_strings().iter().take(40) {
        let mut row = vec![0.0; NUM_FEATURES];
        featurize(&Observation::from_json(s).unwrap(), &mut row);
        let want = v1.compute_logits(&row);
        let (status, reply) = act(&client, &server.url("/act"), "ppo:tiny", s).await;
        assert_eq!(status, 200, "{reply}");
        assert_eq!(reply["version"], v1_version.as_str());
        if margin(&want) > 1e-3 {
            assert_eq!(reply["action"], argmax(&want));
            checked += 1;
        }
    }
    assert!(checked >= 20, "{checked}");
}
