//! The policies shipped in `policies/`: `agent0.onnx`, `hunter.onnx` and
//! `hunter_bombers.onnx` (trained) and
//! `ppo18.onnx` (their PPO-18 opponent). Each loads as the server loads policies, at the version the server gives it,
//! with the layout and action filter its metadata names; its greedy actions on the
//! reference's observations are the pinned ones, by the crate's `PolicyAgent`, by a batch
//! inference filtered and argmaxed here, and by the server run from the repository root
//! (its default `--policies ./policies`), which hosts them as `ppo:agent0`, `ppo:hunter`,
//! `ppo:hunter_bombers` and `ppo:ppo18` (and sampled, `+sample`).

use agents::Agent;
use features::Layout;
use integration::{reference_observation_strings, TestServer};
use policy::{content_hash, Pick, Policy, PolicyAgent};
use rules::Observation;
use serde_json::json;
use std::path::PathBuf;
use std::sync::Arc;

/// A shipped policy and what it must be.
struct Shipped {
    /// `policies/<file>.onnx`, hosted as `ppo:<file>`.
    file: &'static str,
    /// The file's 64-bit FNV-1a, the version the server gives it: `python3 tools/fnv1a.py
    /// policies/*.onnx` prints it. A new file changes it (and, likely, `greedy`).
    version: &'static str,
    layout: Layout,
    action_filter: bool,
    /// Its greedy action, as a digit, on each observation of `reference_observation_strings`
    /// (62: every seat of the 18 reference states, dead seats too), each seen first (no
    /// memory of earlier steps). Recorded from this test's batch inference; for a new file,
    /// record the `left` string the failure shows once the other checks pass.
    greedy: &'static str,
}

const SHIPPED: [Shipped; 4] = [
    Shipped {
        file: "agent0",
        version: "19e965bb6fef7189",
        layout: Layout::EgocentricMemory,
        action_filter: true,
        greedy: "41521212132351522312342413523151415241325224114212525322535342",
    },
    Shipped {
        file: "hunter",
        version: "285120bf4dbe292e",
        layout: Layout::EgocentricMemory,
        action_filter: true,
        greedy: "41321234132351324335352513523124413241325224114212524343541343",
    },
    Shipped {
        file: "hunter_bombers",
        version: "59223457567616b5",
        layout: Layout::EgocentricMemoryBombers,
        action_filter: true,
        greedy: "45522234132351324332342413523144453241323224144212525342331343",
    },
    Shipped {
        file: "ppo18",
        version: "84f27f341dbf7199",
        layout: Layout::Egocentric,
        action_filter: false,
        greedy: "44345434101054524335320413223154443224323224244222025342040342",
    },
];

fn policies_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("policies")
}

fn reference_observations() -> Vec<Observation> {
    reference_observation_strings()
        .iter()
        .map(|s| Observation::from_json(s).expect("a reference observation"))
        .collect()
}

/// The greedy actions of `policy` on `observations`, each seen first, computed apart from
/// the crate's seats: every row in one batch inference, the file's filter applied to the
/// logits, the first largest logit taken.
fn batch_greedy(policy: &Policy, observations: &[Observation]) -> String {
    let len = policy.layout().row_len();
    let mut rows = vec![0.0; len * observations.len()];
    for (obs, row) in observations.iter().zip(rows.chunks_mut(len)) {
        policy.layout().featurize(obs, row);
    }
    let logits = policy.logits(&rows).expect("inference");
    observations
        .iter()
        .zip(logits)
        .map(|(obs, mut l)| {
            if policy.action_filter() {
                agents::safety::block_suicidal(obs, &mut l);
            }
            let best = (0..l.len()).fold(0, |b, a| if l[a] > l[b] { a } else { b });
            char::from(b'0' + best as u8)
        })
        .collect()
}

#[test]
fn the_shipped_policies_load_at_their_versions_and_play_their_greedy_actions() {
    let observations = reference_observations();
    assert_eq!(observations.len(), 62);
    for shipped in &SHIPPED {
        let path = policies_dir().join(format!("{}.onnx", shipped.file));
        let bytes = std::fs::read(&path).unwrap();
        let name = format!("ppo:{}", shipped.file);
        let policy = Arc::new(Policy::load(&name, &path).expect("a shipped policy loads"));
        assert_eq!(content_hash(&bytes), shipped.version, "{name}");
        assert_eq!(policy.version(), shipped.version, "{name}");
        assert_eq!(policy.layout(), shipped.layout, "{name}");
        assert_eq!(policy.action_filter(), shipped.action_filter, "{name}");
        assert!(policy.has_value(), "{name}: trained with a value head");

        assert_eq!(
            batch_greedy(&policy, &observations),
            shipped.greedy,
            "{name}"
        );
        let by_agent: String = observations
            .iter()
            .map(|obs| {
                let mut agent = PolicyAgent::new(policy.clone(), Pick::Greedy, 0);
                char::from(b'0' + agent.act(obs).id())
            })
            .collect();
        assert_eq!(by_agent, shipped.greedy, "{name}: PolicyAgent");
    }
    assert_eq!(
        <server::ServerConfig as clap::Parser>::parse_from(["server"]).policies,
        PathBuf::from("./policies"),
        "the server's default policies directory is the repository's"
    );
}

/// The action the server's `/act` answers for `agent` on `obs` (in `session`, if given).
async fn act(server: &TestServer, agent: &str, obs: &str, session: Option<&str>) -> u8 {
    let r = server
        .post_json(
            "/act",
            &json!({"agent": agent, "obs": obs, "session": session}),
        )
        .await;
    match r["action"].as_u64() {
        Some(a) if a < 6 => a as u8,
        _ => panic!("{agent}: {r}"),
    }
}

#[tokio::test]
async fn the_server_hosts_the_shipped_policies() {
    let dir = policies_dir();
    let server = TestServer::start_with(|c| c.policies = dir.clone()).await;
    let agents = server.get_json("/agents").await;
    let observations = reference_observation_strings();
    for shipped in &SHIPPED {
        let name = format!("ppo:{}", shipped.file);
        let hosted = agents["agents"]
            .as_array()
            .unwrap()
            .iter()
            .find(|a| a["name"] == name.as_str())
            .unwrap_or_else(|| panic!("{name} in {agents}"));
        assert_eq!(hosted["version"], shipped.version);
        let policy =
            Arc::new(Policy::load(&name, &dir.join(format!("{}.onnx", shipped.file))).unwrap());
        // A session keeps the seat's memory, as a game's seat plays: the actions of one
        // PolicyAgent fed the same observations in turn.
        let mut seat = PolicyAgent::new(policy, Pick::Greedy, 0);
        let session = format!("{name}-seat");
        for (i, obs) in observations.iter().take(10).enumerate() {
            let fresh = act(&server, &name, obs, None).await;
            let want = shipped.greedy.as_bytes()[i] - b'0';
            assert_eq!(fresh, want, "{name} on observation {i}");
            let kept = act(&server, &name, obs, Some(&session)).await;
            let parsed = Observation::from_json(obs).unwrap();
            assert_eq!(
                kept,
                seat.act(&parsed).id(),
                "{name} in a session, observation {i}"
            );
            let sampled = format!("{name}+sample");
            let sampled_session = format!("{sampled}-seat");
            for session in [Some(sampled_session.as_str()), None] {
                assert!(act(&server, &sampled, obs, session).await < 6);
            }
        }
    }
}
