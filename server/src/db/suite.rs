//! The storage tests, each run on both backends: a SQLite file in a temporary directory
//! and a fresh database in the PostgreSQL test cluster (`POMMER_TEST_POSTGRES`, started by
//! `tools/pg.sh`; without it the PostgreSQL half fails, it never skips).

use super::*;
use crate::ladder::check::{check, Checked};

/// A fresh database location of each backend, with the directory that holds the file.
async fn fresh(pg: bool) -> (tempfile::TempDir, Location) {
    let dir = tempfile::tempdir().unwrap();
    let at = if pg {
        let url = postgres::scratch_database(&postgres::test_admin_url())
            .await
            .expect("a scratch PostgreSQL database");
        Location::Postgres(url)
    } else {
        Location::Sqlite(dir.path().join("pommer.db"))
    };
    (dir, at)
}

/// Generates `NAME::sqlite` and `NAME::postgres` from `async fn NAME(pg: bool)`.
macro_rules! both {
    ($(async fn $name:ident($pg:ident: bool) $body:block)*) => {$(
        mod $name {
            use super::*;
            async fn body($pg: bool) $body
            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn sqlite() {
                body(false).await
            }
            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn postgres() {
                body(true).await
            }
        }
    )*};
}

fn sample(id: &str, created: i64) -> MatchRecord {
    MatchRecord {
        id: id.into(),
        env: "PommeTeamCompetition-v0".into(),
        seed: u64::MAX,
        seats: vec!["simple".into(), "remote".into()],
        source: "api".into(),
        room: None,
        status: "running".into(),
        result: None,
        winners: None,
        rewards: None,
        steps: None,
        deadline_ms: 100,
        created_at_ms: created,
        started_at_ms: Some(created),
        finished_at_ms: None,
        timings: None,
        owner: Some("ip:10.0.0.1".into()),
    }
}

fn finished(at: i64, winners: Vec<u8>) -> Finished {
    Finished {
        result: if winners.is_empty() { "Tie" } else { "Win" }.into(),
        winners,
        rewards: vec![1, -1, 1, -1],
        steps: 10,
        finished_at_ms: at,
        timings: serde_json::json!({"wall_ms": 1.5}),
        replay_json: "{\"x\":1}".into(),
    }
}

fn rated(a: &str, b: &str, score0: f64) -> Rated {
    Rated {
        sides: [a.into(), b.into()],
        score0,
        rate: |before, s| {
            // Any pure rule will do for storage: the winner gains, uncertainty shrinks.
            let d = (s - 0.5) * 2.0;
            [
                Standing {
                    rating: before[0].rating + d,
                    uncertainty: before[0].uncertainty * 0.9,
                },
                Standing {
                    rating: before[1].rating - d,
                    uncertainty: before[1].uncertainty * 0.9,
                },
            ]
        },
    }
}

fn hosted(name: &str) -> NewHosted {
    NewHosted {
        name: name.into(),
        agent: name.into(),
        version: "1".into(),
    }
}

/// A ladder match of `a` (side 0) against `b`: booked, written running, finished.
async fn play(db: &Db, id: &str, a: &str, b: &str, score0: f64, at: i64) {
    assert!(db.book(id, &[a.into(), b.into()]).await.unwrap(), "{id}");
    let m = MatchRecord {
        source: "ladder".into(),
        ..sample(id, at)
    };
    db.upsert_match(m).await.unwrap();
    let winners = if score0 == 1.0 { vec![0, 2] } else { vec![] };
    db.finish_match(id, finished(at, winners), Some(rated(a, b, score0)))
        .await
        .unwrap();
}

