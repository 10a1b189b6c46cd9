//! A training run and its directory: imitation, then the curriculum's PPO cycles, with
//! checkpoints, metrics, a progress bar, resume and publishing.
//!
//! ```text
//! RUN_DIR/config.toml        every hyperparameter the run uses
//! RUN_DIR/curriculum.md      games per opponent per phase, at this run's budget
//! RUN_DIR/imitation.json     the imitation phase's report (held-out accuracy)
//! RUN_DIR/metrics.jsonl      one line per game ("kind": "game") and per update ("update")
//! RUN_DIR/checkpoints/       games_NNNNNN.onnx every checkpoint_every games and at phase ends
//! RUN_DIR/latest.onnx        the newest checkpoint
//! RUN_DIR/ppo18.onnx         the PPO-18 opponent when none was given (the start policy)
//! RUN_DIR/state/             networks, optimizers and progress of the newest checkpoint
//! ```
//!
//! A run resumes from `state/` (written with each checkpoint): the curriculum position,
//! games played and the metrics file's length are restored, so the budget is played
//! exactly once. Game seeds derive from the game's index in the run, and each cycle's
//! update shuffles with a seed of its own, so a resumed run plays the same games.

use crate::config::Config;
use crate::curriculum::{Curriculum, Phase, Progress, PAST};
use crate::files::write_atomic;
use crate::imitation;
use crate::model::NUM_ACTIONS;
use crate::ppo::{Learner, UpdateStats};
use crate::rollout::{self, GameSpec, GameSummary, PlayOptions, Players, PolicyNet, Timing};
use agents::battle::game_seed;
use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressStyle};
use rand::rngs::SmallRng;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// CPU seconds this process has used (user + system, all threads; Linux `/proc`, 0
/// elsewhere). Beside wall-clock times it tells what a phase would take on an idle machine.
pub fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    // Fields after the command name (which is in parentheses and may hold spaces).
    let Some(rest) = stat.rsplit(')').next() else {
        return 0.0;
    };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    // utime and stime are fields 14 and 15 of the line, 12 and 13 after the name.
    (ticks(11) + ticks(12)) / 100.0
}

/// Where to publish checkpoints: `PUT {url}/admin/policies/{name}` with the ONNX bytes.
#[derive(Clone, Debug)]
pub struct Publish {
    /// `http://HOST:PORT`.
    pub url: String,
    /// The policy name (without `ppo:`).
    pub name: String,
    /// The bearer token (from `POMMER_ADMIN_TOKEN`).
    pub token: String,
}

impl Publish {
    /// From `--publish URL --as ppo:NAME` and the token in the environment.
    pub fn new(url: &str, as_name: &str, token: Option<String>) -> anyhow::Result<Publish> {
        let name = as_name.strip_prefix("ppo:").unwrap_or(as_name);
        if name.is_empty()
            || !name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.')
        {
            bail!("--as needs ppo:NAME with NAME of letters, digits, '_', '-' or '.', got '{as_name}'");
        }
        let token = token.filter(|t| !t.is_empty()).ok_or_else(|| {
            anyhow::anyhow!("--publish needs the admin token in POMMER_ADMIN_TOKEN")
        })?;
        if !url.starts_with("http://") && !url.starts_with("https://") {
            bail!("--publish takes http://HOST:PORT, got '{url}'");
        }
        Ok(Publish {
            url: url.trim_end_matches('/').to_string(),
            name: name.to_string(),
            token,
        })
    }

    /// Uploads `bytes`; returns the version the server reports.
    pub fn upload(&self, bytes: &[u8]) -> anyhow::Result<String> {
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .timeout_global(Some(Duration::from_secs(60)))
            .build()
            .into();
        let url = format!("{}/admin/policies/{}", self.url, self.name);
        let mut resp = agent
            .put(&url)
            .header("Authorization", format!("Bearer {}", self.token))
            .header("Content-Type", "application/octet-stream")
            .send(bytes)
            .with_context(|| format!("PUT {url}"))?;
        let status = resp.status().as_u16();
        let body = resp.body_mut().read_to_string().unwrap_or_default();
        let parsed: serde_json::Value = serde_json::from_str(&body).unwrap_or(json!({}));
        if status == 200 {
            Ok(parsed["version"].as_str().unwrap_or("").to_string())
        } else {
            let err = parsed["error"]
                .as_str()
                .unwrap_or(body.as_str())
                .to_string();
            bail!("PUT {url}: {status} {err}")
        }
    }
}

