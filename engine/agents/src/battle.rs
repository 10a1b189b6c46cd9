//! Many games between named agents, in parallel, with the statistics `pommer battle`
//! prints: wins with confidence intervals, ties by kind, game length, suicides.

use crate::{registry, Agent};
use rules::action::Action;
use rules::config::MAX_AGENTS;
use rules::observation::Observation;
use rules::outcome::{GameResult, Outcome};
use rules::replay::Replay;
use rules::Game;
use serde::Serialize;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// How one game went.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct GameRecord {
    pub index: usize,
    pub steps: u32,
    pub result: GameResult,
    pub winners: Vec<u8>,
    /// Every agent dead at the end (a tie of this kind is "all dead", others are timeouts).
    pub all_dead: bool,
    /// Per seat: died in flames lit by its own bomb.
    pub suicides: Vec<bool>,
}

/// The seed of game `index` of a battle seeded with `seed` (SplitMix64 of both), so that a
/// game's board and agents do not depend on how games are spread over threads.
pub fn game_seed(seed: u64, index: usize) -> u64 {
    let mut z = seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Plays one game of `game` between `agents` (one per seat) from the board of `seed`; the
/// replay is recorded when asked for.
pub fn play_game(
    game: &Game,
    agents: &mut [Box<dyn Agent>],
    seed: u64,
    replay: Option<&mut Replay>,
) -> (GameRecord, Outcome) {
    let mut state = game.new_initial_state(seed);
    let n = game.num_agents();
    let mut obs: Vec<Observation> = (0..n)
        .map(|_| Observation::empty(state.board.size()))
        .collect();
    let mut suicides = vec![false; n];
    let mut replay = replay;
    for a in agents.iter_mut() {
        a.reset();
    }
    loop {
        let mut actions = [Action::Stop; MAX_AGENTS];
        let mut messages = [None; MAX_AGENTS];
        for seat in 0..n {
            if state.agents[seat].alive {
                state.observe_into(seat, &mut obs[seat]);
                let play = agents[seat].play(&obs[seat]);
                actions[seat] = play.action;
                messages[seat] = play.message;
            }
        }
        let radio = game.config().rules.game_type.has_radio();
        if radio {
            state.send(&messages);
        }
        let was_alive: [bool; MAX_AGENTS] = std::array::from_fn(|s| state.agents[s].alive);
        let outcome = state.step(&actions);
        for seat in 0..n {
            if was_alive[seat] && !state.agents[seat].alive {
                suicides[seat] = state.flame_owners(state.agents[seat].position) & (1 << seat) != 0;
            }
        }
        if let Some(r) = replay.as_deref_mut() {
            r.push(&actions[..n], radio.then_some(&messages[..n]));
        }
        if outcome.done {
            if let Some(r) = replay.as_deref_mut() {
                r.finish(&outcome);
            }
            let record = GameRecord {
                index: 0,
                steps: state.step_count,
                result: outcome.info.result,
                winners: outcome.info.winners.to_vec(),
                all_dead: state.alive_seats().next().is_none(),
                suicides,
            };
            return (record, outcome);
        }
    }
}

/// What to play.
#[derive(Debug, Clone)]
pub struct BattleSpec {
    pub game: Game,
    /// Agent name per seat (see [`registry::AGENTS`]).
    pub agents: Vec<String>,
    pub games: usize,
    pub seed: u64,
    pub threads: usize,
    /// Keep each game's replay.
    pub replays: bool,
    /// The agents' settings (`search`'s budget).
    pub options: registry::Options,
}

/// A proportion with its 95% Wilson score interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Rate {
    pub count: usize,
    pub rate: f64,
    pub low: f64,
    pub high: f64,
}

impl Rate {
    /// `count` out of `total`, with its 95% interval.
    pub fn of(count: usize, total: usize) -> Rate {
        if total == 0 {
            return Rate {
                count,
                rate: 0.0,
                low: 0.0,
                high: 0.0,
            };
        }
        let (n, p, z) = (
            total as f64,
            count as f64 / total as f64,
            1.959_963_984_540_054,
        );
        let denom = 1.0 + z * z / n;
        let center = (p + z * z / (2.0 * n)) / denom;
        let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / denom;
        Rate {
            count,
            rate: p,
            low: (center - half).max(0.0),
            high: (center + half).min(1.0),
        }
    }
}

/// The statistics of a battle.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub env: String,
    pub agents: Vec<String>,
    pub games: usize,
    /// Team games: team 0 (seats 0 and 2) and team 1; otherwise one entry per seat.
    pub sides: Vec<String>,
    pub wins: Vec<Rate>,
    pub ties: Rate,
    pub ties_timeout: usize,
    pub ties_all_dead: usize,
    pub mean_steps: f64,
    pub total_steps: u64,
    /// Per seat: games in which it died by its own bomb.
    pub suicides: Vec<usize>,
    pub seconds: f64,
    pub games_per_second: f64,
    pub steps_per_second: f64,
}

