//! The SimpleAgent port against the reference's recorded decisions, and in engine games.
//!
//! Every SimpleAgent seat of every recorded game is driven with the observations it saw (the
//! recorded ones where the game was recorded with observations, otherwise the engine's,
//! rebuilt by replaying the recorded actions), its `PyRandom` re-seeded with the recorded
//! seed before each act, and must return the recorded action every time.

use engine::agents::pyrandom::PyRandom;
use engine::agents::simple::SimpleAgent;
use engine::agents::{Agent, FastRng};
use engine::conform::{read_traces, Trace};
use engine::{Action, Config, Game, Observation, State, MAX_AGENTS};
use std::path::{Path, PathBuf};

/// SimpleAgent decisions in the games recorded with observations (the README's count).
const DECISIONS_WITH_RECORDED_OBS: usize = 34_250;
/// SimpleAgent decisions in all recorded games (counted from the fixtures: alive SimpleAgent
/// seats over all steps).
const DECISIONS_IN_ALL: usize = 124_319;

fn fixtures() -> Vec<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/conformance");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("fixtures directory")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.to_string_lossy().ends_with(".jsonl.gz"))
        .collect();
    files.sort();
    files
}

#[derive(Default)]
struct Count {
    decisions: usize,
    matched: usize,
    with_recorded_obs: usize,
    matched_with_recorded_obs: usize,
    mismatches: Vec<String>,
}

impl Count {
    fn add(&mut self, o: Count) {
        self.decisions += o.decisions;
        self.matched += o.matched;
        self.with_recorded_obs += o.with_recorded_obs;
        self.matched_with_recorded_obs += o.matched_with_recorded_obs;
        self.mismatches.extend(o.mismatches);
    }
}

/// Checks that a recorded observation and the engine's agree on everything SimpleAgent reads.
fn assert_same_view(recorded: &Observation, rebuilt: &Observation, at: &str) {
    assert_eq!(recorded.board, rebuilt.board, "{at}: board");
    assert_eq!(recorded.position, rebuilt.position, "{at}: position");
    assert_eq!(recorded.ammo, rebuilt.ammo, "{at}: ammo");
    assert_eq!(
        recorded.blast_strength, rebuilt.blast_strength,
        "{at}: blast_strength"
    );
    assert_eq!(recorded.enemies, rebuilt.enemies, "{at}: enemies");
    assert_eq!(recorded.alive, rebuilt.alive, "{at}: alive");
    assert_eq!(
        recorded.to_dense().bomb_blast_strength,
        rebuilt.to_dense().bomb_blast_strength,
        "{at}: bomb_blast_strength"
    );
}

/// Drives every SimpleAgent seat of one recorded game.
fn check_game(file: &Path, trace: &Trace) -> Count {
    let name = file.file_name().unwrap().to_string_lossy();
    let mut count = Count::default();
    let rules = trace.rules().expect("rules");
    let mut state = State::from_json_value(trace.initial_state.clone(), rules)
        .unwrap_or_else(|e| panic!("{name} {}: initial_state: {e}", trace.id));
    let seats: Vec<usize> = (0..trace.agents.len())
        .filter(|&s| trace.agents[s] == "simple")
        .collect();
    let mut agents: Vec<SimpleAgent<PyRandom>> = seats
        .iter()
        .map(|_| SimpleAgent::new(PyRandom::seeded(0)))
        .collect();
    let recorded = trace.initial_obs.is_some();

    for (i, step) in trace.steps.iter().enumerate() {
        let seen = if i == 0 {
            trace.initial_obs.as_ref()
        } else {
            trace.steps[i - 1].obs.as_ref()
        };
        for (agent, &seat) in agents.iter_mut().zip(&seats) {
            let expected = step.actions[seat];
            let at = format!(
                "{name} game {} step index {i} (step_count {}) seat {seat}",
                trace.id, state.step_count
            );
            if !state.agents[seat].alive {
                assert_eq!(expected, 0, "{at}: a dead seat sent {expected}");
                continue;
            }
            let rebuilt = state.observation(seat);
            let obs = match seen {
                Some(all) => {
                    let obs = Observation::from_json_value(&all[seat])
                        .unwrap_or_else(|e| panic!("{at}: recorded observation: {e}"));
                    assert_same_view(&obs, &rebuilt, &at);
                    obs
                }
                None => {
                    assert!(!recorded, "{at}: observations missing mid-game");
                    rebuilt
                }
            };
            let seed = step.rng_seeds[seat].unwrap_or_else(|| panic!("{at}: no rng seed"));
            agent.rng_mut().seed(seed);
            let actual = agent.act(&obs).id();
            count.decisions += 1;
            if recorded {
                count.with_recorded_obs += 1;
            }
            if actual == expected {
                count.matched += 1;
                if recorded {
                    count.matched_with_recorded_obs += 1;
                }
            } else {
                count.mismatches.push(format!(
                    "{at}: expected {} ({expected}), got {} ({actual})",
                    Action::from_id(expected).map_or("?", Action::name),
                    Action::from_id(actual).map_or("?", Action::name),
                ));
            }
        }
        let actions = trace.actions(i).expect("recorded actions");
        state.step(&actions);
    }
    count
}

