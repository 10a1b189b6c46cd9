//! The imitation phase: SimpleAgent games (four SimpleAgents, Team env), the learning
//! team's seats (0 and 2) recorded as (features, SimpleAgent's action), the policy trained
//! on them by supervised cross-entropy, and its action accuracy measured on held-out games.
//!
//! Games are played and trained on in chunks (samples shuffled within a chunk), so memory
//! holds one chunk at a time; the held-out games (the last `holdout_fraction` of the game
//! indices) are never trained on.

use crate::config::ImitationConfig;
use crate::model::folded_inputs;
use crate::ppo::Learner;
use crate::rollout::LEARNING_SEATS;
use crate::store::RowStore;
use agents::battle::game_seed;
use agents::{registry, Agent};
use features::memory::Memory;
use features::Layout;
use rand::rngs::SmallRng;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rules::{Action, Config, Game, Observation};
use serde::Serialize;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// Salt of the imitation games' seeds, so they are not the RL phase's boards.
const SALT: u64 = 0x1A17_A710_0000_0001;

/// Samples of some games.
#[derive(Default)]
pub struct Samples {
    pub rows: RowStore,
    pub actions: Vec<u8>,
}

impl Samples {
    fn append(&mut self, other: Samples) {
        self.rows.extend(&other.rows);
        self.actions.extend_from_slice(&other.actions);
    }
}

/// What the imitation phase did.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ImitationReport {
    pub games: u64,
    pub holdout_games: u64,
    pub train_samples: u64,
    pub holdout_samples: u64,
    pub steps: u64,
    /// Mean cross-entropy of the last chunk's steps.
    pub final_loss: f32,
    /// Greedy action accuracy on the held-out games' samples.
    pub holdout_accuracy: f64,
    /// What always answering the most common action would score on them.
    pub holdout_majority: f64,
    pub play_seconds: f64,
    pub train_seconds: f64,
}

/// Plays SimpleAgent games `indices` and records the learning seats' samples (rows in
/// `layout`), each kept with probability `keep`.
pub fn record_games(
    layout: Layout,
    indices: std::ops::Range<u64>,
    seed: u64,
    keep: f64,
    threads: usize,
) -> Samples {
    let game = Game::new(Config::team()).expect("the team config is valid");
    let next = AtomicU64::new(indices.start);
    let out: Mutex<Vec<(u64, Samples)>> = Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| {
                let mut dense = vec![0.0; layout.row_len()];
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= indices.end {
                        break;
                    }
                    let seed = game_seed(seed ^ SALT, i as usize);
                    let s = record_game(&game, layout, seed, keep, &mut dense);
                    out.lock().expect("no poisoned lock").push((i, s));
                }
            });
        }
    });
    let mut games = out.into_inner().expect("threads done");
    games.sort_by_key(|g| g.0);
    let mut all = Samples::default();
    for (_, s) in games {
        all.append(s);
    }
    all
}

fn record_game(game: &Game, layout: Layout, seed: u64, keep: f64, dense: &mut [f32]) -> Samples {
    let mut state = game.new_initial_state(seed);
    let mut agents: Vec<Box<dyn Agent>> = (0..4)
        .map(|seat| registry::create("simple", game_seed(seed, seat + 1)).expect("simple exists"))
        .collect();
    let mut rng = SmallRng::seed_from_u64(game_seed(seed, 99));
    let mut obs = Observation::empty(state.board.size());
    let mut samples = Samples::default();
    let mut memories = [Memory::new(); 4];
    loop {
        let mut actions = [Action::Stop; 4];
        for seat in 0..4 {
            if !state.agents[seat].alive {
                continue;
            }
            state.observe_into(seat, &mut obs);
            actions[seat] = agents[seat].act(&obs);
            if LEARNING_SEATS.contains(&seat) {
                if keep >= 1.0 || rng.random::<f64>() < keep {
                    layout.featurize_remembering(&obs, &mut memories[seat], dense);
                    samples.rows.push_dense(dense, folded_inputs(layout));
                    samples.actions.push(actions[seat].id());
                } else if layout.uses_memory() {
                    // Steps not kept still go into the memory, as they do in play.
                    memories[seat].observe(&obs);
                }
            }
        }
        if state.step(&actions).done {
            return samples;
        }
    }
}

/// Greedy accuracy of the learner's policy on `samples` (and the majority baseline).
pub fn accuracy(learner: &Learner, samples: &Samples) -> (f64, f64) {
    let n = samples.actions.len();
    if n == 0 {
        return (0.0, 0.0);
    }
    let pred = learner.greedy(&samples.rows, 0..n);
    let right = pred
        .iter()
        .zip(&samples.actions)
        .filter(|(p, a)| p == a)
        .count();
    let mut counts = [0usize; 6];
    for &a in &samples.actions {
        counts[a as usize] += 1;
    }
    let majority = *counts.iter().max().expect("six counts") as f64 / n as f64;
    (right as f64 / n as f64, majority)
}

