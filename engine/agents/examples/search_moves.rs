//! The `search` agent's time per move: plays Team games of two `search` agents (seats 0
//! and 2) against two SmartSimple, timing every move of the searchers, and prints the
//! distribution (p50, p99, max), the rollouts per move, the time per simulated step and
//! the moves cut short.
//!
//!     cargo run --release --example search_moves -- GAMES SEARCH_MS

use agents::battle::game_seed;
use agents::search::SearchAgent;
use agents::{registry, Agent};
use rules::{Action, Config, Game, Observation, MAX_AGENTS};
use std::time::Instant;

fn main() {
    let mut args = std::env::args().skip(1);
    let games: usize = args.next().map_or(20, |a| a.parse().expect("GAMES"));
    let ms: u32 = args.next().map_or(50, |a| a.parse().expect("SEARCH_MS"));
    let game = Game::new(Config::team()).expect("the Team config");
    let mut times = Vec::new();
    let (mut rollouts, mut moves, mut cut, mut steps) = (0, 0, 0, 0);
    for g in 0..games {
        let seed = game_seed(7, g);
        let mut searchers = [SearchAgent::new(ms, seed), SearchAgent::new(ms, seed + 1)];
        let mut others = [
            registry::create("smart_simple", seed + 2).unwrap(),
            registry::create("smart_simple", seed + 3).unwrap(),
        ];
        let mut state = game.new_initial_state(seed);
        let mut obs = Observation::empty(state.board.size());
        loop {
            let mut actions = [Action::Stop; MAX_AGENTS];
            for seat in 0..4 {
                if !state.agents[seat].alive {
                    continue;
                }
                state.observe_into(seat, &mut obs);
                actions[seat] = if seat % 2 == 0 {
                    let t = Instant::now();
                    let a = searchers[seat / 2].act(&obs);
                    times.push(t.elapsed().as_secs_f64() * 1e3);
                    a
                } else {
                    others[seat / 2].act(&obs)
                };
            }
            if rules::forward::step(&mut state, &actions).done {
                break;
            }
        }
        for s in &searchers {
            let st = s.stats();
            rollouts += st.rollouts;
            moves += st.moves;
            cut += st.cut_short;
            steps += st.steps;
        }
    }
    times.sort_by(f64::total_cmp);
    let at = |p: f64| times[((times.len() - 1) as f64 * p).round() as usize];
    println!(
        "search_ms {ms}: {} moves in {games} games; per move p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms; {:.0} rollouts per move; {:.2} µs per simulated step; {cut} cut short",
        times.len(),
        at(0.5),
        at(0.99),
        times[times.len() - 1],
        rollouts as f64 / moves.max(1) as f64,
        times.iter().sum::<f64>() * 1e3 / steps.max(1) as f64
    );
}
