//! New games from the two generators: ours (fast, for training) and the reference's own
//! (`random.seed(N); env.reset()` exactly). `cargo bench --workspace --bench boardgen`.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rand::SeedableRng;
use rules::boardgen::reference::ReferenceGenerator;
use rules::pyrandom::PyRandom;
use rules::{Config, Game};
use std::hint::black_box;

fn bench_env(c: &mut Criterion, name: &str, config: Config) {
    let game = Game::new(config.clone()).expect("a valid config");
    let generator = ReferenceGenerator::new(&config).expect("the reference's config");
    let mut group = c.benchmark_group(name);
    group.throughput(Throughput::Elements(1));

    let mut rng = rules::GameRng::seed_from_u64(1);
    let mut state = game.new_initial_state(1);
    group.bench_function("fast: new game (Game::reset)", |b| {
        b.iter(|| game.reset(black_box(&mut state), &mut rng))
    });
    let mut py = PyRandom::seeded(1);
    group.bench_function("reference: new game, one random stream", |b| {
        b.iter(|| black_box(generator.initial_state_with(&mut py)))
    });
    let mut seed = 0u64;
    group.bench_function(
        "reference: new game from a seed (random.seed included)",
        |b| {
            b.iter(|| {
                seed += 1;
                black_box(generator.initial_state(seed))
            })
        },
    );
    group.bench_function(
        "reference: Game::reference_initial_state (set order included)",
        |b| {
            b.iter(|| {
                seed += 1;
                black_box(game.reference_initial_state(seed))
            })
        },
    );
    group.finish();
}

fn benches(c: &mut Criterion) {
    bench_env(c, "team", Config::team());
    bench_env(c, "1v1", Config::one_vs_one());
}

criterion_group!(benches_group, benches);
criterion_main!(benches_group);