/// Options of a run that are not hyperparameters.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    pub publish: Option<Publish>,
    /// Stop (as if killed) once this many RL games have been played and checkpointed.
    pub stop_after: Option<u64>,
    /// Draw the progress bar.
    pub progress: bool,
}

/// The label of a checkpoint written because `stop_after` stopped the run.
const STOP_LABEL: &str = "stop";

/// The resume state saved with each checkpoint.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct SavedState {
    progress: Progress,
    cycles: u64,
    metrics_len: u64,
    checkpoints: Vec<String>,
    last_checkpoint_games: u64,
    /// The checkpoints `past` games draw from: every one but those a stop wrote, so that a
    /// stopped and resumed run plays what an unbroken one would.
    #[serde(default)]
    past: Vec<String>,
}

/// What a run did (for the CLI and tests).
#[derive(Clone, Debug, Default, Serialize)]
pub struct RunReport {
    pub games: u64,
    pub budget: u64,
    pub finished: bool,
    pub checkpoints: Vec<String>,
    pub rl_seconds: f64,
    pub phases: Vec<PhaseReport>,
}

/// Speed and time split of one phase.
#[derive(Clone, Debug, Default, Serialize)]
pub struct PhaseReport {
    pub phase: String,
    pub games: u64,
    pub seconds: f64,
    pub games_per_second: f64,
    pub rollout_seconds: f64,
    pub update_seconds: f64,
    /// CPU seconds (all threads) of the rollouts and of the updates.
    pub rollout_cpu_seconds: f64,
    pub update_cpu_seconds: f64,
    /// Thread-seconds in the learning team's inference, the opponents and the engine.
    pub inference_seconds: f64,
    pub opponent_seconds: f64,
    pub engine_seconds: f64,
    pub samples: u64,
    pub mean_length: f64,
    pub win_rate: f64,
}

impl PhaseReport {
    /// Adds a cycle of this phase: its games, times and samples; the mean length and the
    /// win rate stay means over all the phase's games.
    fn add(&mut self, cycle: &Cycle) {
        let k = cycle.summaries.len() as f64;
        self.games += cycle.summaries.len() as u64;
        self.rollout_seconds += cycle.rollout_seconds;
        self.update_seconds += cycle.update.seconds;
        self.rollout_cpu_seconds += cycle.rollout_cpu_seconds;
        self.update_cpu_seconds += cycle.update_cpu_seconds;
        self.seconds += cycle.rollout_seconds + cycle.update.seconds;
        self.inference_seconds += cycle.timing.inference;
        self.opponent_seconds += cycle.timing.opponents;
        self.engine_seconds += cycle.timing.engine;
        self.samples += cycle.samples as u64;
        let n = self.games as f64;
        let length: f64 = cycle.summaries.iter().map(|s| s.length as f64).sum();
        self.mean_length += (length - self.mean_length * k) / n;
        self.win_rate += (cycle.wins() as f64 - self.win_rate * k) / n;
        self.games_per_second = n / self.seconds.max(1e-9);
    }
}

/// What one cycle played and learned: for the metrics file, the phase report and the bar.
struct Cycle {
    phase: Phase,
    summaries: Vec<GameSummary>,
    samples: usize,
    update: UpdateStats,
    timing: Timing,
    rollout_seconds: f64,
    rollout_cpu_seconds: f64,
    update_cpu_seconds: f64,
    /// The cycle's games finished its phase.
    phase_ended: bool,
}

impl Cycle {
    /// Games the learning team won.
    fn wins(&self) -> usize {
        self.summaries.iter().filter(|s| s.result == "win").count()
    }
}

struct Run {
    dir: PathBuf,
    config: Config,
    curriculum: Curriculum,
    learner: Learner,
    ppo18: Option<Arc<PolicyNet>>,
    /// The policies of `state.past`, loaded when the curriculum plays `past`.
    past: Vec<Arc<PolicyNet>>,
    state: SavedState,
    metrics: std::fs::File,
    options: RunOptions,
    bar: ProgressBar,
}

/// The curriculum of `config`, scaled to its budget.
pub fn curriculum_of(config: &Config) -> anyhow::Result<Curriculum> {
    let c = match &config.curriculum_file {
        Some(f) => Curriculum::load(f).map_err(|e| anyhow::anyhow!(e))?,
        None => Curriculum::preset(&config.preset).map_err(|e| anyhow::anyhow!(e))?,
    };
    Ok(c.scaled(config.budget))
}