/// Plays the battle; `progress` is called with the number of games finished so far.
pub fn run(
    spec: &BattleSpec,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<(Summary, Vec<GameRecord>, Vec<Replay>), registry::UnknownAgent> {
    let n = spec.game.num_agents();
    for name in &spec.agents {
        registry::create(name, 0)?;
    }
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let records: Mutex<Vec<(GameRecord, Option<Replay>)>> =
        Mutex::new(Vec::with_capacity(spec.games));
    let start = std::time::Instant::now();
    std::thread::scope(|scope| {
        for _ in 0..spec.threads.max(1) {
            scope.spawn(|| loop {
                let index = next.fetch_add(1, Ordering::Relaxed);
                if index >= spec.games {
                    break;
                }
                let seed = game_seed(spec.seed, index);
                let mut agents: Vec<Box<dyn Agent>> = spec
                    .agents
                    .iter()
                    .enumerate()
                    .map(|(seat, name)| {
                        registry::create_with(name, game_seed(seed, seat + 1), spec.options)
                            .expect("checked above")
                    })
                    .collect();
                let mut replay = spec.replays.then(|| {
                    Replay::new(
                        spec.game.config(),
                        &spec.game.new_initial_state(seed),
                        spec.agents.clone(),
                    )
                });
                let (mut record, _) = play_game(&spec.game, &mut agents, seed, replay.as_mut());
                record.index = index;
                records
                    .lock()
                    .expect("no panics while holding it")
                    .push((record, replay));
                progress(done.fetch_add(1, Ordering::Relaxed) + 1);
            });
        }
    });
    let seconds = start.elapsed().as_secs_f64();
    let mut all = records.into_inner().expect("threads done");
    all.sort_by_key(|(r, _)| r.index);
    let (records, replays): (Vec<GameRecord>, Vec<Option<Replay>>) = all.into_iter().unzip();
    Ok((
        summarize(spec, n, &records, seconds),
        records,
        replays.into_iter().flatten().collect(),
    ))
}

fn summarize(spec: &BattleSpec, n: usize, records: &[GameRecord], seconds: f64) -> Summary {
    let games = records.len();
    let team = spec.game.config().rules.game_type.is_team();
    let sides: Vec<String> = if team {
        vec!["team 0 (seats 0, 2)".into(), "team 1 (seats 1, 3)".into()]
    } else {
        (0..n).map(|s| format!("seat {s}")).collect()
    };
    let wins = (0..sides.len())
        .map(|side| {
            Rate::of(
                records
                    .iter()
                    .filter(|r| r.winners.contains(&(side as u8)))
                    .count(),
                games,
            )
        })
        .collect();
    let ties: Vec<&GameRecord> = records
        .iter()
        .filter(|r| r.result == GameResult::Tie)
        .collect();
    let total_steps: u64 = records.iter().map(|r| r.steps as u64).sum();
    Summary {
        env: spec.game.config().env_id.clone(),
        agents: spec.agents.clone(),
        games,
        sides,
        wins,
        ties: Rate::of(ties.len(), games),
        ties_timeout: ties.iter().filter(|r| !r.all_dead).count(),
        ties_all_dead: ties.iter().filter(|r| r.all_dead).count(),
        mean_steps: if games == 0 {
            0.0
        } else {
            total_steps as f64 / games as f64
        },
        total_steps,
        suicides: (0..n)
            .map(|s| records.iter().filter(|r| r.suicides[s]).count())
            .collect(),
        seconds,
        games_per_second: games as f64 / seconds,
        steps_per_second: total_steps as f64 / seconds,
    }
}

impl Summary {
    /// The table `pommer battle` prints.
    pub fn table(&self) -> String {
        use std::fmt::Write;
        let mut out = String::new();
        let _ = writeln!(
            out,
            "{}: {} games, agents {}",
            self.env,
            self.games,
            self.agents.join(", ")
        );
        let _ = writeln!(
            out,
            "{:<26} {:>6} {:>7}   95% interval",
            "", "games", "rate"
        );
        let pct = |r: &Rate| {
            format!(
                "{:>6} {:>7.3}   [{:.3}, {:.3}]",
                r.count, r.rate, r.low, r.high
            )
        };
        for (side, r) in self.sides.iter().zip(&self.wins) {
            let _ = writeln!(out, "{:<26} {}", format!("wins {side}"), pct(r));
        }
        let _ = writeln!(out, "{:<26} {}", "ties", pct(&self.ties));
        let _ = writeln!(out, "{:<26} {:>6}", "  by timeout", self.ties_timeout);
        let _ = writeln!(out, "{:<26} {:>6}", "  all dead", self.ties_all_dead);
        let _ = writeln!(
            out,
            "mean game length           {:.1} steps",
            self.mean_steps
        );
        let suicides: Vec<String> = self
            .suicides
            .iter()
            .enumerate()
            .map(|(s, c)| format!("{s}: {c} ({})", self.agents[s]))
            .collect();
        let _ = writeln!(out, "suicides per seat          {}", suicides.join(", "));
        let _ = writeln!(
            out,
            "speed                      {:.1} games/s, {:.0} steps/s ({:.1} s)",
            self.games_per_second, self.steps_per_second, self.seconds
        );
        out
    }
}
