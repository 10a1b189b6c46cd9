//! The trainer and the server choose the same action for the same observation, memory,
//! policy file and seed. One seeded policy file (the trainer's exporter, the
//! `egocentric_memory` layout, the action filter on) is played along seeded Team games by
//! the trainer's rollout seat (`trainer::rollout::NetSeat`: its sparse MLP inference, the
//! engine's observation) and by the real server's `POST /act` in a session (tract, the
//! observation as the reference's JSON), sampled and greedy: every action must be equal.
//! The session keeps the seat, so its memory and its sampler follow the game as the
//! trainer's seat does; the request's seed seeds the sampler when the session opens.

use agents::Agent;
use features::Layout;
use integration::onnx::Mlp;
use integration::TestServer;
use policy::{content_hash, Pick};
use rules::{Action, Config, Game};
use serde_json::{json, Value};
use std::collections::BTreeSet;
use trainer::rollout::{NetSeat, PolicyNet};

const NAME: &str = "parity";
const GAMES: u64 = 3;
/// Steps compared per game at most (a game runs to 800): enough for the memory to matter.
const MAX_STEPS: usize = 250;
const PICKS: [Pick; 2] = [Pick::Sample, Pick::Greedy];

/// Random weights of order one over every input, the memory's included.
fn policy_file() -> Mlp {
    let mut mlp = Mlp::random(Layout::EgocentricMemory.row_len(), &[32], true, 17);
    mlp.layout = Layout::EgocentricMemory;
    mlp.action_filter = true;
    mlp
}

/// What the server's `/act` answers for seat 0's observation `obs_json` in `session`.
async fn server_action(
    client: &reqwest::Client,
    url: &str,
    obs_json: &str,
    session: &str,
    pick: Pick,
    seed: u64,
) -> Value {
    // The sampled requests send the observation as a JSON string (as the reference's
    // HttpAgent does), the greedy ones as an object.
    let obs = match pick {
        Pick::Sample => json!(obs_json),
        Pick::Greedy => serde_json::from_str(obs_json).expect("observation JSON"),
    };
    let body = json!({
        "agent": format!("ppo:{NAME}"),
        "obs": obs,
        "session": session,
        "sample": pick == Pick::Sample,
        "seed": seed,
    });
    let r = client
        .post(url)
        .json(&body)
        .send()
        .await
        .expect("POST /act");
    assert_eq!(r.status(), 200);
    r.json().await.expect("a JSON answer")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_trainer_and_the_server_choose_the_same_actions() {
    let mlp = policy_file();
    let server = TestServer::start_with(|c| {
        mlp.write(&c.policies.join(format!("{NAME}.onnx"))).unwrap();
    })
    .await;
    let path = server
        .running
        .state
        .config
        .policies
        .join(format!("{NAME}.onnx"));
    let version = content_hash(&std::fs::read(&path).unwrap());
    let net = PolicyNet::load(&path).unwrap();
    assert_eq!(net.meta.layout, Layout::EgocentricMemory);
    assert!(net.meta.action_filter);
    let client = reqwest::Client::new();
    let url = server.url("/act");
    let game = Game::new(Config::team()).unwrap();

    let mut compared = 0;
    let mut filtered_steps = 0;
    let mut memory_mattered = 0;
    let mut sampled = BTreeSet::new();
    for g in 0..GAMES {
        let seed = 1000 + g;
        let mut state = game.new_initial_state(seed);
        let mut others: Vec<Box<dyn Agent>> = ["simple", "smart_simple", "simple"]
            .iter()
            .zip(1..)
            .map(|(name, seat)| agents::registry::create(name, seed * 4 + seat).unwrap())
            .collect();
        let mut seats = PICKS.map(|pick| NetSeat::new(&net, pick, seed));
        let sessions = PICKS.map(|pick| format!("game{g}-{pick:?}"));
        for step in 0..MAX_STEPS {
            if !state.agents[0].alive {
                break;
            }
            let obs = state.observation(0);
            let obs_json = obs.to_json();
            let mut chosen = [Action::Stop; 2];
            for (k, pick) in PICKS.into_iter().enumerate() {
                let trainer = seats[k].decide(&net, &obs).unwrap();
                let reply = server_action(&client, &url, &obs_json, &sessions[k], pick, seed).await;
                assert_eq!(reply["version"], version.as_str(), "{reply}");
                assert_eq!(
                    reply["action"].as_u64(),
                    Some(trainer.action.id() as u64),
                    "game {g}, step {step}, {pick:?}: the trainer chose {:?} from logits {:?}, \
                     the server answered {reply}",
                    trainer.action,
                    trainer.logits
                );
                chosen[k] = trainer.action;
                filtered_steps += (trainer.blocked != 0) as usize;
                compared += 1;
            }
            sampled.insert(chosen[0]);
            // A seat without the game's memory would have chosen otherwise: the sessions
            // kept what the trainer's seats remember.
            let forgetful = NetSeat::new(&net, Pick::Greedy, 0)
                .decide(&net, &obs)
                .unwrap();
            memory_mattered += (forgetful.action != chosen[1]) as usize;

            // Seat 0 plays the sampled action, as in a training game.
            let mut actions = [chosen[0], Action::Stop, Action::Stop, Action::Stop];
            for (seat, agent) in others.iter_mut().enumerate().map(|(i, a)| (i + 1, a)) {
                if state.agents[seat].alive {
                    actions[seat] = agent.act(&state.observation(seat));
                }
            }
            if state.step(&actions).done {
                break;
            }
        }
    }
    assert!(compared >= 200, "{compared} decisions compared");
    assert!(sampled.len() >= 4, "sampled actions vary: {sampled:?}");
    assert!(filtered_steps > 0, "the action filter blocked something");
    assert!(memory_mattered > 0, "the memory changed a greedy choice");
}