/// Runs the imitation phase on `learner`'s policy. `progress(games_done, loss)` is called
/// after each chunk.
pub fn run(
    learner: &mut Learner,
    cfg: &ImitationConfig,
    seed: u64,
    threads: usize,
    progress: &mut dyn FnMut(u64, f32),
) -> ImitationReport {
    let holdout = ((cfg.games as f64 * cfg.holdout_fraction).round() as u64).min(cfg.games);
    let train_games = cfg.games - holdout;
    let mut report = ImitationReport {
        games: cfg.games,
        holdout_games: holdout,
        ..Default::default()
    };
    let layout = learner.layout;
    let mut rng = SmallRng::seed_from_u64(game_seed(seed ^ SALT, usize::MAX));
    let mut start = 0;
    while start < train_games {
        let end = (start + cfg.chunk_games).min(train_games);
        let t = Instant::now();
        let chunk = record_games(layout, start..end, seed, cfg.keep_probability, threads);
        report.play_seconds += t.elapsed().as_secs_f64();
        report.train_samples += chunk.actions.len() as u64;
        let t = Instant::now();
        let mut order: Vec<usize> = (0..chunk.actions.len()).collect();
        let (mut loss_sum, mut loss_n) = (0.0f32, 0usize);
        for _ in 0..cfg.epochs {
            order.shuffle(&mut rng);
            for mb in order.chunks(cfg.batch_size) {
                loss_sum +=
                    learner.supervised_step(&chunk.rows, mb, &chunk.actions, cfg.learning_rate);
                loss_n += 1;
                report.steps += 1;
            }
        }
        report.train_seconds += t.elapsed().as_secs_f64();
        if loss_n > 0 {
            report.final_loss = loss_sum / loss_n as f32;
        }
        progress(end, report.final_loss);
        start = end;
    }
    if holdout > 0 {
        let t = Instant::now();
        let held = record_games(
            layout,
            train_games..cfg.games,
            seed,
            cfg.keep_probability,
            threads,
        );
        report.play_seconds += t.elapsed().as_secs_f64();
        report.holdout_samples = held.actions.len() as u64;
        let (acc, majority) = accuracy(learner, &held);
        report.holdout_accuracy = acc;
        report.holdout_majority = majority;
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::PpoConfig;

    #[test]
    fn imitation_learns_more_than_the_majority_action() {
        let cfg = ImitationConfig {
            games: 120,
            holdout_fraction: 0.2,
            keep_probability: 1.0,
            epochs: 3,
            batch_size: 256,
            learning_rate: 0.001,
            chunk_games: 50,
        };
        let mut learner =
            Learner::new(&PpoConfig::default(), Layout::Egocentric, &[64], &[8], 5, 2);
        let mut calls = 0;
        let report = run(&mut learner, &cfg, 3, 2, &mut |_, _| calls += 1);
        assert_eq!(calls, 2);
        assert_eq!(report.holdout_games, 24);
        assert!(report.train_samples > 1000 && report.holdout_samples > 100);
        assert!(
            report.holdout_accuracy > report.holdout_majority,
            "{report:?}"
        );
    }

    #[test]
    fn recorded_games_do_not_depend_on_threads() {
        let a = record_games(Layout::Egocentric, 0..6, 1, 0.5, 1);
        let b = record_games(Layout::Egocentric, 0..6, 1, 0.5, 3);
        assert_eq!(a.actions, b.actions);
        assert_eq!(a.rows.len(), a.actions.len());
    }

    #[test]
    fn a_memory_row_kept_remembers_the_steps_not_kept() {
        // Keeping half the samples must not change what a kept one remembers: its row is
        // the row of the same step when every sample is kept.
        let layout = Layout::EgocentricMemory;
        let all = record_games(layout, 0..2, 1, 1.0, 1);
        let half = record_games(layout, 0..2, 1, 0.5, 1);
        let dense = |s: &Samples, i: usize| {
            let mut row = vec![0.0; layout.row_len()];
            s.rows.write_dense(i, &mut row);
            row
        };
        let memory = layout.row_len() - 12..layout.row_len();
        let (mut j, mut remembered) = (0, 0);
        for i in 0..half.actions.len() {
            let row = dense(&half, i);
            while j < all.actions.len() && dense(&all, j) != row {
                j += 1;
            }
            assert!(
                j < all.actions.len(),
                "kept sample {i} is no step of the full record"
            );
            remembered += row[memory.clone()].iter().any(|&v| v != 0.0) as usize;
            j += 1;
        }
        assert!(
            half.actions.len() * 3 < all.actions.len() * 2,
            "about half kept"
        );
        assert!(remembered > 0, "some kept rows remember an enemy");
    }
}
