//! SimpleAgent on the largest board the engine holds (14x14, above the reference's configured
//! 11): the reference's SimpleAgent played the hand-made 14x14 states of
//! `tests/fixtures/reference_edges` (`tools/reference_edges.py`), and the port must make
//! every one of its decisions.

use agents::conform::{replay_simple_agents, AgentTally};
use rules::conform::read_traces;
use std::path::PathBuf;

#[test]
fn simple_agent_decides_as_the_reference_on_14x14_boards() {
    let dir =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/reference_edges");
    let mut total = AgentTally::default();
    for name in ["board_14_ffa_simple", "board_14_team_simple"] {
        let file = dir.join(format!("{name}.jsonl.gz"));
        for trace in read_traces(&file).expect("trace file reads") {
            assert_eq!(trace.board_size, 14);
            let tally = replay_simple_agents(&trace).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(tally.mismatches.is_empty(), "{:?}", tally.mismatches);
            total.add(tally);
        }
    }
    assert!(total.decisions > 500, "{} decisions", total.decisions);
    assert_eq!(total.matched, total.decisions);
}
