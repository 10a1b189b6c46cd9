//! The reference's JSON, byte for byte: states in `get_json_info()` form and observations
//! as `PommermanJSONEncoder` writes them, checked against output of the reference itself
//! (`tests/fixtures/reference_json.jsonl`, made by `tools/golden_json.py`), and bad input.

use rules::json::JsonError;
use rules::{Action, Config, Observation, State};
use serde_json::Value;
use std::path::PathBuf;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/fixtures")
        .join(name)
}

fn golden() -> Vec<Value> {
    let text = std::fs::read_to_string(fixture("reference_json.jsonl")).expect("golden file");
    text.lines()
        .map(|l| serde_json::from_str(l).expect("golden line"))
        .collect()
}

fn rules_of(v: &Value) -> rules::Rules {
    Config::by_name(v["env"].as_str().unwrap()).unwrap().rules
}

fn intended(info: &Value) -> Vec<Action> {
    let ids: Vec<u8> = serde_json::from_str(info["intended_actions"].as_str().unwrap()).unwrap();
    ids.into_iter()
        .map(|a| Action::from_id(a).unwrap())
        .collect()
}

#[test]
fn states_are_written_exactly_as_get_json_info_writes_them() {
    let golden = golden();
    assert!(golden.len() >= 10);
    for g in &golden {
        let info = &g["state_info"];
        let state =
            State::from_json_value(info.clone(), rules_of(g)).expect("reference state loads");
        let ours = state.to_json_info(&intended(info));
        for (key, expected) in info.as_object().unwrap() {
            assert_eq!(
                &ours[key], expected,
                "{} step {}: {key}",
                g["game"], g["step"]
            );
        }
        assert_eq!(ours.len(), info.as_object().unwrap().len());
        // The whole object as one text parses back to the same state.
        let again = State::from_json(&state.to_json_info_string(&[]), rules_of(g)).unwrap();
        assert_eq!(again, state);
    }
}

#[test]
fn observations_are_written_byte_for_byte_as_the_reference_sends_them_to_http_agents() {
    let mut checked = 0;
    for g in golden() {
        let state = State::from_json_value(g["state_info"].clone(), rules_of(&g)).unwrap();
        for (seat, expected) in g["obs_json"].as_array().unwrap().iter().enumerate() {
            let expected = expected.as_str().unwrap();
            assert_eq!(
                state.observation(seat).to_json(),
                expected,
                "{} step {} seat {seat}",
                g["game"],
                g["step"]
            );
            let parsed = Observation::from_json(expected).expect("reference observation parses");
            assert_eq!(parsed.to_json(), expected, "parse and write back");
            assert_eq!(parsed.seat(), seat);
            checked += 1;
        }
    }
    assert!(checked >= 40, "{checked}");
}

#[test]
fn the_decoded_state_form_round_trips() {
    for g in golden() {
        let state = State::from_json_value(g["state_info"].clone(), rules_of(&g)).unwrap();
        let text = state.to_json_string();
        assert!(text.starts_with("{\"board_size\": "), "{text}");
        assert_eq!(State::from_json(&text, state.rules).unwrap(), state);
    }
}

fn small_state() -> Value {
    serde_json::json!({
        "board_size": 5, "step_count": 3,
        "board": [[0, 0, 0, 0, 0], [0, 10, 0, 0, 0], [0, 0, 1, 2, 0], [0, 0, 0, 11, 0], [0, 0, 0, 0, 0]],
        "agents": [
            {"agent_id": 0, "is_alive": true, "position": [1, 1], "ammo": 1, "blast_strength": 2, "can_kick": false},
            {"agent_id": 1, "is_alive": true, "position": [3, 3], "ammo": 1, "blast_strength": 2, "can_kick": false}
        ],
        "bombs": [{"position": [1, 1], "bomber_id": 0, "life": 9, "blast_strength": 2, "moving_direction": null}],
        "flames": [], "items": [[[2, 3], 6]]
    })
}

fn load_error(edit: impl FnOnce(&mut Value)) -> String {
    let mut v = small_state();
    edit(&mut v);
    match State::from_json_value(v, Config::one_vs_one().rules) {
        Err(e @ JsonError::Field { .. }) => e.to_string(),
        other => panic!("expected a field error, got {other:?}"),
    }
}

