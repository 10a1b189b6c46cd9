//! The SimpleAgent port against the reference's recorded decisions, and in engine games.
//!
//! Every SimpleAgent seat of every recorded game is driven with the observations it saw (the
//! recorded ones where the game was recorded with observations, otherwise the engine's,
//! rebuilt by replaying the recorded actions), its `PyRandom` re-seeded with the recorded
//! seed before each act, and must return the recorded action every time.

#[path = "../../rules/tests/common/mod.rs"]
mod common;

use agents::conform::{replay_simple_agents, AgentTally};
use agents::simple::SimpleAgent;
use agents::{Agent, FastRng};
use rules::conform::read_traces;
use rules::{Action, Config, Game, MAX_AGENTS};

/// SimpleAgent decisions in the games recorded with observations (the README's count).
const DECISIONS_WITH_RECORDED_OBS: usize = 34_250;
/// SimpleAgent decisions in all recorded games (counted from the fixtures: alive SimpleAgent
/// seats over all steps).
const DECISIONS_IN_ALL: usize = 124_319;

#[test]
fn reproduces_every_recorded_simple_agent_action() {
    let files = common::conformance_files();
    assert_eq!(files.len(), 10, "fixture files");
    let total = std::thread::scope(|scope| {
        let handles: Vec<_> = files
            .iter()
            .map(|file| {
                scope.spawn(move || {
                    let mut count = AgentTally::default();
                    for trace in read_traces(file).expect("trace file reads") {
                        count.add(
                            replay_simple_agents(&trace)
                                .unwrap_or_else(|e| panic!("{}: {e}", file.display())),
                        );
                    }
                    count
                })
            })
            .collect();
        let mut total = AgentTally::default();
        for h in handles {
            total.add(h.join().expect("checker thread"));
        }
        total
    });
    println!(
        "{}/{} SimpleAgent actions match ({}/{} with recorded observations, the rest with \
         observations rebuilt by the engine)",
        total.matched, total.decisions, total.matched_with_recorded_obs, total.with_recorded_obs
    );
    for m in total.mismatches.iter().take(20) {
        eprintln!("{m}");
    }
    assert!(
        total.mismatches.is_empty(),
        "{} of {} SimpleAgent actions differ; first: {}",
        total.mismatches.len(),
        total.decisions,
        total.mismatches[0]
    );
    assert_eq!(total.with_recorded_obs, DECISIONS_WITH_RECORDED_OBS);
    assert_eq!(total.decisions, DECISIONS_IN_ALL);
}

/// Plays whole games of four SimpleAgents through the engine; returns the steps played.
fn play(config: Config, games: u64) -> u64 {
    let game = Game::new(config).unwrap();
    let n = game.num_agents();
    let mut agents: Vec<SimpleAgent<FastRng>> = (0..n as u64)
        .map(|s| SimpleAgent::from_seed(1000 + s))
        .collect();
    let mut steps = 0;
    for seed in 0..games {
        let mut state = game.new_initial_state(seed);
        for a in &mut agents {
            a.reset();
        }
        loop {
            let mut actions = [Action::Stop; MAX_AGENTS];
            for (seat, agent) in agents.iter_mut().enumerate() {
                if state.agents[seat].alive {
                    actions[seat] = agent.act(&state.observation(seat));
                }
            }
            steps += 1;
            if state.step(&actions).done {
                break;
            }
        }
    }
    steps
}

#[test]
fn plays_whole_team_games() {
    assert!(play(Config::team(), 20) > 0);
}

#[test]
fn plays_whole_ffa_and_one_vs_one_games() {
    assert!(play(Config::ffa(), 10) > 0);
    assert!(play(Config::one_vs_one(), 10) > 0);
}
