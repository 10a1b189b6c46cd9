//! Replays every game recorded from the reference and requires every state, reward, done,
//! info and observation to match.

mod common;

use rules::conform::{read_traces, replay, Tally};

#[test]
fn every_recorded_step_and_observation_matches_the_reference() {
    let mut total = Tally::default();
    let mut failures = Vec::new();
    for file in common::conformance_files() {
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

fn first_trace() -> rules::conform::Trace {
    read_traces(&common::conformance_files()[0])
        .unwrap()
        .remove(0)
}

#[test]
fn a_recorded_value_that_differs_is_reported_with_its_step_and_field() {
    let mut trace = first_trace();
    trace.steps[4].state["agents"][2]["ammo"] = 7.into();
    let (tally, result) = replay(&trace);
    let m = result.expect_err("the tampered step must not match");
    assert_eq!(
        (m.step, m.seat, m.field.as_str()),
        (5, None, "state.agents[2].ammo")
    );
    assert_eq!(m.expected, serde_json::json!(7));
    assert_eq!(tally.steps_matched, 4);

    let mut trace = first_trace();
    let step = trace
        .steps
        .iter()
        .position(|s| s.obs.is_some())
        .expect("recorded observations");
    trace.steps[step].obs.as_mut().unwrap()[1]["board"][0][0] = 9.into();
    let m = replay(&trace)
        .1
        .expect_err("the tampered observation must not match");
    assert_eq!(
        (m.step, m.seat, m.field.as_str()),
        (step + 1, Some(1), "obs.board[0][0]")
    );

    let mut trace = first_trace();
    trace.steps[0].rewards[0] = 1;
    assert_eq!(replay(&trace).1.expect_err("rewards").field, "rewards[0]");
}

#[test]
fn a_truncated_trace_file_is_an_error_naming_the_file() {
    let bytes = std::fs::read(&common::conformance_files()[0]).unwrap();
    let path = std::env::temp_dir().join(format!("truncated-{}.jsonl.gz", std::process::id()));
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let err = read_traces(&path)
        .expect_err("half a file must not read")
        .to_string();
    std::fs::remove_file(&path).ok();
    assert!(
        err.contains("truncated") && err.contains("truncated-"),
        "{err}"
    );
}

/// The other direction: games that started from boards our generator made, written by us in
/// `get_json_info` form, loaded into the reference and played there with our agents' actions
/// (`tools/reference_replays_ours.py`). Our engine must agree with what the reference did.
#[test]
fn our_states_load_in_the_reference_and_play_identically() {
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/fixtures/ours_in_reference.jsonl.gz");
    let mut total = Tally::default();
    for trace in read_traces(&path).expect("trace file reads") {
        let (tally, result) = replay(&trace);
        if let Err(m) = result {
            panic!("{m}");
        }
        total.add(&tally);
    }
    assert_eq!(total.games, 7);
    assert!(
        total.all_match() && total.steps > 1000 && total.observations > 4000,
        "{total:?}"
    );
}
