//! Speed of the WebSocket match protocol on loopback: matches of four remote clients that
//! answer every observation at once (Stop, so each match lasts its 800 steps).
//!
//!     cargo run --release -p integration --example ws_bench -- [--matches 1] [--games 3]
//!         [--server-threads 1] [--client-threads 1]
//!
//! `--matches` runs that many matches at once, `--games` after one another. Prints steps
//! per second (per match and in all) and, per step, the time from the server starting to
//! send the four observation frames to the arrival of the last answer (the server's
//! `remote_wait_ms`, of which `frames_mean` builds and hands over the frames), against the
//! client's own time (receipt of the frame to its answer sent, gunzip excluded). The server
//! and the clients run in this process on their own tokio runtimes and share the cores.
//! Also times building one observation frame (JSON and gzip) alone.

use futures_util::{SinkExt, StreamExt};
use rules::{Action, Config, Game, Observation};
use server::access::Client;
use server::arena::{Created, NewMatch, Seat};
use server::db::MatchRecord;
use server::{AppState, ServerConfig};
use std::io::Read;
use std::time::{Duration, Instant};
use tokio::runtime::Runtime;
use tokio_tungstenite::tungstenite::Message;

struct Args {
    matches: usize,
    games: usize,
    server_threads: usize,
    client_threads: usize,
}

fn args() -> Args {
    let mut a = Args {
        matches: 1,
        games: 3,
        server_threads: 1,
        client_threads: 1,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || -> usize {
            it.next()
                .and_then(|v| v.parse().ok())
                .unwrap_or_else(|| panic!("{flag} needs a number"))
        };
        match flag.as_str() {
            "--matches" => a.matches = value(),
            "--games" => a.games = value(),
            "--server-threads" => a.server_threads = value(),
            "--client-threads" => a.client_threads = value(),
            other => panic!("unknown flag {other}"),
        }
    }
    a
}

