//! `pommer`: the engine's command-line tool — play a game, check conformance with the
//! reference, measure speed.

use agents::battle::{self, BattleSpec};
use agents::conform::{replay_simple_agents, AgentTally};
use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use rand::{Rng, SeedableRng};
use rules::conform::{read_traces, replay, Tally};
use rules::{Action, Config, Game, Observation, State, ALL_ACTIONS, MAX_AGENTS};
use std::path::PathBuf;
use std::time::Instant;

/// `println!` that ends the program quietly when stdout is closed (`pommer ... | head`).
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write;
        if let Err(e) = writeln!(std::io::stdout(), $($t)*) {
            stdout_failed(e);
        }
    }};
}

/// `print!` with the same care as `say!`.
macro_rules! say_raw {
    ($($t:tt)*) => {{
        use std::io::Write;
        if let Err(e) = write!(std::io::stdout(), $($t)*) {
            stdout_failed(e);
        }
    }};
}

fn stdout_failed(e: std::io::Error) -> ! {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        std::process::exit(0);
    }
    eprintln!("error: cannot write to stdout: {e}");
    std::process::exit(2);
}

#[derive(Parser)]
#[command(
    name = "pommer",
    version,
    about = "Pommerman, exactly as the reference plays it"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Replay games recorded from the reference and compare every state, reward, done,
    /// info and observation. Exits 1 on the first mismatch of any game.
    Conform {
        /// Trace files (JSON Lines, `.gz` allowed).
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Check the recorded SimpleAgent decisions instead: drive our SimpleAgent with the
        /// observations and RNG seeds it was given and compare every action.
        #[arg(long)]
        agents: bool,
    },
    /// Play one game and print the board after every step.
    Play {
        /// team, ffa, 1v1 or radio (or a reference env id).
        #[arg(long, default_value = "team")]
        env: String,
        /// Seed of the board and of the agents' moves.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// What the agents do.
        #[arg(long, value_enum, default_value_t = Mover::Random)]
        agents: Mover,
        /// Print only the final board and result.
        #[arg(long)]
        quiet: bool,
    },
    /// Play many games between named agents and print wins, ties, lengths and suicides.
    Battle(BattleArgs),
    /// Print the reference's initial state for a seed, as the reference prints it.
    ///
    /// The state that `random.seed(N)` followed by `env.reset()` gives in the reference
    /// (CPython 3.8 to 3.10), written as `json.dumps(env.get_json_info())` writes it, byte
    /// for byte, on one line. The same line from the reference (its venv; it prints a line
    /// about rendering first, hence the tail):
    ///
    ///     python -c "import json, random, pommerman; from pommerman import agents; env = pommerman.make('PommeTeamCompetition-v0', [agents.RandomAgent() for _ in range(4)]); random.seed(7); env.reset(); print(json.dumps(env.get_json_info()))" | tail -n 1
    New {
        /// team, ffa, 1v1 or radio (or a reference env id).
        #[arg(long, default_value = "team")]
        env: String,
        /// The seed given to Python's `random.seed` (0 to 2**64 - 1).
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Measure steps per second of random-action games on one core.
    ///
    /// Then whole games of one agent kind in every seat (each step: every living seat
    /// observes and acts, then the step), for a quarter of `--steps`.
    Bench {
        #[arg(long, default_value = "team")]
        env: String,
        /// Steps to time per measurement.
        #[arg(long, default_value_t = 2_000_000)]
        steps: u64,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// The agent playing every seat of the whole games (`none`: no such row).
        #[arg(long, default_value = "simple")]
        agents: String,
    },
}

/// What `pommer battle` plays.
#[derive(clap::Args)]
struct BattleArgs {
    #[arg(long, default_value = "team")]
    env: String,
    /// Agent name per seat, comma-separated (static, random, simple, smart_simple,
    /// smart_simple_nobomb, talker, search).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "simple,simple,simple,simple"
    )]
    agents: Vec<String>,
    #[arg(long, default_value_t = 100)]
    games: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads (games are spread over them; results do not depend on it).
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Print the summary as JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Write each game's replay as `DIR/game-<index>.json`.
    #[arg(long)]
    replays: Option<PathBuf>,
    /// The `search` agent's budget per move, in milliseconds (at most 90).
    #[arg(long, default_value_t = agents::search::DEFAULT_SEARCH_MS)]
    search_ms: u32,
}

#[derive(Clone, Copy, ValueEnum)]
enum Mover {
    /// Uniform over the six actions.
    Random,
    /// Always Stop.
    Static,
}

fn main() {
    if let Err(e) = run(Cli::parse()) {
        eprintln!("error: {e:#}");
        std::process::exit(2);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Conform {
            files,
            agents: false,
        } => conform(&files),
        Command::Conform {
            files,
            agents: true,
        } => conform_agents(&files),
        Command::Play {
            env,
            seed,
            agents,
            quiet,
        } => play(&env, seed, agents, quiet),
        Command::Bench {
            env,
            steps,
            seed,
            agents,
        } => bench(&env, steps, seed, &agents),
        Command::New { env, seed } => new_game(&env, seed),
        Command::Battle(args) => battle(args),
    }
}