both! {
    async fn processes_opening_a_new_database_at_once_make_its_schema_once(pg: bool) {
        // A server and `server check-ladder` (or a second replica) starting together: each
        // reads the schema version and migrates; a version read outside the migration's
        // write lock made the slower one fail with "table matches already exists".
        const AT_ONCE: usize = 8;
        for round in 0..20 {
            let (_dir, at) = fresh(pg).await;
            let start = std::sync::Arc::new(tokio::sync::Barrier::new(AT_ONCE));
            let opens: Vec<_> = (0..AT_ONCE)
                .map(|i| {
                    let (at, start) = (at.clone(), start.clone());
                    tokio::spawn(async move {
                        start.wait().await;
                        Db::open(&at, &format!("r{i}")).await
                    })
                })
                .collect();
            for open in opens {
                let db = open.await.unwrap().unwrap_or_else(|e| panic!("round {round}: {e:#}"));
                assert!(db.list_matches(10, 0).await.unwrap().is_empty());
                db.close().await.unwrap();
            }
        }
    }

    async fn matches_and_replays_survive_a_reopen_and_what_ran_is_aborted(pg: bool) {
        let (_dir, at) = fresh(pg).await;
        {
            let db = Db::open(&at, "r1").await.unwrap();
            db.upsert_match(sample("a", 1)).await.unwrap();
            db.upsert_match(sample("b", 2)).await.unwrap();
            db.upsert_match(MatchRecord { status: "waiting".into(), ..sample("w", 3) })
                .await
                .unwrap();
            db.finish_match("a", finished(3, vec![0, 2]), None).await.unwrap();
            let list = db.list_matches(10, 0).await.unwrap();
            let ids: Vec<&str> = list.iter().map(|m| m.id.as_str()).collect();
            assert_eq!(ids, ["w", "b", "a"]);
            assert_eq!(db.list_matches(1, 1).await.unwrap()[0].id, "b");
            assert_eq!(list[2].seed, u64::MAX, "a u64 seed round-trips");
            assert_eq!(list[2].rewards, Some(vec![1, -1, 1, -1]));
            assert_eq!(list[2].timings, Some(serde_json::json!({"wall_ms": 1.5})));
            db.close().await.unwrap();
            assert!(db.get_match("a").await.is_err(), "closed");
        }
        let db = Db::open(&at, "r1").await.unwrap();
        let a = db.get_match("a").await.unwrap().unwrap();
        assert_eq!(a.status, "finished");
        assert_eq!(a.winners, Some(vec![0, 2]));
        // The owner is stored whole and shown by name only.
        assert_eq!(a.owner.as_deref(), Some("ip:10.0.0.1"));
        assert_eq!(serde_json::to_value(&a).unwrap()["owner"], "anonymous");
        let status = |m: Option<MatchRecord>| m.map(|m| m.status);
        assert_eq!(status(db.get_match("b").await.unwrap()).as_deref(), Some("aborted"));
        assert_eq!(status(db.get_match("w").await.unwrap()).as_deref(), Some("expired"));
        assert!(db.has_match("a").await.unwrap() && !db.has_match("zz").await.unwrap());
        assert_eq!(db.get_replay("a").await.unwrap().as_deref(), Some("{\"x\":1}"));
        assert_eq!(db.get_replay("b").await.unwrap(), None);
        // A kept result's row is written only if missing; a second finish replaces the
        // replay rather than failing.
        db.ensure_match(sample("a", 9)).await.unwrap();
        assert_eq!(status(db.get_match("a").await.unwrap()).as_deref(), Some("finished"));
        db.ensure_match(sample("k", 9)).await.unwrap();
        db.finish_match("k", finished(10, vec![]), None).await.unwrap();
        db.finish_match("k", finished(11, vec![]), None).await.unwrap();
        assert_eq!(db.get_match("k").await.unwrap().unwrap().finished_at_ms, Some(11));
        db.close().await.unwrap();
    }

    async fn old_expired_matches_are_purged_and_nothing_else(pg: bool) {
        let (_dir, at) = fresh(pg).await;
        let db = Db::open(&at, "r1").await.unwrap();
        let with = |id: &str, created: i64, status: &str| MatchRecord {
            status: status.into(),
            ..sample(id, created)
        };
        db.upsert_match(with("old", 3, "expired")).await.unwrap();
        db.upsert_match(with("new", 100, "expired")).await.unwrap();
        db.upsert_match(with("done", 1, "running")).await.unwrap();
        db.finish_match("done", finished(2, vec![]), None).await.unwrap();
        assert_eq!(db.purge_expired(50).await.unwrap(), 1, "only old");
        let left: Vec<String> =
            db.list_matches(10, 0).await.unwrap().into_iter().map(|m| m.id).collect();
        assert_eq!(left, ["new", "done"]);
        db.close().await.unwrap();
    }

    async fn ladder_results_move_ratings_and_pass_the_check(pg: bool) {
        let (_dir, at) = fresh(pg).await;
        let db = Db::open(&at, "r1").await.unwrap();
        let initial = crate::ladder::initial();
        db.ensure_hosted(vec![hosted("a"), hosted("a")], initial).await.unwrap();
        db.ensure_hosted(vec![hosted("a")], initial).await.unwrap();
        assert_eq!(db.add_remote("b", "hash", "key:k", 5, initial).await.unwrap(), Added::Added);
        assert_eq!(db.add_remote("b", "hash2", "key:k", 5, initial).await.unwrap(), Added::Taken);
        assert_eq!(db.add_remote("a", "hash3", "key:k", 5, initial).await.unwrap(), Added::Taken);
        assert_eq!(db.add_remote("c", "hash4", "key:k", 1, initial).await.unwrap(), Added::OverLimit);
        assert_eq!(db.token_hashes().await.unwrap(), [("hash".into(), "b".into())]);
        for (i, score0) in [1.0, 1.0, 0.5].into_iter().enumerate() {
            play(&db, &format!("m{i}"), "a", "b", score0, i as i64 + 1).await;
        }
        let snap = db.ladder_snapshot().await.unwrap();
        assert_eq!(check(&snap), Ok(Checked { entrants: 2, matches: 3 }));
        let all = db.entrants().await.unwrap();
        assert_eq!(all[0].name, "a", "best score first");
        assert_eq!((all[0].games, all[0].wins, all[0].ties), (3, 2, 1));
        assert_eq!((all[1].losses, all[1].ties), (2, 1));
        assert_eq!(all[1].owner.as_deref(), Some("key:k"));
        let (b, history) = db.entrant("b", 10).await.unwrap().unwrap();
        assert_eq!(b.games, 3);
        let outcomes: Vec<&str> = history.iter().map(|h| h.outcome.as_str()).collect();
        assert_eq!(outcomes, ["tie", "loss", "loss"], "most recent first");
        assert_eq!(history[0].replay, "/replays/m2");
        assert_eq!(history[0].steps, Some(10));
        assert_eq!(db.entrant("nobody", 10).await.unwrap(), None);
        let board = db.leaderboard(2).await.unwrap();
        assert_eq!(board.matches, 3);
        let recent: Vec<&str> = board.recent.iter().map(|r| r.result.as_str()).collect();
        assert_eq!(recent, ["tie", "side0"]);
        assert_eq!(board.recent[0].sides, ["a".to_string(), "b".to_string()]);
        db.close().await.unwrap();
    }

    async fn the_check_catches_a_rating_without_a_result_and_a_match_without_results(pg: bool) {
        let (_dir, at) = fresh(pg).await;
        let db = Db::open(&at, "r1").await.unwrap();
        let initial = crate::ladder::initial();
        db.ensure_hosted(vec![hosted("a"), hosted("b")], initial).await.unwrap();
        play(&db, "m0", "a", "b", 1.0, 1).await;
        let mut snap = db.ladder_snapshot().await.unwrap();
        assert!(check(&snap).is_ok());
        let a = snap.entrants.iter_mut().find(|e| e.name == "a").unwrap();
        a.rating += 1.0;
        assert!(check(&snap).unwrap_err().contains("entrant a"));
        db.upsert_match(MatchRecord { source: "ladder".into(), ..sample("x", 5) })
            .await
            .unwrap();
        db.finish_match("x", finished(6, vec![]), None).await.unwrap();
        let snap = db.ladder_snapshot().await.unwrap();
        assert!(check(&snap).unwrap_err().contains("match x"), "{:?}", check(&snap));
        db.close().await.unwrap();
    }

    async fn an_entrant_is_booked_for_one_match_at_a_time_until_it_ends(pg: bool) {
        let (_dir, at) = fresh(pg).await;
        let db = Db::open(&at, "r1").await.unwrap();
        let other = Db::open(&at, "r2").await.unwrap();
        let initial = crate::ladder::initial();
        db.ensure_hosted(vec![hosted("a"), hosted("b"), hosted("c")], initial)
            .await
            .unwrap();
        let ab = ["a".to_string(), "b".to_string()];
        let bc = ["b".to_string(), "c".to_string()];
        assert!(db.book("m1", &ab).await.unwrap());
        assert!(!other.book("m2", &bc).await.unwrap(), "b is booked");
        assert_eq!(db.booked().await.unwrap().len(), 2, "all or none: c is free");
        db.upsert_match(MatchRecord { source: "ladder".into(), ..sample("m1", 1) })
            .await
            .unwrap();
        db.finish_match("m1", finished(2, vec![0, 2]), Some(rated("a", "b", 1.0)))
            .await
            .unwrap();
        assert!(db.booked().await.unwrap().is_empty(), "freed with the result");
        assert!(other.book("m2", &bc).await.unwrap());
        other.set_status("m2", "aborted").await.unwrap();
        assert!(db.booked().await.unwrap().is_empty(), "freed by an abort");
        // What a replica held when it stopped is freed when it starts again.
        assert!(other.book("m3", &bc).await.unwrap());
        let other = Db::open(&at, "r2").await.unwrap();
        assert!(other.booked().await.unwrap().is_empty());
        db.close().await.unwrap();
        other.close().await.unwrap();
    }

    async fn keys_are_found_by_hash_and_revoked(pg: bool) {
        let (_dir, at) = fresh(pg).await;
        let db = Db::open(&at, "r1").await.unwrap();
        assert!(db.insert_key("alice", "h1", "cli").await.unwrap());
        assert!(!db.insert_key("alice", "h2", "admin").await.unwrap(), "taken");
        assert_eq!(db.key_name("h1").await.unwrap().as_deref(), Some("alice"));
        assert!(db.key_permissions("alice").await.unwrap().is_empty());
        let http = vec!["http_seats".to_string()];
        assert!(db.set_key_permissions("alice", &http).await.unwrap());
        assert_eq!(db.key_permissions("alice").await.unwrap(), http);
        assert_eq!(db.list_keys().await.unwrap()[0].permissions, http);
        assert!(!db.set_key_permissions("bob", &http).await.unwrap(), "no such key");
        assert!(db.revoke_key("alice").await.unwrap());
        assert!(
            db.key_permissions("alice").await.unwrap().is_empty(),
            "a revoked key has no rights"
        );
        assert!(!db.set_key_permissions("alice", &http).await.unwrap(), "revoked");
        assert!(!db.revoke_key("alice").await.unwrap(), "already revoked");
        assert_eq!(db.key_name("h1").await.unwrap(), None);
        let keys = db.list_keys().await.unwrap();
        assert_eq!((keys.len(), keys[0].origin.as_str()), (1, "cli"));
        assert!(keys[0].revoked_at_ms.is_some());
        db.close().await.unwrap();
    }
}