/// Starts a new run in `dir` (which must not hold a run already).
pub fn train(dir: &Path, config: Config, options: RunOptions) -> anyhow::Result<RunReport> {
    config.validate()?;
    if dir.join("config.toml").exists() {
        bail!(
            "{} already holds a run; resume it with `trainer resume {}` or choose another --run-dir",
            dir.display(),
            dir.display()
        );
    }
    let curriculum = curriculum_of(&config)?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    write_atomic(&dir.join("config.toml"), config.to_toml().as_bytes())?;
    write_atomic(
        &dir.join("curriculum.md"),
        format!(
            "# Curriculum {} at a budget of {} games\n\n{}",
            curriculum.name,
            curriculum.total(),
            curriculum.table()
        )
        .as_bytes(),
    )?;
    let mut learner = Learner::new(
        &config.ppo,
        config.model.features,
        &config.model.policy_hidden,
        &config.model.value_hidden,
        config.seed,
        config.worker_threads(),
    );
    let bar = progress_bar(options.progress);
    learn_start_policy(dir, &config, &mut learner, &bar)?;
    learner.reset_optimizers();
    save_start_policy(dir, &config, &curriculum, &learner, &bar)?;
    let metrics = std::fs::File::create(dir.join("metrics.jsonl"))?;
    let mut run = Run {
        dir: dir.to_path_buf(),
        ppo18: load_ppo18(dir, &config, &curriculum)?,
        past: Vec::new(),
        config,
        curriculum,
        learner,
        state: SavedState {
            progress: Progress::default(),
            cycles: 0,
            metrics_len: 0,
            checkpoints: Vec::new(),
            last_checkpoint_games: 0,
            past: Vec::new(),
        },
        metrics,
        options,
        bar,
    };
    run.checkpoint("start")?;
    run.train_cycles()
}

/// The policy RL starts from, into `learner`: `--init-policy`'s, else imitation's (its
/// report in `imitation.json`), else the network's initial weights.
fn learn_start_policy(
    dir: &Path,
    config: &Config,
    learner: &mut Learner,
    bar: &ProgressBar,
) -> anyhow::Result<()> {
    if let Some(init) = &config.init_policy {
        learner.load_policy(init)?;
        bar.println(format!("policy loaded from {}", init.display()));
        return Ok(());
    }
    if config.imitation.games == 0 {
        return Ok(());
    }
    bar.set_length(config.imitation.games);
    bar.set_message("imitation");
    let report = imitation::run(
        learner,
        &config.imitation,
        config.seed,
        config.worker_threads(),
        &mut |done, loss| {
            bar.set_position(done);
            bar.set_message(format!("imitation, loss {loss:.3}"));
        },
    );
    write_atomic(
        &dir.join("imitation.json"),
        serde_json::to_string_pretty(&report)?.as_bytes(),
    )?;
    bar.println(format!(
        "imitation: {} games, {} samples, held-out accuracy {:.3} (majority action {:.3}), {:.0} s playing + {:.0} s training",
        report.games,
        report.train_samples,
        report.holdout_accuracy,
        report.holdout_majority,
        report.play_seconds,
        report.train_seconds
    ));
    Ok(())
}

/// Writes the start policy (`start_policy.onnx`, which `--init-policy` of other runs
/// takes) and, when the curriculum has PPO-18 but no `--ppo18` file was
/// given, `ppo18.onnx`: a frozen copy of it.
fn save_start_policy(
    dir: &Path,
    config: &Config,
    curriculum: &Curriculum,
    learner: &Learner,
    bar: &ProgressBar,
) -> anyhow::Result<()> {
    let start_policy = &learner.policy.net;
    let meta = config.meta();
    crate::onnx::write(&dir.join("start_policy.onnx"), start_policy, None, meta)?;
    if config.ppo18_policy.is_none() && curriculum.opponents().iter().any(|o| o == "ppo18") {
        crate::onnx::write(&dir.join("ppo18.onnx"), start_policy, None, meta)?;
        bar.println(
            "PPO-18: no --ppo18 file given; a frozen copy of the start policy plays it (ppo18.onnx)",
        );
    }
    Ok(())
}

fn load_ppo18(
    dir: &Path,
    config: &Config,
    c: &Curriculum,
) -> anyhow::Result<Option<Arc<PolicyNet>>> {
    if !c.opponents().iter().any(|o| o == "ppo18") {
        return Ok(None);
    }
    let path = config
        .ppo18_policy
        .clone()
        .unwrap_or_else(|| dir.join("ppo18.onnx"));
    Ok(Some(Arc::new(PolicyNet::load(&path)?)))
}

