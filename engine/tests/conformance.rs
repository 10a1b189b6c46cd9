//! Replays every game recorded from the reference and requires every state, reward, done,
//! info and observation to match.

use engine::conform::{read_traces, replay, Tally};
use std::path::PathBuf;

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

#[test]
fn every_recorded_step_and_observation_matches_the_reference() {
    let mut total = Tally::default();
    let mut failures = Vec::new();
    for file in fixtures() {
        for trace in read_traces(&file).expect("trace file reads") {
            let (tally, result) = replay(&trace);
            total.add(&tally);
            if let Err(m) = result {
                failures.push(m.to_string());
            }
        }
    }
    for f in failures.iter().take(20) {
        eprintln!("{f}");
    }
    assert!(
        total.games >= 400,
        "expected all recorded games, read {}",
        total.games
    );
    assert!(
        failures.is_empty(),
        "{} games differ from the reference; totals {:?}",
        failures.len(),
        total
    );
    assert!(total.all_match(), "{total:?}");
    assert!(total.observations > 0, "observations were compared");
}
