//! `pommer new --env ENV --seed N` prints what the reference prints for
//! `random.seed(N); env.reset(); print(json.dumps(env.get_json_info()))`, byte for byte
//! (the bytes recorded in `tests/fixtures/reference_boards/json_info.jsonl`).

use serde_json::Value;
use std::process::Command;

fn pommer_new(env: &str, seed: &str) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_pommer"))
        .args(["new", "--env", env, "--seed", seed])
        .output()
        .expect("pommer runs")
}

#[test]
fn prints_the_references_json_info_byte_for_byte() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../tests/fixtures/reference_boards/json_info.jsonl"
    );
    let text = std::fs::read_to_string(path).expect("the recorded bytes");
    let mut checked = 0;
    for line in text.lines() {
        let line: Value = serde_json::from_str(line).expect("a JSON line");
        let env = line["env"].as_str().expect("env");
        let seed = line["seed"].as_u64().expect("seed").to_string();
        let out = pommer_new(env, &seed);
        assert!(out.status.success(), "{env} {seed}: {out:?}");
        let want = format!("{}\n", line["json"].as_str().expect("json"));
        assert_eq!(
            String::from_utf8_lossy(&out.stdout),
            want,
            "{env} seed {seed}"
        );
        checked += 1;
    }
    assert!(checked >= 20, "{checked} recorded lines");
    // The short names are the same games.
    assert_eq!(
        pommer_new("team", "7").stdout,
        pommer_new("PommeTeamCompetition-v0", "7").stdout
    );
}

#[test]
fn bad_input_is_a_clear_error() {
    let out = pommer_new("chess", "1");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("chess"));
    let out = pommer_new("team", "18446744073709551616");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--seed"));
}
