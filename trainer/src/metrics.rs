//! A run's `metrics.jsonl` read back: the game and update lines that `trainer plot` draws,
//! and `trainer winrates`, the table of training win rates per opponent in bins of games
//! (how a curriculum's progress against each opponent is read off a run, live or finished).
//!
//! Reading is streamed line by line; a malformed line is an error naming the file and the
//! line, except an unterminated last line (a live run writing it), which is skipped.

use anyhow::{bail, Context};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::io::BufRead;
use std::path::Path;

/// One `"kind":"game"` line: the fields the plots and tables use (names as
/// `rollout::GameSummary`).
#[derive(Clone, Debug, Deserialize)]
pub struct Game {
    /// The game's index in the RL phase (warm-up included), from 0.
    pub index: u64,
    /// The curriculum phase it was played in (`warmup`, `phase1`, ...).
    pub phase: String,
    /// The opponent kind (`static`, `smart_simple`, ...).
    pub opponent: String,
    /// `win`, `loss` or `tie`, for the learning team.
    pub result: String,
    /// Steps.
    pub length: f64,
    /// The environment's reward to the learning team at the game's end.
    pub env_reward: f64,
    /// R of Eq. 1.
    pub total_reward: f64,
    /// T of Eq. 1 (the tracking module's rewards).
    pub intermediate_reward: f64,
    /// The exploration part of T (mean over both learning seats).
    pub explore_reward: f64,
}

/// One `"kind":"update"` line (names as `ppo::UpdateStats`, plus `games` from `run.rs`);
/// `null` (how serde_json writes a NaN) is a missing point.
#[derive(Clone, Debug, Deserialize)]
pub struct Update {
    /// RL games played when the update ran.
    pub games: u64,
    /// A warm-up update: the policy was frozen, its statistics are placeholders (0).
    #[serde(default)]
    pub value_only: bool,
    /// The clipped surrogate loss.
    pub policy_loss: Option<f64>,
    /// The value network's loss.
    pub value_loss: Option<f64>,
    /// Mean entropy of the played distribution.
    pub entropy: Option<f64>,
    /// Approximate KL between the old and the updated policy.
    pub approx_kl: Option<f64>,
}

/// A run's metrics, games in index order.
#[derive(Clone, Debug)]
pub struct Run {
    /// The run directory's name (a plot's legend, a table's title).
    pub name: String,
    /// Game lines, by index.
    pub games: Vec<Game>,
    /// Update lines, by games played.
    pub updates: Vec<Update>,
}

impl Run {
    /// Where each phase starts: (game index, phase name), the first phase included.
    pub fn phase_starts(&self) -> Vec<(f64, &str)> {
        let mut starts: Vec<(f64, &str)> = Vec::new();
        for g in &self.games {
            if starts.last().is_none_or(|&(_, p)| p != g.phase) {
                starts.push((g.index as f64, &g.phase));
            }
        }
        starts
    }
}