#[tokio::test]
async fn a_size_cap_fails_sqlite_writes_whole_and_lifting_it_lets_them_through() {
    let (_dir, at) = fresh(false).await;
    let db = Db::open(&at, "r1").await.unwrap();
    db.upsert_match(sample("running", 2)).await.unwrap();
    let cap = db.set_max_bytes(Some(0)).await.unwrap();
    assert!(cap > 0, "never below the file's size");
    let big = Finished {
        replay_json: "x".repeat(1 << 20),
        ..finished(200, vec![])
    };
    let refused = db
        .finish_match("running", big.clone(), None)
        .await
        .unwrap_err();
    assert!(format!("{refused:#}").contains("full"), "{refused:#}");
    let status = db.get_match("running").await.unwrap().unwrap().status;
    assert_eq!(status, "running", "nothing of it was written");
    assert!(db.set_max_bytes(None).await.unwrap() > cap << 10);
    db.finish_match("running", big, None).await.unwrap();
    let status = db.get_match("running").await.unwrap().unwrap().status;
    assert_eq!(status, "finished");
}

#[tokio::test]
async fn a_newer_schema_is_refused_on_both_backends() {
    for pg in [false, true] {
        let (_dir, at) = fresh(pg).await;
        let db = Db::open(&at, "r1").await.unwrap();
        let newer = match &db.backend {
            Backend::Sqlite(b) => b.execute("PRAGMA user_version = 999").await,
            Backend::Postgres(b) => b.execute("UPDATE schema_version SET version = 999").await,
        };
        newer.unwrap();
        db.close().await.unwrap();
        let refused = Db::open(&at, "r1").await.err().expect("refused");
        assert!(
            format!("{refused:#}").contains("newer than this server's"),
            "{refused:#}"
        );
    }
}
