//! Properties of generated boards and invariants of random play.

use proptest::prelude::*;
use rules::{Action, Config, Game, Item, Observation, Position, State, ALL_ACTIONS, MAX_AGENTS};

fn configs() -> impl Strategy<Value = Config> {
    prop_oneof![
        Just(Config::team()),
        Just(Config::ffa()),
        Just(Config::one_vs_one())
    ]
}

fn is_wall(i: Item) -> bool {
    matches!(i, Item::Rigid | Item::Wood)
}

/// Cells reachable from `from` through anything but rigid walls.
fn reachable(s: &State, from: Position) -> Vec<Position> {
    let size = s.board.size();
    let mut seen = vec![from];
    let mut todo = vec![from];
    while let Some(p) = todo.pop() {
        for d in [Action::Up, Action::Down, Action::Left, Action::Right] {
            if let Some(q) = p.step(d, size) {
                if s.board.get(q) != Item::Rigid && !seen.contains(&q) {
                    seen.push(q);
                    todo.push(q);
                }
            }
        }
    }
    seen
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn generated_boards_have_the_reference_properties(config in configs(), seed in any::<u64>()) {
        let game = Game::new(config.clone()).unwrap();
        let s = game.new_initial_state(seed);
        let size = config.board_size;
        let count = |item| s.board.cells().iter().filter(|&&c| c == item as u8).count();
        prop_assert_eq!(count(Item::Rigid), config.num_rigid as usize);
        prop_assert_eq!(count(Item::Wood), config.num_wood as usize);
        for p in s.board.positions() {
            let (a, b) = (s.board.get(p), s.board.get(Position::new(p.col, p.row)));
            prop_assert_eq!(is_wall(a).then_some(a), is_wall(b).then_some(b), "not symmetric at {}", p);
            if p.row == p.col {
                prop_assert!(!is_wall(a), "wall on the diagonal at {}", p);
            }
        }
        let far = size - 2;
        let corners: Vec<Position> = if config.num_agents() == 2 {
            vec![Position::new(1, 1), Position::new(far, far)]
        } else {
            vec![Position::new(1, 1), Position::new(far, 1), Position::new(far, far), Position::new(1, far)]
        };
        for (seat, &c) in corners.iter().enumerate() {
            prop_assert_eq!(s.agents[seat].position, c);
            prop_assert_eq!(s.board.get(c), Item::agent(seat));
            prop_assert!(s.agents[seat].alive);
        }
        // The breathing room beside each corner is clear.
        for (r, c) in [(1, 2), (1, 3), (2, 1), (3, 1)] {
            prop_assert_eq!(s.board.get(Position::new(r, c)), Item::Passage);
            prop_assert_eq!(s.board.get(Position::new(size - 1 - r, size - 1 - c)), Item::Passage);
        }
        // Every agent can reach every other (through wood, which can be blasted).
        let from_first = reachable(&s, corners[0]);
        for &c in &corners {
            prop_assert!(from_first.contains(&c), "agent at {} unreachable", c);
        }
        let cut_off = s.board.positions()
            .filter(|&p| s.board.get(p) == Item::Passage && !from_first.contains(&p))
            .count();
        prop_assert!(cut_off <= 4, "{} passages cut off", cut_off);
        prop_assert_eq!(s.items.len(), config.num_items as usize);
        for (i, h) in s.items.iter().enumerate() {
            prop_assert_eq!(s.board.get(h.position), Item::Wood, "item not under wood");
            prop_assert!(h.item.is_powerup());
            prop_assert!(s.items[..i].iter().all(|o| o.position != h.position), "two items on one cell");
        }
    }

    #[test]
    fn random_play_keeps_the_state_valid(config in configs(), seed in any::<u64>(),
                                        moves in prop::collection::vec(any::<[u8; 4]>(), 1..300)) {
        let game = Game::new(config).unwrap();
        let mut s = game.new_initial_state(seed);
        let n = game.num_agents();
        let mut obs = Observation::empty(s.board.size());
        for m in moves {
            let mut actions = [Action::Stop; MAX_AGENTS];
            for seat in 0..n {
                actions[seat] = ALL_ACTIONS[m[seat] as usize % 6];
            }
            let outcome = s.step(&actions);
            let alive: Vec<usize> = s.alive_seats().collect();
            for (i, &a) in alive.iter().enumerate() {
                let pos = s.agents[a].position;
                prop_assert_eq!(s.board.get(pos), Item::agent(a));
                prop_assert!(alive[..i].iter().all(|&b| s.agents[b].position != pos), "two agents on {}", pos);
            }
            for a in s.agents() {
                prop_assert!(a.ammo <= 10);
                prop_assert!(a.blast_strength >= 1);
            }
            prop_assert!(s.board.cells().iter().all(|&c| Item::from_id(c).is_some() && c != Item::Fog as u8));
            for (i, b) in s.bombs.iter().enumerate() {
                prop_assert!(s.bombs[..i].iter().all(|o| o.position != b.position), "two bombs on {}", b.position);
                prop_assert!((1..=9).contains(&b.life));
            }
            for f in &s.flames {
                prop_assert_eq!(s.board.get(f.position), Item::Flames);
                prop_assert!(f.life <= 2);
            }
            prop_assert_eq!(outcome.rewards().len(), n);
            // States and observations survive the reference's JSON (which has no flame owners).
            let again = State::from_json_value(s.to_json_value(), s.rules).expect("own JSON loads");
            prop_assert_eq!(again.to_json_value(), s.to_json_value());
            for seat in 0..n {
                s.observe_into(seat, &mut obs);
                let parsed = Observation::from_json(&obs.to_json()).unwrap();
                prop_assert_eq!(parsed.to_dense(), obs.to_dense());
                prop_assert_eq!(parsed.board, obs.board);
            }
            if outcome.done {
                break;
            }
        }
    }
}