fn conform(files: &[PathBuf]) -> Result<()> {
    let mut total = Tally::default();
    let mut failed = false;
    for file in files {
        let traces = read_traces(file)?;
        let mut tally = Tally::default();
        for trace in &traces {
            let (t, result) = replay(trace);
            tally.add(&t);
            if let Err(m) = result {
                failed = true;
                say!("MISMATCH {m}");
            }
        }
        say!(
            "{}: {} games, {}/{} steps, {}/{} observations match",
            file.display(),
            tally.games,
            tally.steps_matched,
            tally.steps,
            tally.observations_matched,
            tally.observations
        );
        total.add(&tally);
    }
    say!(
        "conform: {}/{} steps, {}/{} observations match",
        total.steps_matched,
        total.steps,
        total.observations_matched,
        total.observations
    );
    if failed || !total.all_match() {
        std::process::exit(1);
    }
    Ok(())
}

fn battle(args: BattleArgs) -> Result<()> {
    let BattleArgs {
        env,
        agents,
        games,
        seed,
        threads,
        json,
        replays,
        search_ms,
    } = args;
    let env = env.as_str();
    let game = game(env)?;
    if agents.len() != game.num_agents() {
        bail!(
            "{} needs {} agents, --agents names {}",
            game.config().env_id,
            game.num_agents(),
            agents.len()
        );
    }
    if let Some(dir) = &replays {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let spec = BattleSpec {
        game,
        agents,
        games,
        seed,
        threads,
        replays: replays.is_some(),
        options: agents::registry::Options { search_ms },
    };
    let bar = indicatif::ProgressBar::new(games as u64).with_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} games  {per_sec}  eta {eta}")
            .expect("valid template"),
    );
    let (summary, _, replay_list) = battle::run(&spec, &|done| bar.set_position(done as u64))?;
    bar.finish_and_clear();
    if let Some(dir) = &replays {
        for (i, r) in replay_list.iter().enumerate() {
            let path = dir.join(format!("game-{i:06}.json"));
            std::fs::write(&path, serde_json::to_vec(r)?)
                .with_context(|| format!("cannot write {}", path.display()))?;
        }
    }
    if json {
        say!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        say_raw!("{}", summary.table());
    }
    Ok(())
}

fn conform_agents(files: &[PathBuf]) -> Result<()> {
    let mut total = AgentTally::default();
    for file in files {
        let mut tally = AgentTally::default();
        for trace in read_traces(file)? {
            tally.add(replay_simple_agents(&trace).map_err(anyhow::Error::msg)?);
        }
        for m in &tally.mismatches {
            say!("MISMATCH {m}");
        }
        say!(
            "{}: {}/{} SimpleAgent actions match",
            file.display(),
            tally.matched,
            tally.decisions
        );
        total.add(tally);
    }
    say!(
        "conform agents: {}/{} SimpleAgent actions match",
        total.matched,
        total.decisions
    );
    if !total.mismatches.is_empty() {
        std::process::exit(1);
    }
    Ok(())
}

fn game(env: &str) -> Result<Game> {
    let config: Config = env.parse()?;
    Game::new(config).map_err(anyhow::Error::msg)
}

/// `pommer new`: the reference's initial state for `seed` as `get_json_info()` JSON.
fn new_game(env: &str, seed: u64) -> Result<()> {
    let state = game(env)?
        .reference_initial_state(seed)
        .map_err(anyhow::Error::msg)?;
    say!("{}", state.to_json_info_string(&[]));
    Ok(())
}

fn play(env: &str, seed: u64, mover: Mover, quiet: bool) -> Result<()> {
    let game = game(env)?;
    let mut rng = rules::GameRng::seed_from_u64(seed);
    let mut state = game.new_initial_state_with(&mut rng);
    say!(
        "{} seed {seed}: {}",
        game.config().env_id,
        rules::render::LEGEND
    );
    if !quiet {
        say_raw!("{}", rules::render::render(&state));
    }
    loop {
        let mut actions = [Action::Stop; MAX_AGENTS];
        if let Mover::Random = mover {
            for a in actions.iter_mut().take(game.num_agents()) {
                *a = ALL_ACTIONS[rng.random_range(0..6)];
            }
        }
        let outcome = state.step(&actions);
        if !quiet {
            let names: Vec<&str> = actions[..game.num_agents()]
                .iter()
                .map(|a| a.name())
                .collect();
            say!("\nactions {}", names.join(" "));
            say_raw!("{}", rules::render::render(&state));
        }
        if outcome.done {
            if quiet {
                say_raw!("{}", rules::render::render(&state));
            }
            let winners: Vec<String> = outcome.info.winners.iter().map(u8::to_string).collect();
            say!(
                "\ndone after {} steps: {}{}  rewards {:?}",
                state.step_count,
                outcome.info.result.name(),
                if winners.is_empty() {
                    String::new()
                } else {
                    format!(" (winners {})", winners.join(", "))
                },
                outcome.rewards()
            );
            return Ok(());
        }
    }
}