#[test]
fn bad_states_get_errors_naming_the_field() {
    assert!(State::from_json_value(small_state(), Config::one_vs_one().rules).is_ok());
    let e = load_error(|v| v["board"].as_array_mut().unwrap().pop().map(drop).unwrap());
    assert_eq!(e, "board: has 4 rows, board_size says 5");
    let e = load_error(|v| v["agents"][1]["position"] = serde_json::json!([3, 7]));
    assert_eq!(e, "agents[1].position: [3, 7] is off the 5x5 board");
    let e = load_error(|v| v["board"][2][2] = 17.into());
    assert_eq!(e, "board[2][2]: unknown item id 17 (ids are 0..=13)");
    let e = load_error(|v| v["board_size"] = 12.into());
    assert_eq!(e, "board: has 5 rows, board_size says 12");
    let e = load_error(|v| v["board_size"] = 15.into());
    assert_eq!(
        e,
        "board_size: 15 is above 14, the largest board the engine holds"
    );
    let e = load_error(|v| v["agents"][0]["ammo"] = 256.into());
    assert_eq!(e, "agents[0].ammo: 256 is outside 0..=255");
    let e = load_error(|v| v["bombs"][0]["life"] = (-40_000).into());
    assert_eq!(e, "bombs[0].life: -40000 is outside -32768..=32767");
    let e = load_error(|v| v["items"][0][1] = 4.into());
    assert_eq!(e, "items[0][1]: 4 is not a power-up id (6, 7 or 8)");
    let e = load_error(|v| v["bombs"][0]["moving_direction"] = 9.into());
    assert_eq!(e, "bombs[0].moving_direction: 9 is outside 1..=4");
    let e = load_error(|v| drop(v.as_object_mut().unwrap().remove("flames")));
    assert_eq!(e, "flames: missing");
    let e = load_error(|v| v["agents"][0]["ammo"] = "lots".into());
    assert_eq!(e, "agents[0].ammo: expected a number, found a string");
    let e = load_error(|v| v["agents"][1]["position"] = serde_json::json!([3, 2]));
    assert_eq!(
        e,
        "agents[1]: alive at [3, 2], but the board shows Passage there"
    );
    let e = load_error(|v| v["agents"][1]["agent_id"] = 0.into());
    assert_eq!(e, "agents[1].agent_id: agent 0 is listed twice");
    assert!(matches!(
        State::from_json("{\"board_size\": ", Config::team().rules),
        Err(JsonError::Syntax(_))
    ));
}

