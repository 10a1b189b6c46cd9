//! The SimpleAgent port against the reference's recorded decisions and games, and in engine
//! games.
//!
//! Every SimpleAgent seat of every recorded game is driven with the observations it saw (the
//! recorded ones where the game was recorded with observations, otherwise the engine's,
//! rebuilt by replaying the recorded actions), its `PyRandom` re-seeded with the recorded
//! seed before each act, and must return the recorded action every time. Then the recorded
//! games are played again with our SimpleAgents' own choices driving the engine, and each
//! must end when, how and in the state the reference's game ended.

#[path = "../../rules/tests/common/mod.rs"]
mod common;

use agents::conform::{replay_simple_agents, AgentTally};
use agents::pyrandom::PyRandom;
use agents::simple::SimpleAgent;
use agents::{Agent, FastRng};
use rules::conform::{first_difference, read_traces, Trace};
use rules::{Action, Config, Game, State, MAX_AGENTS};

/// SimpleAgent decisions in the games recorded with observations (the README's count).
const DECISIONS_WITH_RECORDED_OBS: usize = 65_110;
/// SimpleAgent decisions in all recorded games (counted from the fixtures: alive SimpleAgent
/// seats over all steps).
const DECISIONS_IN_ALL: usize = 155_179;

#[test]
fn reproduces_every_recorded_simple_agent_action() {
    let files = common::conformance_files();
    assert_eq!(files.len(), 13, "fixture files");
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

/// Recorded games with at least one SimpleAgent seat: all games of the ten fixture files
/// whose agents include `simple` (30 + 20 + 30 + 40 + 40 + 40 + 60 + 20, and the radio
/// files radio_simple and radio_mixed, 20 each).
const GAMES_WITH_SIMPLE_SEATS: usize = 320;

/// Plays a recorded game again with the engine and our SimpleAgents choosing for the
/// simple seats (on the engine's observations, `PyRandom` re-seeded with the recorded seed
/// before each act), the other seats sending their recorded actions; returns `None` for a
/// game without simple seats, else the first way the game differs from the recording: its
/// length, its rewards and info at the end, or its final state.
fn play_recorded_game(trace: &Trace) -> Option<Result<(), String>> {
    let simple: Vec<usize> = (0..trace.agents.len())
        .filter(|&s| trace.agents[s] == "simple")
        .collect();
    if simple.is_empty() {
        return None;
    }
    let rules = trace.rules().unwrap();
    let mut state = State::from_json_value(trace.initial_state.clone(), rules).unwrap();
    let mut agents: Vec<SimpleAgent<PyRandom>> = simple
        .iter()
        .map(|_| SimpleAgent::new(PyRandom::seeded(0)))
        .collect();
    let game = &trace.id;
    for (i, step) in trace.steps.iter().enumerate() {
        let mut actions = trace.actions(i).unwrap();
        for (agent, &seat) in agents.iter_mut().zip(&simple) {
            actions[seat] = Action::Stop;
            if state.agents[seat].alive {
                agent
                    .rng_mut()
                    .seed(step.rng_seeds[seat].expect("a recorded seed"));
                actions[seat] = agent.act(&state.observation(seat));
            }
        }
        state.send(&trace.messages(i).expect("recorded messages"));
        let outcome = state.step(&actions);
        if outcome.done != step.done {
            let ends = if outcome.done { "ends" } else { "goes on" };
            return Some(Err(format!("game {game} {ends} after step {}", i + 1)));
        }
        if outcome.done {
            let ours = (
                outcome
                    .rewards()
                    .iter()
                    .map(|&r| r as i64)
                    .collect::<Vec<_>>(),
                outcome.info.result as u64,
                outcome.info.winners.to_vec(),
            );
            let recorded = (
                step.rewards.clone(),
                step.info["result"].as_u64().unwrap(),
                step.info["winners"]
                    .as_array()
                    .map(|w| w.iter().map(|s| s.as_u64().unwrap() as u8).collect())
                    .unwrap_or_default(),
            );
            if ours != recorded {
                return Some(Err(format!(
                    "game {game} ends with (rewards, result, winners) {ours:?}, recorded {recorded:?}"
                )));
            }
        }
    }
    let last = &trace.steps.last().expect("a recorded step").state;
    Some(
        match first_difference(last, &state.to_json_value(), "state") {
            None => Ok(()),
            Some((field, expected, actual)) => Err(format!(
                "game {game}: final {field} is {actual}, recorded {expected}"
            )),
        },
    )
}

#[test]
fn our_simple_agents_play_the_recorded_games_to_their_recorded_ends() {
    let files = common::conformance_files();
    let results: Vec<Result<(), String>> = std::thread::scope(|scope| {
        let handles: Vec<_> = files
            .iter()
            .map(|file| {
                scope.spawn(move || {
                    read_traces(file)
                        .expect("trace file reads")
                        .iter()
                        .filter_map(play_recorded_game)
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("player thread"))
            .collect()
    });
    assert_eq!(results.len(), GAMES_WITH_SIMPLE_SEATS);
    let differ: Vec<&String> = results.iter().filter_map(|r| r.as_ref().err()).collect();
    assert!(
        differ.is_empty(),
        "{} games differ: {differ:#?}",
        differ.len()
    );
}

/// How engine games of SimpleAgents went: steps played in all, and games won by each seat
/// (by seat 0's team, in team games), and ties.
#[derive(Debug, PartialEq, Eq)]
struct Games {
    steps: u64,
    wins: [u32; MAX_AGENTS],
    ties: u32,
}

/// Plays games `0..games` of `config` through the engine, every seat a SimpleAgent on the
/// fast generator (seeded 1000 + seat, kept across games).
fn play(config: Config, games: u64) -> Games {
    let game = Game::new(config).unwrap();
    let n = game.num_agents();
    let mut agents: Vec<SimpleAgent<FastRng>> = (0..n as u64)
        .map(|s| SimpleAgent::from_seed(1000 + s))
        .collect();
    let mut played = Games {
        steps: 0,
        wins: [0; MAX_AGENTS],
        ties: 0,
    };
    for seed in 0..games {
        let mut state = game.new_initial_state(seed);
        for a in &mut agents {
            a.reset();
        }
        let outcome = loop {
            let mut actions = [Action::Stop; MAX_AGENTS];
            for (seat, agent) in agents.iter_mut().enumerate() {
                if state.agents[seat].alive {
                    actions[seat] = agent.act(&state.observation(seat));
                }
            }
            played.steps += 1;
            let outcome = state.step(&actions);
            if outcome.done {
                break outcome;
            }
        };
        match outcome.info.winners.first() {
            Some(&w) => played.wins[w as usize] += 1,
            None => played.ties += 1,
        }
    }
    played
}

// What these engine games give, recorded from this engine (no reference plays them: the
// fast generator is ours). A change to the rules, the boards or SimpleAgent changes them;
// if the change is meant, the failure message shows the new values to record here.

#[test]
fn plays_whole_team_games() {
    assert_eq!(
        play(Config::team(), 20),
        Games {
            steps: 5351,
            wins: [10, 9, 0, 0],
            ties: 1
        }
    );
}

#[test]
fn plays_whole_ffa_and_one_vs_one_games() {
    assert_eq!(
        play(Config::ffa(), 10),
        Games {
            steps: 4933,
            wins: [2, 1, 1, 1],
            ties: 5
        }
    );
    assert_eq!(
        play(Config::one_vs_one(), 10),
        Games {
            steps: 2371,
            wins: [3, 6, 0, 0],
            ties: 1
        }
    );
}