/// Plays random-action games for `steps` steps; `observe` is called after every step. The
/// joint actions are drawn before the clock starts (a tape of them, cycled), so that the
/// rows time the engine rather than the generator.
fn time_steps(game: &Game, steps: u64, seed: u64, mut observe: impl FnMut(&State)) -> (f64, u64) {
    let mut rng = rules::GameRng::seed_from_u64(seed);
    let n = game.num_agents();
    const TAPE: usize = 1 << 16;
    let tape: Vec<[Action; MAX_AGENTS]> = (0..TAPE)
        .map(|_| {
            let bits: u32 = rng.random();
            // 8 bits per seat; the modulo bias (256 = 42*6 + 4) is irrelevant for a benchmark.
            std::array::from_fn(|seat| {
                if seat < n {
                    ALL_ACTIONS[((bits >> (8 * seat)) & 0xff) as usize % 6]
                } else {
                    Action::Stop
                }
            })
        })
        .collect();
    let mut state = game.new_initial_state_with(&mut rng);
    let mut games = 0u64;
    let start = Instant::now();
    for i in 0..steps as usize {
        // A power of two: the index is a mask, not a division.
        let outcome = state.step(&tape[i & (TAPE - 1)]);
        observe(&state);
        if outcome.done {
            games += 1;
            game.reset(&mut state, &mut rng);
        }
    }
    (start.elapsed().as_secs_f64(), games)
}

fn bench(env: &str, steps: u64, seed: u64, agent: &str) -> Result<()> {
    let game = game(env)?;
    if steps == 0 {
        bail!("--steps must be positive");
    }
    if agent != "none" && !agents::registry::known(agent) {
        bail!("unknown agent {agent:?}");
    }
    let n = game.num_agents();
    say!(
        "{}: random actions (drawn beforehand), one core, {steps} steps per row (new games included)",
        game.config().env_id
    );
    let report = |label: &str, secs: f64, steps: u64, games: u64| {
        say!(
            "{label:<46} {:>12.0} steps/s  {:>8.1} ns/step  ({games} games)",
            steps as f64 / secs,
            secs * 1e9 / steps as f64
        );
    };
    let boards = (steps / 20).max(1);
    let mut rng = rules::GameRng::seed_from_u64(seed);
    let start = Instant::now();
    let mut state = game.new_initial_state_with(&mut rng);
    for _ in 0..boards {
        game.reset(&mut state, &mut rng);
        std::hint::black_box(&state);
    }
    let secs = start.elapsed().as_secs_f64();
    say!(
        "{:<46} {:>12.0} games/s   {:>8.1} ns/game",
        "new game (board, items, agents)",
        boards as f64 / secs,
        secs * 1e9 / boards as f64
    );
    let (secs, games) = time_steps(&game, steps, seed, |_| {});
    report("step", secs, steps, games);

    let mut obs: Vec<Observation> = (0..n)
        .map(|_| Observation::empty(game.config().board_size))
        .collect();
    let (secs, games) = time_steps(&game, steps, seed, |s| s.observe_all(&mut obs));
    report("step + all observations (compact)", secs, steps, games);
    std::hint::black_box(&obs);

    let dense_steps = (steps / 20).max(1);
    let mut sink = 0u64;
    let (secs, games) = time_steps(&game, dense_steps, seed, |s| {
        s.observe_all(&mut obs);
        for o in &obs {
            sink += o.to_dense().bomb_life[0] as u64;
        }
    });
    report(
        "step + all observations + dense arrays",
        secs,
        dense_steps,
        games,
    );
    let json_steps = (steps / 200).max(1);
    let (secs, games) = time_steps(&game, json_steps, seed, |s| {
        s.observe_all(&mut obs);
        for o in &obs {
            sink += o.to_json().len() as u64;
        }
    });
    report(
        "step + all observations as reference JSON",
        secs,
        json_steps,
        games,
    );
    std::hint::black_box(sink);
    if agent != "none" {
        let (secs, played, games) = time_games(&game, agent, (steps / 4).max(1), seed)?;
        report(
            &format!("whole games, {n} x {agent} (observe, act, step)"),
            secs,
            played,
            games,
        );
    }
    Ok(())
}

/// Plays whole games of `agent` in every seat, seeded as `pommer battle` seeds them, until
/// at least `steps` steps; returns the seconds, the steps and the games.
fn time_games(game: &Game, agent: &str, steps: u64, seed: u64) -> Result<(f64, u64, u64)> {
    let (mut played, mut games) = (0u64, 0u64);
    let start = Instant::now();
    while played < steps {
        let game_seed = battle::game_seed(seed, games as usize);
        let mut seats = (0..game.num_agents())
            .map(|seat| agents::registry::create(agent, battle::game_seed(game_seed, seat + 1)))
            .collect::<Result<Vec<_>, _>>()?;
        played += battle::play_game(game, &mut seats, game_seed, None).0.steps as u64;
        games += 1;
    }
    Ok((start.elapsed().as_secs_f64(), played, games))
}
