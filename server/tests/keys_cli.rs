//! `server keys create|list|revoke` on a data directory, as an operator runs them (the
//! real binary, `CARGO_BIN_EXE_server`): the key is printed once, the database keeps only
//! its hash, the listing never shows it, revoking twice is an error, and a bad name is
//! refused with a message and exit status 2.

use server::access::keys;
use std::path::Path;
use std::process::{Command, Output};

fn keys_cmd(data: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_server"))
        .arg("keys")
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
    let made = keys_cmd(&data, &["create", "alice"]);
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

    let listed = keys_cmd(&data, &["list"]);
    let text = stdout(&listed);
    assert!(
        text.starts_with("alice\tcli\t") && text.ends_with("active"),
        "{text}"
    );
    assert!(!text.contains(&key[4..]), "{text}");

    let again = keys_cmd(&data, &["create", "alice"]);
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("exists"));
    let bad = keys_cmd(&data, &["create", "no spaces"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("key name"));

    assert!(keys_cmd(&data, &["revoke", "alice"]).status.success());
    assert!(stdout(&keys_cmd(&data, &["list"])).contains("revoked at"));
    let twice = keys_cmd(&data, &["revoke", "alice"]);
    assert_eq!(twice.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&twice.stderr).contains("no active key named"));
}
