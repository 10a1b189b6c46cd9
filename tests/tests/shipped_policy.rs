//! The trained policy shipped in `policies/agent0.onnx`: it loads as the server loads
//! policies, reads the egocentric memory layout and asks for the action filter it was
//! trained behind, and the server run from the repository root (its default `--policies
//! ./policies`) hosts it as `ppo:agent0` (and sampled, `ppo:agent0+sample`).

use integration::{reference_observation_strings, TestServer};
use policy::{content_hash, Policy};
use serde_json::json;
use std::path::PathBuf;

fn policies_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("policies")
}

#[test]
fn the_shipped_policy_loads_with_its_filter_and_value() {
    let path = policies_dir().join("agent0.onnx");
    let policy = Policy::load("ppo:agent0", &path).expect("policies/agent0.onnx loads");
    assert!(
        policy.action_filter(),
        "agent0 was trained behind the filter"
    );
    assert!(policy.has_value());
    assert_eq!(policy.layout(), features::Layout::EgocentricMemory);
    assert_eq!(
        <server::ServerConfig as clap::Parser>::parse_from(["server"]).policies,
        PathBuf::from("./policies"),
        "the server's default policies directory is the repository's"
    );
}

#[tokio::test]
async fn the_server_hosts_the_shipped_policy_as_ppo_agent0() {
    let dir = policies_dir();
    let bytes = std::fs::read(dir.join("agent0.onnx")).unwrap();
    let server = TestServer::start_with(|c| c.policies = dir.clone()).await;
    let agents = server.get_json("/agents").await;
    let agent0 = agents["agents"]
        .as_array()
        .unwrap()
        .iter()
        .find(|a| a["name"] == "ppo:agent0")
        .unwrap_or_else(|| panic!("ppo:agent0 in {agents}"));
    assert_eq!(agent0["version"], content_hash(&bytes).as_str());
    for obs in reference_observation_strings().iter().take(10) {
        for agent in ["ppo:agent0", "ppo:agent0+sample"] {
            // With a session (its memory kept, as a game's seat plays it) and without.
            for session in [Some(format!("{agent}-seat")), None] {
                let r = server
                    .post_json(
                        "/act",
                        &json!({"agent": agent, "obs": obs, "session": session}),
                    )
                    .await;
                assert!(r["action"].as_u64().is_some_and(|a| a < 6), "{r}");
            }
        }
    }
}
