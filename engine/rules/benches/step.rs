//! Engine speed: stepping random-action games, building observations, making new games.
//! `cargo bench --workspace --bench step -- --noplot`; `pommer bench` measures the same
//! loops.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use rand::{Rng, SeedableRng};
use rules::{Action, Config, Game, Observation, State, ALL_ACTIONS, MAX_AGENTS};
use std::hint::black_box;

/// Random joint actions drawn ahead of time, so the loops time the engine, not the RNG.
fn action_tape(len: usize) -> Vec<[Action; MAX_AGENTS]> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    (0..len)
        .map(|_| std::array::from_fn(|_| ALL_ACTIONS[rng.random_range(0..6)]))
        .collect()
}

fn bench_env(c: &mut Criterion, name: &str, config: Config) {
    let game = Game::new(config).unwrap();
    let tape = action_tape(1 << 16);
    let mut group = c.benchmark_group(name);
    group.throughput(Throughput::Elements(1));

    let play = |observe: bool| {
        let game = &game;
        let tape = &tape;
        move |b: &mut criterion::Bencher| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
            let mut state = game.new_initial_state_with(&mut rng);
            let mut obs: Vec<Observation> = (0..game.num_agents())
                .map(|_| Observation::empty(11))
                .collect();
            let mut i = 0;
            b.iter(|| {
                let outcome = state.step(&tape[i & (tape.len() - 1)]);
                i += 1;
                if observe {
                    state.observe_all(&mut obs);
                }
                if outcome.done {
                    game.reset(&mut state, &mut rng);
                }
                black_box(&obs);
            })
        }
    };
    group.bench_function("step (random actions, new games included)", play(false));
    group.bench_function("step + all observations", play(true));

    // A mid-game state to observe and serialize.
    let mut state = game.new_initial_state(3);
    for a in tape.iter().take(12) {
        if state.step(a).done {
            break;
        }
    }
    group.bench_function("clone a mid-game state", |b| {
        b.iter(|| black_box(state.clone()))
    });
    let mut scratch = state.clone();
    group.bench_function("clone_from a mid-game state into another", |b| {
        b.iter(|| black_box(&mut scratch).clone_from(black_box(&state)))
    });
    let mut obs = Observation::empty(11);
    group.bench_function("observe one seat", |b| {
        b.iter(|| state.observe_into(black_box(0), &mut obs))
    });
    state.observe_into(0, &mut obs);
    group.bench_function("dense arrays of one observation", |b| {
        b.iter(|| black_box(obs.to_dense()))
    });
    group.bench_function("one observation as reference JSON", |b| {
        b.iter(|| black_box(obs.to_json()))
    });
    let json = obs.to_json();
    group.bench_function("parse one reference JSON observation", |b| {
        b.iter(|| black_box(Observation::from_json(&json).unwrap()))
    });
    // As serde writes it (no spaces), as `/act` clients built on serde send it.
    let compact = serde_json::from_str::<serde_json::Value>(&json)
        .unwrap()
        .to_string();
    group.bench_function("parse one compact JSON observation", |b| {
        b.iter(|| black_box(Observation::from_json(&compact).unwrap()))
    });
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    group.bench_function("new game", |b| {
        b.iter_batched_ref(
            || state.clone(),
            |s: &mut State| game.reset(s, &mut rng),
            BatchSize::SmallInput,
        )
    });
    group.finish();
}

fn benches(c: &mut Criterion) {
    bench_env(c, "team", Config::team());
    bench_env(c, "ffa", Config::ffa());
}

criterion_group! {
    name = engine_benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3));
    targets = benches
}
criterion_main!(engine_benches);