fn progress_bar(visible: bool) -> ProgressBar {
    let bar = if visible {
        ProgressBar::new(0)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:30} {pos}/{len} games  {msg}  [{elapsed_precise}, ETA {eta_precise}]",
        )
        .expect("a valid template"),
    );
    bar
}

/// Continues the run in `dir` from its last checkpoint.
pub fn resume(dir: &Path, options: RunOptions) -> anyhow::Result<RunReport> {
    let config = Config::load(&dir.join("config.toml"))?;
    let state_dir = state_dir(dir)?;
    let state: SavedState = serde_json::from_slice(
        &std::fs::read(state_dir.join("progress.json"))
            .with_context(|| format!("reading {}", state_dir.join("progress.json").display()))?,
    )
    .context("progress.json")?;
    let curriculum = curriculum_of(&config)?;
    let mut learner = Learner::new(
        &config.ppo,
        config.model.features,
        &config.model.policy_hidden,
        &config.model.value_hidden,
        config.seed,
        config.worker_threads(),
    );
    learner.load(&state_dir)?;
    // Metrics written after the checkpoint are played again: drop them.
    let metrics = std::fs::OpenOptions::new()
        .write(true)
        .open(dir.join("metrics.jsonl"))
        .context("opening metrics.jsonl")?;
    metrics.set_len(state.metrics_len)?;
    let mut metrics = metrics;
    use std::io::Seek;
    metrics.seek(std::io::SeekFrom::End(0))?;
    let bar = progress_bar(options.progress);
    bar.println(format!(
        "resuming {} at {} of {} games",
        dir.display(),
        state.progress.games,
        config.budget
    ));
    let past = load_past(dir, &state, &curriculum)?;
    let run = Run {
        dir: dir.to_path_buf(),
        ppo18: load_ppo18(dir, &config, &curriculum)?,
        past,
        config,
        curriculum,
        learner,
        state,
        metrics,
        options,
        bar,
    };
    run.train_cycles()
}

/// The policies `past` games draw from, from their checkpoint files (none when the
/// curriculum plays no `past` game).
fn load_past(
    dir: &Path,
    state: &SavedState,
    curriculum: &Curriculum,
) -> anyhow::Result<Vec<Arc<PolicyNet>>> {
    if !curriculum.opponents().iter().any(|o| o == PAST) {
        return Ok(Vec::new());
    }
    state
        .past
        .iter()
        .map(|name| {
            Ok(Arc::new(PolicyNet::load(
                &dir.join("checkpoints").join(name),
            )?))
        })
        .collect()
}

/// The directory of the newest complete resume state.
fn state_dir(dir: &Path) -> anyhow::Result<PathBuf> {
    let s = dir.join("state");
    if s.join("progress.json").exists() {
        return Ok(s);
    }
    let t = dir.join("state.tmp");
    if t.join("progress.json").exists() {
        return Ok(t);
    }
    bail!(
        "{} has no checkpoint to resume from (was it killed during imitation? start it again)",
        dir.display()
    )
}

impl Run {
    fn log(&mut self, value: serde_json::Value) -> anyhow::Result<()> {
        let mut line = serde_json::to_vec(&value)?;
        line.push(b'\n');
        self.metrics.write_all(&line)?;
        self.state.metrics_len += line.len() as u64;
        Ok(())
    }

    /// Plays and learns cycle after cycle until the curriculum is done or `stop_after`
    /// stops it, checkpointing on the way.
    fn train_cycles(mut self) -> anyhow::Result<RunReport> {
        let budget = self.curriculum.total();
        self.bar.set_length(budget);
        self.bar.set_position(self.state.progress.games);
        self.bar.reset_eta();
        let started = Instant::now();
        let games_at_start = self.state.progress.games;
        let mut phases: Vec<PhaseReport> = Vec::new();
        while !self.state.progress.finished(&self.curriculum) {
            let cycle = self.cycle()?;
            self.log_cycle(&cycle)?;
            if phases.last().is_none_or(|p| p.phase != cycle.phase.name) {
                phases.push(PhaseReport {
                    phase: cycle.phase.name.clone(),
                    ..Default::default()
                });
            }
            phases.last_mut().expect("just pushed").add(&cycle);
            let played = self.state.progress.games - games_at_start;
            self.show_progress(
                &cycle,
                played as f64 / started.elapsed().as_secs_f64().max(1e-9),
            );
            self.checkpoint_if_due(&cycle)?;
            if self.stop_asked()? {
                break;
            }
        }
        self.metrics.flush()?;
        self.bar.finish_and_clear();
        Ok(RunReport {
            games: self.state.progress.games,
            budget,
            finished: self.state.progress.finished(&self.curriculum),
            checkpoints: self.state.checkpoints.clone(),
            rl_seconds: started.elapsed().as_secs_f64(),
            phases,
        })
    }

