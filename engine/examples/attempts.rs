use engine::{Action, Observation, ALL_ACTIONS, MAX_AGENTS};
use rand::{Rng, SeedableRng};
fn main() {
    let game = engine::Game::new(engine::Config::team()).unwrap();
    let mut rng = engine::GameRng::seed_from_u64(1);
    let mut state = game.new_initial_state(0);
    let mut obs: Vec<Observation> = (0..4).map(|_| Observation::empty(11)).collect();
    let with_obs = std::env::args().nth(1).is_some();
    let n = 5_000_000u32;
    let t = std::time::Instant::now();
    for _ in 0..n {
        let bits: u32 = rng.random();
        let mut actions = [Action::Stop; MAX_AGENTS];
        for (seat, a) in actions.iter_mut().enumerate() {
            *a = ALL_ACTIONS[((bits >> (8 * seat)) & 0xff) as usize % 6];
        }
        let o = state.step(&actions);
        if with_obs {
            state.observe_all(&mut obs);
        }
        if o.done {
            game.reset(&mut state, &mut rng);
        }
    }
    std::hint::black_box(&obs);
    println!("{:?}/step", t.elapsed() / n);
}
