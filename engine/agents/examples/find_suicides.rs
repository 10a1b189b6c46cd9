//! Finds positions where SimpleAgent takes a definitely suicidal action against standing
//! opponents and SmartSimple survives them; prints each as a state JSON line. Used to make
//! `tests/fixtures/suicide_positions.jsonl`:
//! `cargo run --release -p agents --example find_suicides > tests/fixtures/suicide_positions.jsonl`

use agents::pyrandom::PyRandom;
use agents::safety;
use agents::simple::SimpleAgent;
use agents::smart::SmartSimpleAgent;
use agents::Agent;
use rules::{Action, Config, Game, MAX_AGENTS};

fn main() {
    let game = Game::new(Config::ffa()).unwrap();
    let mut found = 0;
    for seed in 0..400u64 {
        let mut s = game.new_initial_state(seed);
        let mut simple = SimpleAgent::new(PyRandom::seeded(seed));
        for _ in 0..800 {
            let obs = s.observation(0);
            let a = simple.act(&obs);
            if safety::is_suicidal(&obs, a) {
                let fresh = SimpleAgent::new(PyRandom::seeded(0)).act(&obs);
                if safety::is_suicidal(&obs, fresh)
                    && !safety::survives_standing_opponents(
                        &s,
                        0,
                        &mut SimpleAgent::new(PyRandom::seeded(0)),
                        40,
                    )
                    && safety::survives_standing_opponents(
                        &s,
                        0,
                        &mut SmartSimpleAgent::new(PyRandom::seeded(0)),
                        40,
                    )
                {
                    println!("{}", s.to_json_string());
                    found += 1;
                    break;
                }
            }
            let mut actions = [Action::Stop; MAX_AGENTS];
            actions[0] = a;
            if s.step(&actions).done {
                break;
            }
        }
        if found == 5 {
            break;
        }
    }
    eprintln!("{found} positions");
}