/// One client: joins `room`, answers each frame with Stop; returns (frames answered,
/// total own time).
async fn client(url: String, room: String) -> (u64, Duration) {
    let (mut ws, _) = tokio_tungstenite::connect_async_with_config(url.as_str(), None, true)
        .await
        .expect("connect");
    let join = format!(r#"{{"intent":3,"room":"{room}"}}"#);
    ws.send(Message::text(join)).await.expect("send");
    let mut player_id = String::new();
    let mut match_id = String::new();
    let (mut frames, mut own) = (0u64, Duration::ZERO);
    let mut text = String::new();
    while let Some(Ok(msg)) = ws.next().await {
        match msg {
            Message::Binary(b) => {
                text.clear();
                flate2::read::GzDecoder::new(&b[..])
                    .read_to_string(&mut text)
                    .expect("gzip");
                let t0 = Instant::now();
                if text.starts_with(r#"{"d":true"#) {
                    continue;
                }
                // The turn id is the last string of the frame: `"i":"xxxxx","d":false}`.
                let at = text.rfind(r#""i":""#).expect("turn id") + 5;
                let turn = &text[at..at + 5];
                let act = format!(
                    r#"{{"intent":5,"player_id":"{player_id}","act":0,"match_id":"{match_id}","turn_id":"{turn}"}}"#
                );
                ws.send(Message::text(act)).await.expect("send");
                own += t0.elapsed();
                frames += 1;
            }
            Message::Text(t) => {
                let v: serde_json::Value = serde_json::from_str(t.as_str()).expect("JSON");
                match v["intent"].as_i64() {
                    Some(13) => player_id = v["player_id"].as_str().unwrap().to_string(),
                    Some(4) => match_id = v["match_id"].as_str().unwrap().to_string(),
                    Some(6) => break,
                    _ => panic!("unexpected {t}"),
                }
            }
            _ => {}
        }
    }
    (frames, own)
}

fn main() {
    let a = args();
    let dir = tempfile::tempdir().expect("temp dir");
    let mut config = ServerConfig::for_tests(dir.path());
    config.max_matches = a.matches.max(1) * 2;
    let server_rt = runtime(a.server_threads);
    let client_rt = runtime(a.client_threads);
    let running = server_rt
        .block_on(server::app::start(config))
        .expect("server");
    let url = format!("ws://{}/", running.addr);

    time_one_frame(&mid_game_observation());

    let mut rows = Vec::new();
    let t_all = Instant::now();
    for _ in 0..a.games {
        rows.extend(play_batch(
            &server_rt,
            &client_rt,
            &running.state,
            &url,
            a.matches,
        ));
    }
    report(&a, &rows, t_all.elapsed().as_secs_f64());
    running.shutdown();
}

/// A multi-threaded tokio runtime with `threads` workers.
fn runtime(threads: usize) -> Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(threads)
        .enable_all()
        .build()
        .expect("runtime")
}

/// Seat 0's observation of a mid-game state of a SimpleAgent game.
fn mid_game_observation() -> Observation {
    let game = Game::new(Config::team()).unwrap();
    let mut st = game.new_initial_state(1);
    let mut agents: Vec<_> = (0..4)
        .map(|s| agents::registry::create("simple", s).unwrap())
        .collect();
    for _ in 0..60 {
        let mut acts = [Action::Stop; 4];
        for (s, ag) in agents.iter_mut().enumerate() {
            if st.agents[s].alive {
                acts[s] = ag.act(&st.observation(s));
            }
        }
        if st.step(&acts).done {
            break;
        }
    }
    st.observation(0)
}

/// Times building the observation frame of `obs` alone: its JSON, and JSON + gzip with a
/// new compressor each time and with a kept one (the gzip size shown is the mean of both).
fn time_one_frame(obs: &Observation) {
    let (json_us, json_bytes) =
        time_frames(|| server::ws::protocol::obs_frame_json(obs, "ab12c").len());
    let (frame_us, new_gz_bytes) =
        time_frames(|| server::ws::protocol::obs_frame(obs, "ab12c").len());
    let mut kept = server::ws::protocol::Gzip::default();
    let (kept_us, kept_gz_bytes) = time_frames(|| kept.obs_frame(obs, "ab12c").len());
    println!(
        "one observation frame: JSON {json_us:.1} µs ({} bytes); JSON + gzip {frame_us:.1} µs \
         with a new compressor, {kept_us:.1} µs with a kept one (as matches do) ({} bytes)",
        json_bytes / FRAMES_TIMED,
        (new_gz_bytes + kept_gz_bytes) / (2 * FRAMES_TIMED)
    );
}

/// How many frames [`time_frames`] builds.
const FRAMES_TIMED: usize = 20_000;

/// Builds [`FRAMES_TIMED`] frames with `frame` (which returns a frame's length): the mean
/// time per frame in µs, and the frames' bytes in all.
fn time_frames(mut frame: impl FnMut() -> usize) -> (f64, usize) {
    let t0 = Instant::now();
    let mut bytes = 0;
    for _ in 0..FRAMES_TIMED {
        bytes += frame();
    }
    (
        t0.elapsed().as_secs_f64() * 1e6 / FRAMES_TIMED as f64,
        bytes,
    )
}

/// One finished match of a batch.
struct Row {
    rec: MatchRecord,
    /// The batch's wall time, seconds.
    wall: f64,
    /// The batch's clients' own time per frame, ms.
    own_ms: f64,
}

/// One batch: `matches` matches of four remote clients at once, played to the end.
fn play_batch(
    server_rt: &Runtime,
    client_rt: &Runtime,
    state: &AppState,
    url: &str,
    matches: usize,
) -> Vec<Row> {
    let created: Vec<Created> = (0..matches)
        .map(|_| {
            server_rt
                .block_on(state.arena.create(NewMatch {
                    config: Config::team(),
                    seats: vec![Seat::Remote; 4],
                    seed: rand::random(),
                    deadline: Duration::from_secs(1),
                    pace: Duration::ZERO,
                    owner: Client::Admin,
                    quota: None,
                }))
                .expect("match")
        })
        .collect();
    let ids: Vec<String> = created.iter().map(|c| c.record.id.clone()).collect();
    let rooms: Vec<String> = created
        .iter()
        .flat_map(|c| {
            let id = &c.record.id;
            c.tokens.iter().map(move |(_, t)| format!("match:{id}:{t}"))
        })
        .collect();
    let t0 = Instant::now();
    let results = client_rt.block_on(play_clients(url, &rooms));
    let wall = t0.elapsed().as_secs_f64();
    let frames: u64 = results.iter().map(|r| r.0).sum();
    let own: f64 = results.iter().map(|r| r.1.as_secs_f64()).sum();
    let own_ms = own * 1e3 / frames.max(1) as f64;
    ids.iter()
        .map(|id| Row {
            rec: finished_record(server_rt, state, id),
            wall,
            own_ms,
        })
        .collect()
}

/// A client per seat room of `rooms`, all at once; each one's (frames answered, own time).
async fn play_clients(url: &str, rooms: &[String]) -> Vec<(u64, Duration)> {
    let mut tasks = Vec::new();
    for room in rooms {
        tasks.push(tokio::spawn(client(url.to_string(), room.clone())));
    }
    let mut out = Vec::new();
    for t in tasks {
        out.push(t.await.expect("client"));
    }
    out
}

/// Match `id`'s record once it is stored as finished (just before the clients hear of the
/// end, so it may not be yet).
fn finished_record(server_rt: &Runtime, state: &AppState, id: &str) -> MatchRecord {
    loop {
        let rec = server_rt
            .block_on(state.db.get_match(id))
            .expect("db")
            .expect("recorded");
        if rec.status == "finished" {
            return rec;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Prints each match's steps per second and per-step timings, then the steps per second
/// of all `rows`, played in `elapsed` seconds.
fn report(a: &Args, rows: &[Row], elapsed: f64) {
    println!(
        "{} match(es) at once x {} game(s), server threads {}, client threads {}",
        a.matches, a.games, a.server_threads, a.client_threads
    );
    for Row { rec, wall, own_ms } in rows {
        let t = rec.timings.as_ref().expect("timings");
        let w = &t["remote_wait_ms"];
        println!(
            "  match {}: {} steps, {:.0} steps/s; per step: frames sent to last answer mean {} ms \
             (p50 {}, p99 {}, of which building frames {} ms), client's own time {:.4} ms (batch wall {:.3} s)",
            rec.id,
            rec.steps.unwrap_or(0),
            t["steps_per_s"].as_f64().unwrap_or(0.0),
            w["mean"],
            w["p50"],
            w["p99"],
            w["frames_mean"],
            own_ms,
            wall
        );
    }
    let total_steps: u64 = rows.iter().map(|r| r.rec.steps.unwrap_or(0) as u64).sum();
    println!(
        "in all: {total_steps} steps in {elapsed:.2} s = {:.0} steps/s",
        total_steps as f64 / elapsed
    );
}
