//! Hand-made states at the edges of what the reference accepts, as the reference played them
//! (`tests/fixtures/reference_edges`, made by `tools/reference_edges.py`): ammo and blast
//! strength of 255, ammo above the cap, bombs of life 0 and below, flames of life 5 and
//! below 0, a blast strength of 0 in a state, the largest board, view sizes 2 and 6. Every
//! recorded state, reward, done, info and observation must match; the states the engine
//! cannot hold must be refused naming the field and the bound.

use flate2::read::GzDecoder;
use rules::conform::{first_difference, read_traces, replay, Tally, Trace};
use rules::{Config, Observation, Rules, State, MAX_BOARD_SIZE};
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/reference_edges")
}

/// The recorded edge games, sorted.
fn edge_files() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(fixtures())
        .expect("fixtures directory")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.to_string_lossy().ends_with(".jsonl.gz"))
        .collect();
    files.sort();
    files
}

/// Every case the recorder makes: a fixture gone missing fails here.
const CASES: [&str; 14] = [
    "ammo_255_pickup",
    "blast_255_pickup_ffa",
    "blast_255_pickup_team",
    "ammo_10_bomb_returns",
    "bomb_life_0",
    "bomb_life_neg3",
    "flame_life_5",
    "blast_0_loaded",
    "board_14_ffa",
    "board_14_team",
    "board_14_ffa_simple",
    "board_14_team_simple",
    "team_view_2",
    "team_view_6",
];

#[test]
fn every_edge_game_replays_exactly() {
    let mut total = Tally::default();
    let mut ids = Vec::new();
    for file in edge_files() {
        for trace in read_traces(&file).expect("trace file reads") {
            let (tally, result) = replay(&trace);
            if let Err(m) = result {
                panic!("{m}");
            }
            assert!(tally.all_match(), "{}: {tally:?}", trace.id);
            total.add(&tally);
            ids.push(trace.id);
        }
    }
    for case in CASES {
        assert!(
            ids.contains(&format!("edge-{case}")),
            "no recorded game for {case}: run tools/reference_edges.py"
        );
    }
    assert!(total.observations > 500, "{total:?}");
}

/// The lines of a gzipped JSON Lines file.
fn gz_lines(path: &PathBuf) -> Vec<Value> {
    let file = std::fs::File::open(path).expect("fixture opens");
    BufReader::new(GzDecoder::new(file))
        .lines()
        .map(|l| serde_json::from_str(&l.expect("line reads")).expect("line parses"))
        .collect()
}

#[test]
fn each_edge_state_loads_as_the_reference_reset_it() {
    for file in edge_files() {
        for line in gz_lines(&file) {
            let trace: Trace = serde_json::from_value(line.clone()).expect("a trace");
            let state =
                State::from_json_value(line["initial_state"].clone(), trace.rules().unwrap())
                    .unwrap_or_else(|e| panic!("{}: {e}", trace.id));
            if let Some(d) = first_difference(&line["reset_state"], &state.to_json_value(), "state")
            {
                panic!("{}: {d:?}", trace.id);
            }
        }
    }
}

#[test]
fn states_beyond_the_engine_are_refused_naming_the_field_and_bound() {
    let text = std::fs::read_to_string(fixtures().join("refused.jsonl")).expect("refused.jsonl");
    let mut n = 0;
    for line in text.lines() {
        let case: Value = serde_json::from_str(line).unwrap();
        let id = case["id"].as_str().unwrap();
        // The reference loads and plays each of them (the recorder ran it 12 steps).
        let reference = case["reference"].as_str().unwrap();
        assert!(reference.starts_with("plays"), "{id}: {reference}");
        let rules = Config::by_name(case["env"].as_str().unwrap())
            .unwrap()
            .rules;
        let err = State::from_json_value(case["state"].clone(), rules)
            .err()
            .unwrap_or_else(|| panic!("{id}: loaded"))
            .to_string();
        let ours = case["ours"].as_str().unwrap();
        assert!(err.contains(ours), "{id}: the error {err:?} lacks {ours:?}");
        n += 1;
    }
    assert!(n >= 9, "{n} refused cases");
}

#[test]
fn a_board_above_the_bound_is_refused_saying_the_bound() {
    let text = std::fs::read_to_string(fixtures().join("refused.jsonl")).unwrap();
    let board_15: Value = text
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .find(|c| c["id"] == "board_15")
        .unwrap();
    let err = State::from_json_value(board_15["state"].clone(), Config::ffa().rules)
        .unwrap_err()
        .to_string();
    assert_eq!(
        err,
        format!("board_size: 15 is above {MAX_BOARD_SIZE}, the largest board the engine holds")
    );
}

#[test]
fn the_blast_cap_is_the_view_size_or_10_as_in_the_reference() {
    assert_eq!(Rules::blast_cap(0), 10);
    assert_eq!(Rules::blast_cap(2), 2);
    assert_eq!(Rules::blast_cap(6), 6);
    for (env, cap) in [
        ("PommeTeamCompetition-v0", 4),
        ("PommeRadioCompetition-v2", 4),
        ("PommeTeam-v0", 10),
        ("PommeFFACompetition-v0", 10),
        ("OneVsOne-v0", 10),
    ] {
        let rules = Config::by_name(env).unwrap().rules;
        assert_eq!(rules.max_blast_strength, cap, "{env}");
        assert_eq!(rules.max_blast_strength, Rules::blast_cap(rules.view_size));
    }
}

#[test]
fn observations_with_loaded_lives_read_back_as_the_reference_wrote_them() {
    // Bombs of life 0 and below and flames of life below 0 show as such in the recorded
    // observations; a client may send them back (the agent protocol, `/act`).
    let (mut bombs_at_or_below_0, mut flames_below_0, mut read) = (0, 0, 0);
    for file in edge_files() {
        for trace in read_traces(&file).expect("trace file reads") {
            let recorded = trace.steps.iter().flat_map(|s| s.obs.iter().flatten());
            for (i, obs) in trace
                .initial_obs
                .iter()
                .flatten()
                .chain(recorded)
                .enumerate()
            {
                let o = Observation::from_json_value(obs)
                    .unwrap_or_else(|e| panic!("{} observation {i}: {e}", trace.id));
                if let Some(d) = first_difference(obs, &o.to_json_value(), "obs") {
                    panic!("{} observation {i}: {d:?}", trace.id);
                }
                bombs_at_or_below_0 += o.bombs.iter().filter(|b| b.life <= 0).count();
                flames_below_0 += o.flames.iter().filter(|f| f.life < 0).count();
                read += 1;
            }
        }
    }
    assert!(read > 1000, "{read} observations");
    assert!(bombs_at_or_below_0 > 0 && flames_below_0 > 0);
}