/// Reads `dir/metrics.jsonl` line by line, keeping game and update lines.
///
/// Runs that are still going can be read: the file is only appended to.
///
/// A line that is not a JSON object with a string `kind`, or a game/update line without the
/// fields above, is an error naming the file and the line number. Blank lines and other kinds
/// (`checkpoint`) are skipped. A last line with no newline that does not parse is taken as
/// still being written by a live run and ignored.
pub fn read(dir: &Path) -> anyhow::Result<Run> {
    let path = dir.join("metrics.jsonl");
    let file = std::fs::File::open(&path).with_context(|| format!("opening {}", path.display()))?;
    let mut reader = std::io::BufReader::new(file);
    let (mut games, mut updates) = (Vec::new(), Vec::new());
    let mut line = String::new();
    let mut number = 0usize;
    loop {
        line.clear();
        number += 1;
        let read = reader
            .read_line(&mut line)
            .with_context(|| format!("{}: line {number}: reading", path.display()))?;
        if read == 0 {
            break;
        }
        let text = line.trim();
        if text.is_empty() {
            continue;
        }
        let value: serde_json::Value = match serde_json::from_str(text) {
            Ok(v) => v,
            Err(_) if !line.ends_with('\n') => break,
            Err(e) => bail!("{}: line {number}: not valid JSON: {e}", path.display()),
        };
        let kind = value
            .get("kind")
            .and_then(|k| k.as_str())
            .map(str::to_owned);
        let what = |e: serde_json::Error, kind: &str| {
            anyhow::anyhow!("{}: line {number}: bad {kind} line: {e}", path.display())
        };
        match kind.as_deref() {
            Some("game") => {
                games.push(serde_json::from_value::<Game>(value).map_err(|e| what(e, "game"))?)
            }
            Some("update") => updates
                .push(serde_json::from_value::<Update>(value).map_err(|e| what(e, "update"))?),
            Some(_) => {}
            None => bail!(
                "{}: line {number}: not a JSON object with a string \"kind\"",
                path.display()
            ),
        }
    }
    if games.is_empty() {
        bail!(
            "{}: no game lines (has the run reached its RL phase yet?)",
            path.display()
        );
    }
    games.sort_by_key(|g| g.index);
    updates.sort_by_key(|u| u.games);
    Ok(Run {
        name: run_name(dir),
        games,
        updates,
    })
}

/// The run directory's own name (`runs/agent0` → `agent0`; `.` → the current folder's name).
fn run_name(dir: &Path) -> String {
    dir.file_name()
        .map(|n| n.to_owned())
        .or_else(|| dir.canonicalize().ok()?.file_name().map(|n| n.to_owned()))
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| dir.display().to_string())
}

/// Wins and games against one opponent in one bin.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Tally {
    /// Games the learning team won.
    pub wins: u64,
    /// Games played.
    pub games: u64,
}

impl Tally {
    fn add(&mut self, won: bool) {
        self.games += 1;
        self.wins += u64::from(won);
    }

    /// The cell of a table: win rate and games, or a dash for no games.
    fn cell(self) -> String {
        if self.games == 0 {
            "–".to_string()
        } else {
            format!(
                "{:.3} ({})",
                self.wins as f64 / self.games as f64,
                self.games
            )
        }
    }
}

/// One bin of [`win_rates`]: games `start .. start + every`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WinBin {
    /// The first game index of the bin.
    pub start: u64,
    /// Per opponent, in the order of [`WinRates::opponents`].
    pub by_opponent: Vec<Tally>,
    /// All opponents together.
    pub all: Tally,
}

/// The opponents a run played, the paper's four first (in its order), others after by name.
pub fn opponent_order(run: &Run) -> Vec<String> {
    let mut seen: Vec<String> = run
        .games
        .iter()
        .map(|g| g.opponent.clone())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    let rank = |o: &str| {
        crate::curriculum::PAPER_OPPONENTS
            .iter()
            .position(|p| *p == o)
            .unwrap_or(usize::MAX)
    };
    seen.sort_by_key(|o| rank(o)); // stable: the others stay sorted by name
    seen
}

/// [`win_rates`]: the opponents (a table's columns) and the bins (its rows).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WinRates {
    /// The opponents, in [`opponent_order`].
    pub opponents: Vec<String>,
    /// The bins in game order.
    pub bins: Vec<WinBin>,
}

/// Training win rates per opponent, in bins of `every` games by game index (the last bin
/// may be partial; bins with no games are left out).
///
/// # Errors
/// If `every` is 0.
pub fn win_rates(run: &Run, every: u64) -> anyhow::Result<WinRates> {
    if every == 0 {
        bail!("the bin size must be at least 1 game");
    }
    let order = opponent_order(run);
    let mut bins: BTreeMap<u64, WinBin> = BTreeMap::new();
    for g in &run.games {
        let start = g.index / every * every;
        let bin = bins.entry(start).or_insert_with(|| WinBin {
            start,
            by_opponent: vec![Tally::default(); order.len()],
            all: Tally::default(),
        });
        let k = order
            .iter()
            .position(|o| *o == g.opponent)
            .expect("in order");
        let won = g.result == "win";
        bin.by_opponent[k].add(won);
        bin.all.add(won);
    }
    Ok(WinRates {
        opponents: order,
        bins: bins.into_values().collect(),
    })
}