    /// One cycle: the curriculum's next games played by the current networks, then one
    /// PPO update on their samples; the curriculum position moves past those games.
    fn cycle(&mut self) -> anyhow::Result<Cycle> {
        let phase = self.curriculum.phases[self.state.progress.phase].clone();
        let opponents = self
            .state
            .progress
            .next_cycle(&self.curriculum, self.config.ppo.games_per_cycle);
        let first = self.state.progress.games;
        let specs: Vec<GameSpec> = opponents
            .iter()
            .enumerate()
            .map(|(i, o)| GameSpec {
                index: first + i as u64,
                opponent: o.clone(),
            })
            .collect();
        let progress = first as f32 / self.curriculum.total().max(1) as f32;
        let t = Instant::now();
        let cpu0 = cpu_seconds();
        let (summaries, batch, timing) = rollout::play(
            &specs,
            self.config.seed,
            &self.players(),
            &self.config.reward.at(progress),
            self.config.worker_threads(),
            PlayOptions::TRAINING,
        )?;
        let rollout_seconds = t.elapsed().as_secs_f64();
        let cpu1 = cpu_seconds();
        // Each cycle's shuffles have a seed of their own: a resumed run updates alike.
        let mut rng = SmallRng::seed_from_u64(game_seed(
            self.config.seed ^ 0x00C0_FFEE,
            self.state.cycles as usize,
        ));
        let lr = self.config.ppo.learning_rate_at(progress as f64) as f32;
        let update = self.learner.update(&batch, phase.value_only, lr, &mut rng);
        let cpu2 = cpu_seconds();
        self.state.cycles += 1;
        let phase_ended = self.state.progress.record(&self.curriculum, &opponents);
        Ok(Cycle {
            phase,
            summaries,
            samples: batch.len(),
            update,
            timing,
            rollout_seconds,
            rollout_cpu_seconds: cpu1 - cpu0,
            update_cpu_seconds: cpu2 - cpu1,
            phase_ended,
        })
    }

    /// The learning team's networks as they are now (sampling, as PPO trains), and the
    /// PPO-18 opponent.
    fn players(&self) -> Players {
        Players {
            policy: Arc::new(PolicyNet::mlp(
                self.learner.policy.net.clone(),
                self.config.meta(),
            )),
            value: Some(Arc::new(self.learner.value.net.clone())),
            ppo18: self.ppo18.clone(),
            past: self.past.clone(),
            pick: policy::Pick::Sample,
            ppo18_pick: policy::Pick::Sample,
            learner_start: None,
        }
    }

    /// A cycle's lines of `metrics.jsonl`: one per game, then the update's.
    fn log_cycle(&mut self, cycle: &Cycle) -> anyhow::Result<()> {
        for s in &cycle.summaries {
            let mut v = serde_json::to_value(s)?;
            v["kind"] = json!("game");
            v["phase"] = json!(cycle.phase.name);
            self.log(v)?;
        }
        let mut u = serde_json::to_value(cycle.update)?;
        u["kind"] = json!("update");
        u["games"] = json!(self.state.progress.games);
        u["phase"] = json!(cycle.phase.name);
        u["cycle"] = json!(self.state.cycles);
        u["rollout_seconds"] = json!(cycle.rollout_seconds);
        u["rollout_cpu_seconds"] = json!(cycle.rollout_cpu_seconds);
        u["update_cpu_seconds"] = json!(cycle.update_cpu_seconds);
        u["timing"] = serde_json::to_value(cycle.timing)?;
        self.log(u)
    }

    /// The progress bar after a cycle: games played, the phase, the speed of this session
    /// and the cycle's win rate.
    fn show_progress(&self, cycle: &Cycle, games_per_second: f64) {
        self.bar.set_position(self.state.progress.games);
        self.bar.set_message(format!(
            "{}{} {:.1} games/s, win {:.2}",
            cycle.phase.name,
            if cycle.phase.value_only {
                " (value only)"
            } else {
                ""
            },
            games_per_second,
            cycle.wins() as f64 / cycle.summaries.len().max(1) as f64,
        ));
    }