#[test]
fn reproduces_every_recorded_simple_agent_action() {
    let files = fixtures();
    assert_eq!(files.len(), 10, "fixture files");
    let total = std::thread::scope(|scope| {
        let handles: Vec<_> = files
            .iter()
            .map(|file| {
                scope.spawn(move || {
                    let mut count = Count::default();
                    for trace in read_traces(file).expect("trace file reads") {
                        count.add(check_game(file, &trace));
                    }
                    count
                })
            })
            .collect();
        let mut total = Count::default();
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

#[test]
#[ignore]
fn tmp_throughput() {
    let t = std::time::Instant::now();
    let steps = play(Config::team(), 300);
    let el = t.elapsed().as_secs_f64();
    println!(
        "team: {steps} steps in {el:.3}s = {:.0} steps/s",
        steps as f64 / el
    );
    let t = std::time::Instant::now();
    let steps = play(Config::ffa(), 300);
    let el = t.elapsed().as_secs_f64();
    println!(
        "ffa: {steps} steps in {el:.3}s = {:.0} steps/s",
        steps as f64 / el
    );
}

#[test]
#[ignore]
fn tmp_breakdown() {
    use std::time::Instant;
    for config in [Config::team(), Config::ffa()] {
        let game = Game::new(config).unwrap();
        let mut agents: Vec<SimpleAgent<FastRng>> =
            (0..4u64).map(|s| SimpleAgent::from_seed(s)).collect();
        let mut obs: Vec<Observation> = (0..4).map(|_| Observation::empty(11)).collect();
        let (mut t_obs, mut t_act, mut t_step) = (0.0, 0.0, 0.0);
        let mut steps = 0u64;
        let mut acts = 0u64;
        for seed in 0..300 {
            let mut state = game.new_initial_state(seed);
            for a in &mut agents {
                a.reset();
            }
            loop {
                let t = Instant::now();
                state.observe_all(&mut obs);
                t_obs += t.elapsed().as_secs_f64();
                let t = Instant::now();
                let mut actions = [Action::Stop; MAX_AGENTS];
                for seat in 0..4 {
                    if state.agents[seat].alive {
                        actions[seat] = agents[seat].act(&obs[seat]);
                        acts += 1;
                    }
                }
                t_act += t.elapsed().as_secs_f64();
                let t = Instant::now();
                let done = state.step(&actions).done;
                t_step += t.elapsed().as_secs_f64();
                steps += 1;
                if done {
                    break;
                }
            }
        }
        println!("{steps} steps, {acts} acts: obs {:.0} ns/step, act {:.0} ns/act, step {:.0} ns/step; total {:.0} steps/s",
            t_obs / steps as f64 * 1e9, t_act / acts as f64 * 1e9, t_step / steps as f64 * 1e9, steps as f64 / (t_obs + t_act + t_step));
    }
}
