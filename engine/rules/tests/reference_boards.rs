//! The reference's own boards, seed by seed: every board, item list and agent position
//! recorded from the reference in `tests/fixtures/reference_boards/` (made by
//! `tools/reference_boards.py`: `random.seed(N); env.reset()` in CPython 3.9) comes out of
//! [`rules::boardgen::reference`] exactly, and so do the `get_json_info()` bytes and
//! CPython's set order they rest on.

use rules::boardgen::reference::ReferenceGenerator;
use rules::{pyset, Config, Game, State};
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;

const ENVS: [&str; 4] = [
    "PommeTeamCompetition-v0",
    "PommeFFACompetition-v0",
    "OneVsOne-v0",
    "PommeRadioCompetition-v2",
];

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/reference_boards")
}

fn lines(path: &PathBuf) -> Vec<Value> {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let reader: Box<dyn std::io::Read> = if path.extension().is_some_and(|e| e == "gz") {
        Box::new(flate2::read::GzDecoder::new(file))
    } else {
        Box::new(file)
    };
    BufReader::new(reader)
        .lines()
        .map(|l| serde_json::from_str(&l.expect("a line")).expect("a JSON line"))
        .collect()
}

/// The board as the fixture writes it: one base-16 digit per cell, row-major.
fn board_digits(state: &State) -> String {
    state
        .board
        .cells()
        .iter()
        .map(|v| char::from_digit(u32::from(*v), 16).expect("a cell value below 16"))
        .collect()
}

/// A recorded seed: a JSON number up to 2**64 - 1.
fn seed_of(line: &Value) -> u64 {
    line["seed"].as_u64().expect("a seed in 0..2**64")
}

#[test]
fn every_recorded_seed_makes_the_reference_board() {
    for env in ENVS {
        let config: Config = env.parse().expect("a reference env id");
        let generator = ReferenceGenerator::new(&config).expect("the reference's config");
        let recorded = lines(&fixtures().join(format!("{env}.jsonl.gz")));
        let mut matched = 0;
        for line in &recorded {
            let seed = seed_of(line);
            let state = generator.initial_state(seed).expect("a board");
            assert_eq!(
                board_digits(&state),
                line["board"].as_str().expect("board digits"),
                "{env} seed {seed}: board"
            );
            let items: Vec<[u64; 3]> = state
                .items
                .iter()
                .map(|h| {
                    [
                        h.position.row.into(),
                        h.position.col.into(),
                        h.item.id().into(),
                    ]
                })
                .collect();
            let want: Vec<[u64; 3]> = serde_json::from_value(line["items"].clone()).expect("items");
            assert_eq!(
                items, want,
                "{env} seed {seed}: items in the reference's order"
            );
            let agents: Vec<[u8; 2]> = state
                .agents()
                .iter()
                .map(|a| [a.position.row, a.position.col])
                .collect();
            let want: Vec<[u8; 2]> =
                serde_json::from_value(line["agents"].clone()).expect("agents");
            assert_eq!(agents, want, "{env} seed {seed}: agents");
            matched += 1;
        }
        assert!(recorded.len() >= 2000, "{env}: {} seeds", recorded.len());
        println!("{env}: {matched}/{} reference boards match", recorded.len());
    }
}

#[test]
fn json_info_is_the_references_byte_for_byte() {
    let recorded = lines(&fixtures().join("json_info.jsonl"));
    assert!(recorded.len() >= 20);
    for line in &recorded {
        let env = line["env"].as_str().expect("env");
        let seed = seed_of(line);
        let game = Game::new(env.parse().expect("env id")).expect("a game");
        let state = game.reference_initial_state(seed).expect("a board");
        assert_eq!(
            state.to_json_info_string(&[]),
            line["json"].as_str().expect("json"),
            "{env} seed {seed}"
        );
    }
}

#[test]
fn sets_iterate_in_cpythons_order() {
    let recorded = lines(&fixtures().join("set_order.json"));
    let orders = recorded[0]["orders"].as_object().expect("orders");
    assert_eq!(orders.len(), 12);
    for (size, order) in orders {
        let size: i64 = size.parse().expect("a size");
        let cells: Vec<(i64, i64)> = (0..size)
            .flat_map(|x| (0..size).map(move |y| (x, y)))
            .filter(|(x, y)| x != y)
            .collect();
        let ours: Vec<(i64, i64)> = pyset::iteration_order(&cells)
            .into_iter()
            .map(|i| cells[i])
            .collect();
        let want: Vec<(i64, i64)> = serde_json::from_value(order.clone()).expect("pairs");
        assert_eq!(ours, want, "set of a {size}x{size} board's cells");
    }
}

#[test]
fn configs_the_reference_cannot_make_are_refused_with_its_reason() {
    // On a 5x5 board with four agents `make_board` removes (1, 2) twice: KeyError.
    let tiny = Config {
        board_size: 5,
        num_rigid: 0,
        num_wood: 0,
        num_items: 0,
        ..Config::team()
    };
    let err = ReferenceGenerator::new(&tiny).expect_err("the reference fails here");
    assert!(err.contains("KeyError"), "{err}");
    // Walls that fit our check but not the reference's free cells (it also keeps the
    // agents' off-diagonal corners free): random.sample raises ValueError.
    let packed = Config {
        num_rigid: 58,
        ..Config::team()
    };
    let err = Game::new(packed)
        .expect("a valid config")
        .reference_initial_state(3)
        .expect_err("too many walls");
    assert!(err.contains("ValueError"), "{err}");
}

#[test]
fn the_fast_generator_is_not_the_references() {
    // `new_initial_state` keeps our own generator; only `reference_initial_state` is the
    // reference's board for a seed.
    let game = Game::new(Config::team()).expect("team");
    assert_ne!(
        game.new_initial_state(7).board,
        game.reference_initial_state(7).expect("a board").board
    );
}