    /// Checkpoints after a cycle that ended its phase, crossed a multiple of
    /// `checkpoint_every` games or finished the budget.
    fn checkpoint_if_due(&mut self, cycle: &Cycle) -> anyhow::Result<()> {
        let games = self.state.progress.games;
        let every = self.config.checkpoint_every;
        let crossed = games / every > self.state.last_checkpoint_games / every;
        if cycle.phase_ended || crossed || self.state.progress.finished(&self.curriculum) {
            let label = if cycle.phase_ended {
                format!("end of {}", cycle.phase.name)
            } else {
                "periodic".to_string()
            };
            self.checkpoint(&label)?;
        }
        Ok(())
    }

    /// Whether `stop_after` stops the run here, before the end of its budget; the stop
    /// is checkpointed (unless this cycle just was) so that a resume starts from it.
    fn stop_asked(&mut self) -> anyhow::Result<bool> {
        let games = self.state.progress.games;
        let stop = self.options.stop_after.is_some_and(|s| games >= s)
            && !self.state.progress.finished(&self.curriculum);
        if stop && self.state.last_checkpoint_games != games {
            self.checkpoint(STOP_LABEL)?;
        }
        Ok(stop)
    }

    /// Writes the ONNX checkpoint, the resume state, and publishes.
    fn checkpoint(&mut self, label: &str) -> anyhow::Result<()> {
        let games = self.state.progress.games;
        let policy = self.learner.policy.net.clone();
        let value = self.learner.value.net.clone();
        debug_assert_eq!(policy.outputs(), NUM_ACTIONS);
        let name = format!("games_{games:06}.onnx");
        let path = self.dir.join("checkpoints").join(&name);
        let bytes = crate::onnx::write(&path, &policy, Some(&value), self.config.meta())?;
        write_atomic(&self.dir.join("latest.onnx"), &bytes)?;
        if !self.state.checkpoints.contains(&name) {
            self.state.checkpoints.push(name.clone());
        }
        if label != STOP_LABEL && !self.state.past.contains(&name) {
            self.state.past.push(name.clone());
            if self.curriculum.opponents().iter().any(|o| o == PAST) {
                self.past
                    .push(Arc::new(PolicyNet::mlp(policy.clone(), self.config.meta())));
            }
        }
        self.state.last_checkpoint_games = games;
        self.metrics.flush()?;
        // The resume state: written beside, then swapped in.
        let tmp = self.dir.join("state.tmp");
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp)?;
        }
        self.learner.save(&tmp)?;
        write_atomic(
            &tmp.join("progress.json"),
            &serde_json::to_vec_pretty(&self.state)?,
        )?;
        let live = self.dir.join("state");
        if live.exists() {
            std::fs::remove_dir_all(&live)?;
        }
        std::fs::rename(&tmp, &live)?;
        let mut event = json!({"kind": "checkpoint", "games": games, "file": name, "label": label});
        if let Some(p) = self.options.publish.clone() {
            match p.upload(&bytes) {
                Ok(version) => {
                    self.bar.println(format!(
                        "published {name} as ppo:{} (version {version})",
                        p.name
                    ));
                    event["published"] =
                        json!({"agent": format!("ppo:{}", p.name), "version": version});
                }
                Err(e) => {
                    self.bar
                        .println(format!("publishing {name} failed: {e:#}; training goes on"));
                    event["publish_error"] = json!(format!("{e:#}"));
                }
            }
        }
        // The checkpoint's own line belongs to the state it describes: counted, and
        // progress.json rewritten with the new length.
        let mut line = serde_json::to_vec(&event)?;
        line.push(b'\n');
        self.metrics.write_all(&line)?;
        self.state.metrics_len += line.len() as u64;
        // Keep progress.json's metrics_len in step with the file after this line.
        write_atomic(
            &live.join("progress.json"),
            &serde_json::to_vec_pretty(&self.state)?,
        )?;
        self.metrics.flush()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::Publish;

    #[test]
    fn bad_publish_settings_are_refused_before_training() {
        assert!(Publish::new("http://127.0.0.1:1", "ppo:x", None).is_err());
        assert!(Publish::new("127.0.0.1:1", "ppo:x", Some("t".into())).is_err());
        assert!(Publish::new("http://127.0.0.1:1", "ppo:a/b", Some("t".into())).is_err());
        let p = Publish::new("http://127.0.0.1:1/", "ppo:x", Some("t".into())).unwrap();
        assert_eq!(p.name, "x");
        // Nothing listens there: an error, not a panic.
        assert!(p.upload(b"bytes").is_err());
    }
}
