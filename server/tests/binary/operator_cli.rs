//! The server's commands that work on a data directory, as an operator runs them (the real
//! binary, `CARGO_BIN_EXE_server`):
//! - `server keys create|list|revoke`, on SQLite and on PostgreSQL (`--database`): the key
//!   is printed once, the database keeps only its hash, the listing never shows it,
//!   revoking twice is an error, and a bad name is refused with a message and exit
//!   status 2;
//! - `server backup PATH`: a copy of the database taken while it is open and being written
//!   (in WAL mode, as a running server has it), holding what was committed; never over an
//!   existing file.

use server::access::keys;
use server::db::{Db, Location};
use std::path::Path;
use std::process::{Command, Output};

fn server_cmd(data: &Path, args: &[&str]) -> Output {
    server_on(data, None, args)
}

/// The server binary with `args`, on `--data-dir data` and `--database at` if given.
fn server_on(data: &Path, at: Option<&Location>, args: &[&str]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_server"));
    c.args(args).arg("--data-dir").arg(data);
    if let Some(at) = at {
        let url = match at {
            Location::Sqlite(p) => format!("sqlite://{}", p.display()),
            Location::Postgres(url) => url.clone(),
        };
        c.arg("--database").arg(url);
    }
    c.env("RUST_LOG", "warn")
        .output()
        .expect("the server binary runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).trim().to_string()
}

/// The keys commands on the database at `at`.
async fn keys_offline(at: Location, data: &Path) {
    let made = server_on(data, Some(&at), &["keys", "create", "alice"]);
    assert!(made.status.success(), "{made:?}");
    let key = stdout(&made);
    assert!(
        key.starts_with(keys::KEY_PREFIX) && key.len() == 68,
        "{key:?}"
    );

    // Only its hash is stored: found by the hash, not by the key.
    let db = Db::open_beside_server(&at).await.unwrap();
    assert_eq!(
        db.key_name(&keys::hash(&key)).await.unwrap().as_deref(),
        Some("alice")
    );
    assert_eq!(db.key_name(&key).await.unwrap(), None);
    db.close().await.unwrap();

    let listed = server_on(data, Some(&at), &["keys", "list"]);
    let text = stdout(&listed);
    assert!(
        text.starts_with("alice\tcli\t") && text.ends_with("active"),
        "{text}"
    );
    assert!(!text.contains(&key[4..]), "{text}");

    let again = server_on(data, Some(&at), &["keys", "create", "alice"]);
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("exists"));
    let bad = server_on(data, Some(&at), &["keys", "create", "no spaces"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("key name"));

    assert!(server_on(data, Some(&at), &["keys", "revoke", "alice"])
        .status
        .success());
    assert!(stdout(&server_on(data, Some(&at), &["keys", "list"])).contains("revoked at"));
    let twice = server_on(data, Some(&at), &["keys", "revoke", "alice"]);
    assert_eq!(twice.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&twice.stderr).contains("no active key named"));
}

#[tokio::test]
async fn keys_are_made_listed_and_revoked_offline_on_sqlite() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    keys_offline(Location::Sqlite(data.join("pommer.db")), &data).await;
}

#[tokio::test]
async fn keys_are_made_listed_and_revoked_offline_on_postgres() {
    let dir = tempfile::tempdir().unwrap();
    let admin = server::db::postgres::test_admin_url();
    let url = server::db::postgres::scratch_database(&admin)
        .await
        .unwrap();
    keys_offline(Location::Postgres(url), &dir.path().join("data")).await;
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
    let at = Location::Sqlite(data.join("pommer.db"));
    let db = Db::open(&at, "test").await.unwrap();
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
    let back = Location::Sqlite(restored.path().join("pommer.db"));
    let back = Db::open(&back, "test").await.unwrap();
    assert_eq!(back.get_match("m1").await.unwrap(), Some(record));

    let again = server_cmd(&data, &["backup", &copy_arg]);
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("exists"));
    drop(db);
}