#[test]
fn bad_observations_get_errors_naming_the_field() {
    let g = &golden()[1];
    let good: Value = serde_json::from_str(g["obs_json"][0].as_str().unwrap()).unwrap();
    // One reader for text and parsed values: both give the same error.
    let err = |edit: &dyn Fn(&mut Value)| {
        let mut v = good.clone();
        edit(&mut v);
        let from_value = Observation::from_json_value(&v).unwrap_err().to_string();
        let from_text = Observation::from_json(&v.to_string())
            .unwrap_err()
            .to_string();
        assert_eq!(from_text, from_value);
        from_value
    };
    assert_eq!(
        err(&|v| v["position"] = serde_json::json!([11, 0])),
        "position: [11, 0] is off the 11x11 board"
    );
    assert_eq!(
        err(&|v| v["teammate"] = "Agent9".into()),
        "teammate: unknown item name 'Agent9'"
    );
    assert_eq!(
        err(&|v| v["bomb_life"][0] = serde_json::json!([1])),
        "bomb_life[0]: has 1 cells, the board has 11"
    );
    assert_eq!(
        err(&|v| v["game_type"] = 5.into()),
        "game_type: unknown game type 5 (1 FFA, 2 Team, 3 TeamRadio, 4 OneVsOne)"
    );
    assert_eq!(
        err(&|v| v["bomb_life"][2][2] = 2.5.into()),
        "bomb_life[2][2]: 2.5 is not a whole number"
    );
    assert_eq!(
        err(&|v| drop(v.as_object_mut().unwrap().remove("board"))),
        "board: missing"
    );
    // Within a row the first bad cell is named, whatever is wrong with later ones.
    assert_eq!(
        err(&|v| {
            v["board"][4][1] = 20.into();
            v["board"][4][5] = "x".into();
        }),
        "board[4][1]: unknown item id 20 (ids are 0..=13)"
    );
    assert_eq!(
        err(&|v| v["board"][0][3] = 300.into()),
        "board[0][3]: unknown item id 300 (ids are 0..=13)"
    );
    assert_eq!(
        err(&|v| v["board"][3] = serde_json::json!([0, 1])),
        "board[3]: has 2 cells, the board has 11"
    );
    assert_eq!(
        err(&|v| v["flame_life"][4] = Value::from(vec![0; 12])),
        "flame_life[4]: has 12 cells, the board has 11"
    );
    assert_eq!(
        err(&|v| v["bomb_life"] = serde_json::json!({"rows": 11})),
        "bomb_life: expected a list, found an object"
    );
    assert_eq!(
        err(&|v| v["bomb_life"][0][0] = true.into()),
        "bomb_life[0][0]: expected a number, found a boolean"
    );
    assert_eq!(
        err(&|v| v["bomb_blast_strength"][1][1] = (-1).into()),
        "bomb_blast_strength[1][1]: -1 is outside 0..=255"
    );
    assert_eq!(
        err(&|v| {
            v["bomb_life"][0][0] = 3.into();
            v["bomb_moving_direction"][0][0] = 7.into();
        }),
        "bomb_moving_direction[0][0]: 7 is not a direction (0 none, 1-4)"
    );
    assert_eq!(
        err(&|v| v["game_env"] = Value::Null),
        "game_env: expected a string, found null"
    );
    assert_eq!(
        err(&|v| v["step_count"] = (-1).into()),
        "step_count: -1 is outside 0..=4294967295"
    );
    assert_eq!(
        err(&|v| v["position"] = serde_json::json!([1])),
        "position: a position has 2 coordinates, found 1"
    );
    assert_eq!(
        err(&|v| v["position"] = serde_json::json!([1, "a"])),
        "position[1]: expected a number, found a string"
    );
    assert_eq!(
        err(&|v| v["can_kick"] = 2.into()),
        "can_kick: 2 is outside 0..=1"
    );
    assert_eq!(
        err(&|v| v["enemies"] = serde_json::json!([10, 11, 12, 13])),
        "enemies: 4 enemies, at most 3"
    );
    assert_eq!(
        err(&|v| v["alive"][0] = 2.into()),
        "alive[0]: Wood is not an agent"
    );
    assert_eq!(
        err(&|v| *v = serde_json::json!([1])),
        "obs: expected an object, found a list"
    );
    assert!(matches!(
        Observation::from_json("{\"board\": "),
        Err(JsonError::Syntax(_))
    ));
}

#[test]
fn observations_read_alike_from_text_and_from_parsed_values() {
    let mut n = 0;
    for g in golden() {
        for text in g["obs_json"].as_array().unwrap() {
            let text = text.as_str().unwrap();
            let parsed: Value = serde_json::from_str(text).unwrap();
            let obs = Observation::from_json(text).unwrap();
            assert_eq!(Observation::from_json_value(&parsed).unwrap(), obs);
            // A key given twice keeps its last value, as in a parsed value; unknown keys
            // are skipped.
            let twice = text.replacen('{', "{\"board\": 7, \"extra\": [{}], ", 1);
            assert_eq!(Observation::from_json(&twice).unwrap(), obs);
            // Whole floats read as ints, and flags as 0 or 1.
            let mut floats = parsed.clone();
            floats["ammo"] = (obs.ammo as f64).into();
            floats["board"][0][0] = (obs.board.cells()[0] as f64).into();
            floats["can_kick"] = (obs.can_kick as u8).into();
            assert_eq!(Observation::from_json(&floats.to_string()).unwrap(), obs);
            n += 1;
        }
    }
    assert_eq!(n, 62);
}

#[test]
fn observations_accept_item_names_as_the_network_server_writes_them() {
    let g = &golden()[1];
    let ids = g["obs_json"][0].as_str().unwrap();
    let obs = Observation::from_json(ids).unwrap();
    let names = obs.to_json_with(rules::json::ItemNames::Names);
    assert!(names.contains("\"teammate\": \"Agent2\""), "{names}");
    assert_eq!(Observation::from_json(&names).unwrap(), obs);
}
