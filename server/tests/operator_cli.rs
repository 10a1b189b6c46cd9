//! The server's commands that work on a data directory, as an operator runs them (the real
//! binary, `CARGO_BIN_EXE_server`):
//! - `server keys create|list|revoke`: the key is printed once, the database keeps only its
//!   hash, the listing never shows it, revoking twice is an error, and a bad name is
//!   refused with a message and exit status 2;
//! - `server backup PATH`: a copy of the database taken while it is open and being written
//!   (in WAL mode, as a running server has it), holding what was committed; never over an
//!   existing file.

use server::access::keys;
use std::path::Path;
use std::process::{Command, Output};

fn server_cmd(data: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_server"))
        .args(args)
        .arg("--data-dir")
        .arg(data)
        .env("RUST_LOG", "warn")
        .output()
        .expect("the server binary runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).trim().to_string()
}

#[test]
fn keys_are_made_listed_and_revoked_offline() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let made = server_cmd(&data, &["keys", "create", "alice"]);
    assert!(made.status.success(), "{made:?}");
    let key = stdout(&made);
    assert!(
        key.starts_with(keys::KEY_PREFIX) && key.len() == 68,
        "{key:?}"
    );

    let c = server::db::open_beside_server(&data.join("pommer.db")).unwrap();
    let stored: String = c
        .query_row(
            "SELECT key_hash FROM api_keys WHERE name = 'alice'",
            [],
            |r| r.get(0),
        )
        .unwrap();
    assert_eq!(stored, keys::hash(&key));

    let listed = server_cmd(&data, &["keys", "list"]);
    let text = stdout(&listed);
    assert!(
        text.starts_with("alice\tcli\t") && text.ends_with("active"),
        "{text}"
    );
    assert!(!text.contains(&key[4..]), "{text}");

    let again = server_cmd(&data, &["keys", "create", "alice"]);
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("exists"));
    let bad = server_cmd(&data, &["keys", "create", "no spaces"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("key name"));

    assert!(server_cmd(&data, &["keys", "revoke", "alice"])
        .status
        .success());
    assert!(stdout(&server_cmd(&data, &["keys", "list"])).contains("revoked at"));
    let twice = server_cmd(&data, &["keys", "revoke", "alice"]);
    assert_eq!(twice.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&twice.stderr).contains("no active key named"));
}

#[tokio::test]
async fn a_backup_is_taken_while_the_database_is_open_and_never_over_a_file() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let none = server_cmd(&data, &["backup", "x.db"]);
    assert_eq!(none.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&none.stderr).contains("no database"));

    std::fs::create_dir_all(&data).unwrap();
    // The database open as a running server holds it, with a match written.
    let db = server::db::Db::open(&data.join("pommer.db")).unwrap();
    let record = server::db::MatchRecord {
        id: "m1".into(),
        env: "PommeTeamCompetition-v0".into(),
        seed: 7,
        seats: vec!["static".into(); 4],
        source: "api".into(),
        room: None,
        status: "finished".into(),
        result: Some("Tie".into()),
        winners: Some(vec![]),
        rewards: Some(vec![-1; 4]),
        steps: Some(800),
        deadline_ms: 100,
        created_at_ms: 1,
        started_at_ms: Some(1),
        finished_at_ms: Some(2),
        timings: None,
        owner: Some("key:alice".into()),
    };
    db.upsert_match(record.clone()).await.unwrap();

    let copy = dir.path().join("copy.db");
    let copy_arg = copy.display().to_string();
    let made = server_cmd(&data, &["backup", &copy_arg]);
    assert!(made.status.success(), "{made:?}");
    // The copy is a whole database of its own: opened alone, it has the match.
    let restored = tempfile::tempdir().unwrap();
    std::fs::copy(&copy, restored.path().join("pommer.db")).unwrap();
    let back = server::db::Db::open(&restored.path().join("pommer.db")).unwrap();
    assert_eq!(back.get_match("m1").await.unwrap(), Some(record));

    let again = server_cmd(&data, &["backup", &copy_arg]);
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("exists"));
    drop(db);
}
