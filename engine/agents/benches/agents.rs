//! Agent speed: one `act()` per agent kind on observations of real Team games, the action
//! filter on the same observations, and whole
//! games of four SimpleAgents, per game and in steps per second.
//! `cargo bench --workspace --bench agents -- --noplot`.

use agents::{registry, Agent};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rules::{Action, Config, Game, Observation, MAX_AGENTS};
use std::hint::black_box;

/// Observations of seat 0 from games of four SimpleAgents.
fn observations(game: &Game, count: usize) -> Vec<Observation> {
    let mut out = Vec::new();
    let mut agents: Vec<Box<dyn Agent>> = (0..4)
        .map(|s| registry::create("simple", s).unwrap())
        .collect();
    let mut seed = 0;
    while out.len() < count {
        let mut state = game.new_initial_state(seed);
        seed += 1;
        loop {
            let mut actions = [Action::Stop; MAX_AGENTS];
            for (seat, agent) in agents.iter_mut().enumerate() {
                if state.agents[seat].alive {
                    let obs = state.observation(seat);
                    actions[seat] = agent.act(&obs);
                    if seat == 0 {
                        out.push(obs);
                    }
                }
            }
            if state.step(&actions).done {
                break;
            }
        }
    }
    out.truncate(count);
    out
}

fn benches(c: &mut Criterion) {
    let game = Game::new(Config::team()).unwrap();
    let obs = observations(&game, 4096);
    let mut group = c.benchmark_group("act (Team observations)");
    group.throughput(Throughput::Elements(1));
    for (name, _) in registry::AGENTS {
        let mut agent = registry::create(name, 1).unwrap();
        let mut i = 0;
        group.bench_function(name, |b| {
            b.iter(|| {
                i = (i + 1) % obs.len();
                black_box(agent.act(&obs[i]))
            })
        });
    }
    // What a policy behind SmartSimple's filter pays per decision, before scoring.
    let mut i = 0;
    group.bench_function("action filter (block_suicidal)", |b| {
        b.iter(|| {
            i = (i + 1) % obs.len();
            let mut logits = [0.0f32; 6];
            black_box(agents::safety::block_suicidal(&obs[i], &mut logits))
        })
    });
    group.finish();

    let mut group = c.benchmark_group("games");
    group.sample_size(10);
    for (env, config) in [("team", Config::team()), ("ffa", Config::ffa())] {
        let game = Game::new(config).unwrap();
        let mut seed = 0;
        group.bench_function(format!("{env}: 4 simple, one game"), |b| {
            b.iter(|| {
                let mut agents: Vec<Box<dyn Agent>> = (0..4)
                    .map(|s| registry::create("simple", seed * 4 + s).unwrap())
                    .collect();
                seed += 1;
                black_box(
                    agents::battle::play_game(&game, &mut agents, seed, None)
                        .0
                        .steps,
                )
            })
        });
    }
    group.finish();

    // The same games in steps per second: a fixed set of games per iteration, their steps
    // (the same every time: the games are seeded) as the throughput.
    let mut group = c.benchmark_group("game steps");
    group.sample_size(10);
    for (env, config) in [("team", Config::team()), ("ffa", Config::ffa())] {
        let game = Game::new(config).unwrap();
        let play = |seeds: std::ops::Range<u64>| -> u64 {
            seeds
                .map(|seed| {
                    let mut agents: Vec<Box<dyn Agent>> = (0..4)
                        .map(|s| registry::create("simple", seed * 4 + s).unwrap())
                        .collect();
                    agents::battle::play_game(&game, &mut agents, seed, None)
                        .0
                        .steps as u64
                })
                .sum()
        };
        const GAMES: u64 = 20;
        group.throughput(Throughput::Elements(play(0..GAMES)));
        group.bench_function(format!("{env}: 4 simple, {GAMES} games"), |b| {
            b.iter(|| black_box(play(0..GAMES)))
        });
    }
    group.finish();
}

criterion_group! {
    name = agent_benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3));
    targets = benches
}
criterion_main!(agent_benches);