/// [`win_rates`] as a Markdown section: the run's name, then one row per bin with each
/// opponent's win rate and games in parentheses.
pub fn win_table(run: &Run, every: u64) -> anyhow::Result<String> {
    use std::fmt::Write;
    let rates = win_rates(run, every)?;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}: training win rate per opponent (games in parentheses), by {every} games\n",
        run.name
    );
    let _ = writeln!(s, "| games | {} | all |", rates.opponents.join(" | "));
    let _ = writeln!(s, "|---|{}---|", "---|".repeat(rates.opponents.len()));
    for b in &rates.bins {
        let last = b.start + every - 1;
        let cells: Vec<String> = b.by_opponent.iter().map(|t| t.cell()).collect();
        let _ = writeln!(
            s,
            "| {}–{} | {} | {} |",
            b.start,
            last,
            cells.join(" | "),
            b.all.cell()
        );
    }
    Ok(s)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A synthetic run: `games` game lines in two phases ("warmup" then "phase1"), an
    /// update line every 16 games (value-only in the warm-up; one with a NaN written as
    /// null) and a checkpoint line.
    pub(crate) fn write_run(dir: &Path, games: u64, seed: u64) {
        use std::fmt::Write;
        let mut s = String::new();
        let mut x = seed;
        let mut next = || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (x >> 33) as f64 / (1u64 << 31) as f64
        };
        for i in 0..games {
            let phase = if i < games / 4 { "warmup" } else { "phase1" };
            let r = next();
            let result = if r < 0.4 {
                "win"
            } else if r < 0.8 {
                "loss"
            } else {
                "tie"
            };
            let env = match result {
                "win" => 1.0,
                "loss" => -1.0,
                _ => 0.0,
            };
            let explore = 0.01 * (50.0 + 100.0 * next());
            writeln!(
                s,
                r#"{{"index":{i},"opponent":"static","result":"{result}","length":{},"env_reward":{env},"total_reward":{},"intermediate_reward":{explore},"kill_reward":0.0,"explore_reward":{explore},"powerup_reward":0.0,"wood_reward":0.0,"kills":0,"survivors":1,"kind":"game","phase":"{phase}"}}"#,
                100 + (400.0 * next()) as u32,
                env + explore,
            )
            .unwrap();
            if i % 16 == 15 {
                let policy = if i == 31 {
                    "null".to_string()
                } else {
                    format!("{}", -0.01 * next())
                };
                writeln!(
                    s,
                    r#"{{"samples":5000,"minibatches":2,"policy_loss":{policy},"value_loss":{},"entropy":{},"approx_kl":{},"clip_fraction":0.1,"explained_variance":0.2,"value_only":{},"seconds":1.0,"kind":"update","games":{},"phase":"{phase}","cycle":{}}}"#,
                    next(),
                    1.7 - 0.001 * i as f64,
                    0.01 * next(),
                    i < games / 4,
                    i + 1,
                    i / 16 + 1,
                )
                .unwrap();
            }
        }
        writeln!(
            s,
            r#"{{"kind":"checkpoint","games":{games},"file":"games_x.onnx","label":"end"}}"#
        )
        .unwrap();
        std::fs::create_dir_all(dir).unwrap();
        std::fs::write(dir.join("metrics.jsonl"), s).unwrap();
    }

    #[test]
    fn reads_runs_and_phases() {
        let tmp = tempfile::tempdir().unwrap();
        write_run(tmp.path(), 64, 3);
        let run = read(tmp.path()).unwrap();
        assert_eq!(run.games.len(), 64);
        assert_eq!(run.updates.len(), 4);
        assert_eq!(run.updates[1].policy_loss, None);
        assert_eq!(
            run.updates.iter().map(|u| u.value_only).collect::<Vec<_>>(),
            [true, false, false, false]
        );
        assert_eq!(run.phase_starts(), [(0.0, "warmup"), (16.0, "phase1")]);
        assert_eq!(run.name, tmp.path().file_name().unwrap().to_string_lossy());
    }

    #[test]
    fn malformed_line_names_file_and_line() {
        let tmp = tempfile::tempdir().unwrap();
        write_run(tmp.path(), 8, 4);
        let path = tmp.path().join("metrics.jsonl");
        let good = std::fs::read_to_string(&path).unwrap();
        let mut lines: Vec<&str> = good.lines().collect();
        lines.insert(3, r#"{"kind":"game","index":3"#);
        std::fs::write(&path, lines.join("\n") + "\n").unwrap();
        let e = format!(
            "{:#}",
            read(tmp.path()).expect_err("malformed line accepted")
        );
        assert!(e.contains("line 4") && e.contains("metrics.jsonl"), "{e}");

        // A game line without a field the plots need.
        lines[3] = r#"{"kind":"game","index":3,"phase":"warmup"}"#;
        std::fs::write(&path, lines.join("\n") + "\n").unwrap();
        let e = format!(
            "{:#}",
            read(tmp.path()).expect_err("incomplete game line accepted")
        );
        assert!(e.contains("line 4") && e.contains("missing field"), "{e}");

        // A line without a kind.
        lines[3] = "[1, 2]";
        std::fs::write(&path, lines.join("\n") + "\n").unwrap();
        let e = format!(
            "{:#}",
            read(tmp.path()).expect_err("line without kind accepted")
        );
        assert!(e.contains("line 4") && e.contains("kind"), "{e}");

        // An unterminated last line is a live run's line being written: ignored.
        std::fs::write(&path, good.clone() + r#"{"kind":"game","ind"#).unwrap();
        assert_eq!(read(tmp.path()).unwrap().games.len(), 8);
    }

    /// A metrics file of hand-written game lines: (index, opponent, result).
    fn write_games(dir: &Path, games: &[(u64, &str, &str)]) {
        let lines: String = games
            .iter()
            .map(|(i, o, r)| {
                format!(
                    r#"{{"kind":"game","index":{i},"phase":"phase1","opponent":"{o}","result":"{r}","length":100,"env_reward":0,"total_reward":0,"intermediate_reward":0,"explore_reward":0}}"#
                ) + "\n"
            })
            .collect();
        std::fs::write(dir.join("metrics.jsonl"), lines).unwrap();
    }

    #[test]
    fn win_rates_by_bin_and_opponent() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("agent20");
        std::fs::create_dir_all(&dir).unwrap();
        // Written out of order, as parallel games finish; a non-paper opponent; bin 1
        // (games 4-7) empty.
        write_games(
            &dir,
            &[
                (1, "smart_simple_nobomb", "tie"),
                (0, "static", "win"),
                (2, "static", "loss"),
                (3, "random", "win"),
                (9, "static", "win"),
                (8, "smart_simple_nobomb", "win"),
                (10, "static", "win"),
            ],
        );
        let run = read(&dir).unwrap();
        assert_eq!(
            opponent_order(&run),
            ["static", "smart_simple_nobomb", "random"]
        );
        assert_eq!(win_rates(&run, 4).unwrap().opponents, opponent_order(&run));
        let t = |wins, games| Tally { wins, games };
        assert_eq!(
            win_rates(&run, 4).unwrap().bins,
            [
                WinBin {
                    start: 0,
                    by_opponent: vec![t(1, 2), t(0, 1), t(1, 1)],
                    all: t(2, 4),
                },
                WinBin {
                    start: 8,
                    by_opponent: vec![t(2, 2), t(1, 1), t(0, 0)],
                    all: t(3, 3),
                },
            ]
        );
        assert_eq!(
            win_table(&run, 4).unwrap(),
            "agent20: training win rate per opponent (games in parentheses), by 4 games\n\n\
             | games | static | smart_simple_nobomb | random | all |\n\
             |---|---|---|---|---|\n\
             | 0–3 | 0.500 (2) | 0.000 (1) | 1.000 (1) | 0.500 (4) |\n\
             | 8–11 | 1.000 (2) | 1.000 (1) | – | 1.000 (3) |\n"
        );
        assert!(win_rates(&run, 0).is_err());
    }
}
