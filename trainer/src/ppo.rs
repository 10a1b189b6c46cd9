//! Vanilla clipped PPO with GAE over one cycle's batch, and the learner that owns the two
//! networks and their Adam optimizers (policy and value separate, each with its own loss).
//!
//! - [`gae`]: advantages and returns of one trajectory (it ends in a terminal step: games
//!   always end, by a result or the step limit).
//! - [`policy_sample`], [`value_sample`], [`cross_entropy_sample`]: each loss of one sample
//!   and its gradient with respect to the network's outputs; [`reference`](mod@reference)
//!   computes the policy loss by hand in f64 for the tests.
//! - [`Learner::update`]: epochs × shuffled minibatches over the whole cycle's batch; with
//!   `value_only` (the warm-up) the policy is frozen and only the value network steps.
//!   Each minibatch step shares its rows between the worker threads (`nn`).

use crate::config::PpoConfig;
use crate::model::{DenseMlp, SparseRow, NUM_ACTIONS};
use crate::nn::Trainable;
use crate::store::RowStore;
use agents::safety::BLOCKED_LOGIT;
use anyhow::{bail, Context};
use features::Layout;
use policy::Choice;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use serde::Serialize;
use std::path::Path;

/// GAE(γ, λ) of one trajectory that ends in a terminal step: `δ_t = r_t + γ V_{t+1} - V_t`
/// (`V` after the end is 0), `A_t = δ_t + γλ A_{t+1}`, returns `A_t + V_t`. Writes into
/// `adv` and `ret` (same length as `rewards`).
pub fn gae(
    rewards: &[f32],
    values: &[f32],
    gamma: f32,
    lambda: f32,
    adv: &mut [f32],
    ret: &mut [f32],
) {
    let n = rewards.len();
    let mut next_value = 0.0;
    let mut next_adv = 0.0;
    for t in (0..n).rev() {
        let delta = rewards[t] + gamma * next_value - values[t];
        next_adv = delta + gamma * lambda * next_adv;
        adv[t] = next_adv;
        ret[t] = next_adv + values[t];
        next_value = values[t];
    }
}

/// What the policy loss measured over some samples: sums, divided by the sample count
/// when reported.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct PolicyStats {
    pub loss: f32,
    pub entropy: f32,
    pub approx_kl: f32,
    pub clip_fraction: f32,
}

impl std::iter::Sum for PolicyStats {
    fn sum<I: Iterator<Item = PolicyStats>>(iter: I) -> PolicyStats {
        iter.fold(PolicyStats::default(), |a, b| PolicyStats {
            loss: a.loss + b.loss,
            entropy: a.entropy + b.entropy,
            approx_kl: a.approx_kl + b.approx_kl,
            clip_fraction: a.clip_fraction + b.clip_fraction,
        })
    }
}

/// Log-probabilities of six logits, written into `logp`.
fn log_softmax(logits: &[f32; NUM_ACTIONS], logp: &mut [f32; NUM_ACTIONS]) {
    let max = logits.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
    let lse = max + logits.iter().map(|l| (l - max).exp()).sum::<f32>().ln();
    for (lp, l) in logp.iter_mut().zip(logits) {
        *lp = l - lse;
    }
}

/// One sample's clipped surrogate loss minus its entropy bonus,
/// `-min(ρA, clip(ρ, 1-ε, 1+ε)A) - c_H·H`, with `ρ = exp(logπ(a) - logπ_old(a))`, scored
/// behind the action filter (`blocked`: bit `a` when action `a` was blocked, its logit
/// lowered by [`BLOCKED_LOGIT`] as in play). Writes the loss's gradient with respect to
/// the logits, times `scale` (1 / the minibatch's size), into `d`; returns the sample's
/// loss, entropy, approximate KL (`(ρ - 1) - log ρ`) and whether it was clipped.
#[allow(clippy::too_many_arguments)]
pub fn policy_sample(
    logits: &[f32],
    blocked: u8,
    action: usize,
    old_logp: f32,
    advantage: f32,
    clip: f32,
    entropy_coef: f32,
    scale: f32,
    d: &mut [f32],
) -> PolicyStats {
    let mut z = [0.0f32; NUM_ACTIONS];
    for (a, (z, &l)) in z.iter_mut().zip(logits).enumerate() {
        *z = if blocked & (1 << a) != 0 {
            l + BLOCKED_LOGIT
        } else {
            l
        };
    }
    let mut logp = [0.0f32; NUM_ACTIONS];
    log_softmax(&z, &mut logp);
    let p = logp.map(f32::exp);
    // A blocked action has p = 0 exactly: it adds nothing, though its log is -1e9.
    let entropy: f32 = -p
        .iter()
        .zip(&logp)
        .map(|(&p, &lp)| if p > 0.0 { p * lp } else { 0.0 })
        .sum::<f32>();
    let log_ratio = logp[action] - old_logp;
    let ratio = log_ratio.exp();
    let s1 = ratio * advantage;
    let s2 = ratio.clamp(1.0 - clip, 1.0 + clip) * advantage;
    // Where the clipped term is the smaller, the loss does not depend on the policy.
    let g = if s1 <= s2 { ratio * advantage } else { 0.0 };
    for (j, d) in d.iter_mut().enumerate() {
        let own = if j == action { 1.0 } else { 0.0 };
        let surrogate = -g * (own - p[j]);
        let bonus = if p[j] > 0.0 {
            entropy_coef * p[j] * (logp[j] + entropy)
        } else {
            0.0
        };
        *d = scale * (surrogate + bonus);
    }
    PolicyStats {
        loss: -s1.min(s2) - entropy_coef * entropy,
        entropy,
        approx_kl: (ratio - 1.0) - log_ratio,
        clip_fraction: if (ratio - 1.0).abs() > clip { 1.0 } else { 0.0 },
    }
}

/// One sample's value loss `c_V · 0.5 · (V - R)²`; its gradient times `scale` into `d`.
pub fn value_sample(value: f32, ret: f32, value_coef: f32, scale: f32, d: &mut f32) -> f32 {
    let diff = value - ret;
    *d = scale * value_coef * diff;
    0.5 * value_coef * diff * diff
}

/// One sample's supervised cross-entropy `-log p(target)`; its gradient times `scale` into
/// `d`.
pub fn cross_entropy_sample(logits: &[f32], target: usize, scale: f32, d: &mut [f32]) -> f32 {
    let z: &[f32; NUM_ACTIONS] = logits.try_into().expect("six logits");
    let mut logp = [0.0f32; NUM_ACTIONS];
    log_softmax(z, &mut logp);
    for (j, d) in d.iter_mut().enumerate() {
        let own = if j == target { 1.0 } else { 0.0 };
        *d = scale * (logp[j].exp() - own);
    }
    -logp[target]
}

/// The losses computed by hand (f64), for checking the tensor code.
pub mod reference {
    /// Log-softmax of one row.
    pub fn log_softmax(logits: &[f64]) -> Vec<f64> {
        let max = logits.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let lse = max + logits.iter().map(|l| (l - max).exp()).sum::<f64>().ln();
        logits.iter().map(|l| l - lse).collect()
    }

    /// The clipped surrogate of one sample: `min(ρA, clip(ρ)A)`.
    pub fn surrogate(ratio: f64, adv: f64, clip: f64) -> f64 {
        (ratio * adv).min(ratio.clamp(1.0 - clip, 1.0 + clip) * adv)
    }

    /// The policy loss of rows of logits.
    pub fn policy_loss(
        logits: &[Vec<f64>],
        actions: &[usize],
        old_logp: &[f64],
        adv: &[f64],
        clip: f64,
        entropy_coef: f64,
    ) -> f64 {
        let n = logits.len() as f64;
        let mut s = 0.0;
        let mut h = 0.0;
        for i in 0..logits.len() {
            let lp = log_softmax(&logits[i]);
            let ratio = (lp[actions[i]] - old_logp[i]).exp();
            s += surrogate(ratio, adv[i], clip);
            h -= lp.iter().map(|l| l.exp() * l).sum::<f64>();
        }
        -s / n - entropy_coef * h / n
    }
}

/// What one update did, averaged over its minibatches.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct UpdateStats {
    pub samples: usize,
    pub minibatches: usize,
    pub policy_loss: f32,
    pub value_loss: f32,
    pub entropy: f32,
    pub approx_kl: f32,
    pub clip_fraction: f32,
    /// Fraction of the returns' variance the value network explained before the update.
    pub explained_variance: f32,
    pub value_only: bool,
    /// The learning rate both networks stepped at.
    pub learning_rate: f32,
    pub seconds: f64,
}

/// A cycle's training data: one row per step of a learning seat, trajectories back to back.
#[derive(Default)]
pub struct Batch {
    pub rows: RowStore,
    pub actions: Vec<u8>,
    /// The actions the action filter blocked at each step (bit `a` for action `a`; 0
    /// without a filter): the update scores the policy behind the same filter.
    pub blocked: Vec<u8>,
    /// Log-probability of the action under the policy that played it (behind the filter).
    pub logp: Vec<f32>,
    /// The value network's estimate when it was played.
    pub values: Vec<f32>,
    pub rewards: Vec<f32>,
    /// Where each trajectory ends (exclusive indices, increasing).
    pub ends: Vec<usize>,
}

impl Batch {
    /// Samples in the batch.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// Appends one step of the trajectory being recorded: its row, what the policy chose
    /// and the value network's estimate. Its reward starts at 0: the step's outcome pays it.
    pub fn push_step(&mut self, row: &SparseRow, choice: &Choice, value: f32) {
        self.rows.push(row);
        self.actions.push(choice.action.id());
        self.blocked.push(choice.blocked);
        self.logp.push(choice.log_prob());
        self.values.push(value);
        self.rewards.push(0.0);
    }

    /// Ends the trajectory of the steps pushed since the last end (none: nothing to end).
    pub fn end_trajectory(&mut self) {
        let start = self.ends.last().copied().unwrap_or(0);
        if self.len() > start {
            self.ends.push(self.len());
        }
    }

    /// Appends `other`'s trajectories after this batch's.
    pub fn append(&mut self, other: &Batch) {
        let base = self.len();
        self.rows.extend(&other.rows);
        self.actions.extend_from_slice(&other.actions);
        self.blocked.extend_from_slice(&other.blocked);
        self.logp.extend_from_slice(&other.logp);
        self.values.extend_from_slice(&other.values);
        self.rewards.extend_from_slice(&other.rewards);
        self.ends.extend(other.ends.iter().map(|e| e + base));
    }

    /// Advantages and returns of every sample (GAE per trajectory).
    pub fn advantages(&self, gamma: f32, lambda: f32) -> (Vec<f32>, Vec<f32>) {
        let n = self.len();
        let mut adv = vec![0.0; n];
        let mut ret = vec![0.0; n];
        let mut start = 0;
        for &end in &self.ends {
            gae(
                &self.rewards[start..end],
                &self.values[start..end],
                gamma,
                lambda,
                &mut adv[start..end],
                &mut ret[start..end],
            );
            start = end;
        }
        (adv, ret)
    }
}

/// The two networks, their optimizers and the PPO update.
pub struct Learner {
    pub policy: Trainable,
    pub value: Trainable,
    pub cfg: PpoConfig,
    /// The feature layout both networks read.
    pub layout: Layout,
}

/// The learner's state file in a run's `state/` directory.
const STATE_FILE: &str = "learner.bin";

impl Learner {
    /// New networks with weights drawn from `seed`, trained on `threads` threads.
    pub fn new(
        cfg: &PpoConfig,
        layout: Layout,
        policy_hidden: &[usize],
        value_hidden: &[usize],
        seed: u64,
        threads: usize,
    ) -> Learner {
        let mut rng = rand::rngs::SmallRng::seed_from_u64(seed);
        let widths = |hidden: &[usize], out: usize| {
            let mut w = vec![layout.row_len()];
            w.extend_from_slice(hidden);
            w.push(out);
            w
        };
        let mut policy = DenseMlp::init(&widths(policy_hidden, NUM_ACTIONS), &mut rng);
        let mut value = DenseMlp::init(&widths(value_hidden, 1), &mut rng);
        policy.fold_on_board(layout);
        value.fold_on_board(layout);
        Learner {
            policy: Trainable::new(policy, threads),
            value: Trainable::new(value, threads),
            cfg: cfg.clone(),
            layout,
        }
    }

    /// The inputs the networks never read, left out of every row they train on
    /// ([`crate::model::folded_inputs`]).
    pub fn unread_inputs(&self) -> std::ops::Range<usize> {
        crate::model::folded_inputs(self.layout)
    }

    /// Folds a network that reads `on_board` (a file or state of an older trainer, the
    /// same function after) and forgets its optimizer moments of the plane, which no
    /// row will move again.
    fn fold(t: &mut Trainable, layout: Layout) {
        if t.net.reads_on_board(layout) {
            t.net.fold_on_board(layout);
            let on_board = crate::model::folded_inputs(layout);
            t.adam.m.clear_inputs(on_board.clone());
            t.adam.v.clear_inputs(on_board);
        }
    }

    /// Fresh optimizer states (after imitation, before RL).
    pub fn reset_optimizers(&mut self) {
        self.policy.reset_optimizer();
        self.value.reset_optimizer();
    }

    /// One PPO update over the whole batch. With `value_only`, the policy does not change.
    /// The policy's steps (all epochs, or until the target KL stops them) come first, then
    /// the value network's over the same minibatches of as many epochs. Both step at `lr`
    /// (the run's schedule, [`PpoConfig::learning_rate_at`]).
    pub fn update(
        &mut self,
        batch: &Batch,
        value_only: bool,
        lr: f32,
        rng: &mut impl Rng,
    ) -> UpdateStats {
        let start = std::time::Instant::now();
        let mut stats = UpdateStats {
            samples: batch.len(),
            value_only,
            learning_rate: lr,
            ..Default::default()
        };
        if batch.is_empty() {
            return stats;
        }
        let (advantages, returns) = batch.advantages(self.cfg.gamma, self.cfg.gae_lambda);
        stats.explained_variance = explained_variance(&batch.values, &returns);
        let epochs = shuffled_minibatches(batch.len(), &self.cfg, rng);
        let mut value_epochs = epochs.len();
        if !value_only {
            let (sums, steps, done) = self.policy_steps(batch, &advantages, &epochs, lr);
            value_epochs = done;
            let steps = steps.max(1) as f32;
            stats.policy_loss = sums.loss / steps;
            stats.entropy = sums.entropy / steps;
            stats.approx_kl = sums.approx_kl / steps;
            stats.clip_fraction = sums.clip_fraction / steps;
        }
        let (mut value_loss, mut steps) = (0.0f32, 0usize);
        let cfg = &self.cfg;
        for idx in epochs.iter().take(value_epochs).flatten() {
            let scale = 1.0 / idx.len() as f32;
            let loss = |offset: usize, out: &[f32], d: &mut [f32]| -> f32 {
                let mut sum = 0.0;
                for (r, (&v, d)) in out.iter().zip(d.iter_mut()).enumerate() {
                    let ret = returns[idx[offset + r]];
                    sum += value_sample(v, ret, cfg.value_coef, scale, d);
                }
                sum
            };
            value_loss += self
                .value
                .step(&batch.rows, idx, &loss, lr, cfg.max_grad_norm)
                * scale;
            steps += 1;
        }
        stats.minibatches = steps;
        stats.value_loss = value_loss / steps.max(1) as f32;
        stats.seconds = start.elapsed().as_secs_f64();
        stats
    }

    /// The policy's steps, epoch by epoch; with a target KL, no further epoch once an
    /// epoch's mean approximate KL exceeds it. Returns the sums of the minibatches' mean
    /// statistics, the steps taken and the epochs begun.
    fn policy_steps(
        &mut self,
        batch: &Batch,
        advantages: &[f32],
        epochs: &[Vec<Vec<usize>>],
        lr: f32,
    ) -> (PolicyStats, usize, usize) {
        let cfg = &self.cfg;
        let mut sums = PolicyStats::default();
        let (mut steps, mut begun) = (0, 0);
        let mut adv = Vec::new();
        for minibatches in epochs {
            begun += 1;
            let mut epoch_kl = 0.0f32;
            for idx in minibatches {
                adv.clear();
                adv.extend(idx.iter().map(|&i| advantages[i]));
                if cfg.normalize_advantages && adv.len() > 1 {
                    normalize(&mut adv);
                }
                let scale = 1.0 / idx.len() as f32;
                let adv = &adv;
                let loss = |offset: usize, out: &[f32], d: &mut [f32]| -> PolicyStats {
                    out.chunks_exact(NUM_ACTIONS)
                        .zip(d.chunks_exact_mut(NUM_ACTIONS))
                        .enumerate()
                        .map(|(r, (logits, d))| {
                            let i = idx[offset + r];
                            policy_sample(
                                logits,
                                batch.blocked[i],
                                batch.actions[i] as usize,
                                batch.logp[i],
                                adv[offset + r],
                                cfg.clip,
                                cfg.entropy_coef,
                                scale,
                                d,
                            )
                        })
                        .sum()
                };
                let s = self
                    .policy
                    .step(&batch.rows, idx, &loss, lr, cfg.max_grad_norm);
                let mean = |x: f32| x * scale;
                sums.loss += mean(s.loss);
                sums.entropy += mean(s.entropy);
                sums.approx_kl += mean(s.approx_kl);
                sums.clip_fraction += mean(s.clip_fraction);
                epoch_kl += mean(s.approx_kl);
                steps += 1;
            }
            let target = cfg.target_kl;
            if target > 0.0
                && !minibatches.is_empty()
                && epoch_kl / minibatches.len() as f32 > target
            {
                break;
            }
        }
        (sums, steps, begun)
    }

    /// One supervised step of the policy towards `targets` on rows `idx` of `rows`
    /// (imitation). Returns the minibatch's mean loss.
    pub fn supervised_step(
        &mut self,
        rows: &RowStore,
        idx: &[usize],
        targets: &[u8],
        lr: f64,
    ) -> f32 {
        let scale = 1.0 / idx.len().max(1) as f32;
        let loss = |offset: usize, out: &[f32], d: &mut [f32]| -> f32 {
            out.chunks_exact(NUM_ACTIONS)
                .zip(d.chunks_exact_mut(NUM_ACTIONS))
                .enumerate()
                .map(|(r, (logits, d))| {
                    cross_entropy_sample(logits, targets[idx[offset + r]] as usize, scale, d)
                })
                .sum()
        };
        let max_norm = self.cfg.max_grad_norm;
        self.policy.step(rows, idx, &loss, lr as f32, max_norm) * scale
    }

    /// Greedy actions of the policy for rows `range` of `rows` (accuracy measurements).
    pub fn greedy(&self, rows: &RowStore, range: std::ops::Range<usize>) -> Vec<u8> {
        let mut scratch = crate::nn::Scratch::default();
        range
            .map(|i| {
                let (index, value) = rows.row(i);
                let mut l = [0.0f32; NUM_ACTIONS];
                self.policy.net.forward(index, value, &mut scratch, &mut l);
                // A NaN row (never from a trained net) counts as Stop, a wrong answer.
                policy::decision::greedy(&l).unwrap_or(0) as u8
            })
            .collect()
    }

    /// Saves networks and optimizer states into `dir` (one file, [`crate::netfile`]).
    pub fn save(&self, dir: &Path) -> anyhow::Result<()> {
        let bytes = crate::netfile::encode(&[
            (&self.policy.net, &self.policy.adam),
            (&self.value.net, &self.value.adam),
        ]);
        crate::files::write_atomic(&dir.join(STATE_FILE), &bytes)
    }

    /// Loads what [`save`](Self::save) wrote: networks of this learner's widths.
    pub fn load(&mut self, dir: &Path) -> anyhow::Result<()> {
        let path = dir.join(STATE_FILE);
        if !path.exists() && dir.join("policy.bpk").exists() {
            bail!(
                "{} holds the state of an older trainer (burn's .bpk files), which this one \
                 does not read; start a new run, with --init-policy RUN/latest.onnx to keep the policy",
                dir.display()
            );
        }
        let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
        let mut nets = crate::netfile::decode(&bytes)
            .with_context(|| format!("reading {}", path.display()))?;
        if nets.len() != 2 {
            bail!("{}: {} networks, expected 2", path.display(), nets.len());
        }
        let (value, value_adam) = nets.pop().expect("two networks");
        let (policy, policy_adam) = nets.pop().expect("two networks");
        for (what, got, want) in [
            ("policy", &policy, &self.policy.net),
            ("value network", &value, &self.value.net),
        ] {
            if got.widths() != want.widths() {
                bail!(
                    "{}: the {what} has widths {:?}, this run's config says {:?}",
                    path.display(),
                    got.widths(),
                    want.widths()
                );
            }
        }
        self.policy.net = policy;
        self.policy.adam = policy_adam;
        self.value.net = value;
        self.value.adam = value_adam;
        Self::fold(&mut self.policy, self.layout);
        Self::fold(&mut self.value, self.layout);
        Ok(())
    }

    /// Takes the policy of a trainer ONNX file (a checkpoint or a `start_policy.onnx`),
    /// which must read this run's layout with its hidden widths.
    pub fn load_policy(&mut self, file: &Path) -> anyhow::Result<()> {
        let bytes = std::fs::read(file).with_context(|| format!("reading {}", file.display()))?;
        let (meta, mlp) = crate::onnx::import(&bytes)
            .with_context(|| format!("the policy file {}", file.display()))?;
        let mut mlp = mlp.with_context(|| format!("the policy file {}", file.display()))?;
        // A policy of a layout this run's rows begin with computes the same function here
        // with zero weights on the values after its own.
        if self.layout.extends(meta.layout) {
            mlp = mlp.with_inputs(self.layout.row_len());
        }
        if !self.layout.extends(meta.layout) || mlp.widths() != self.policy.net.widths() {
            bail!(
                "the policy in {} reads the {} layout with widths {:?}; this run's networks \
                 read {} with widths {:?}: the file must be of a run with the same [model] \
                 (or of a layout this run's rows begin with)",
                file.display(),
                meta.layout.name(),
                mlp.widths(),
                self.layout.name(),
                self.policy.net.widths()
            );
        }
        self.policy.net = mlp;
        Self::fold(&mut self.policy, self.layout);
        Ok(())
    }
}

/// The minibatches (sample indices) of each of `cfg.epochs` epochs over `n` samples, each
/// epoch a fresh shuffle (`minibatch_size` 0: the whole batch in one step).
fn shuffled_minibatches(n: usize, cfg: &PpoConfig, rng: &mut impl Rng) -> Vec<Vec<Vec<usize>>> {
    let size = if cfg.minibatch_size == 0 {
        n
    } else {
        cfg.minibatch_size.min(n)
    };
    let mut order: Vec<usize> = (0..n).collect();
    (0..cfg.epochs)
        .map(|_| {
            order.shuffle(rng);
            let mut minibatches: Vec<Vec<usize>> = Vec::new();
            for chunk in order.chunks(size) {
                // A last sliver much smaller than a minibatch adds noise, not signal.
                if chunk.len() < size / 4 && !minibatches.is_empty() {
                    continue;
                }
                // In store order: the same sum, visited front to back through memory.
                let mut minibatch = chunk.to_vec();
                minibatch.sort_unstable();
                minibatches.push(minibatch);
            }
            minibatches
        })
        .collect()
}

fn normalize(a: &mut [f32]) {
    let n = a.len() as f32;
    let mean = a.iter().sum::<f32>() / n;
    let var = a.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / n;
    let std = var.sqrt() + 1e-8;
    for x in a.iter_mut() {
        *x = (*x - mean) / std;
    }
}

/// `1 - Var(returns - values) / Var(returns)`.
pub fn explained_variance(values: &[f32], returns: &[f32]) -> f32 {
    let n = returns.len() as f64;
    if n < 2.0 {
        return 0.0;
    }
    let mean = |x: &mut dyn Iterator<Item = f64>| x.sum::<f64>() / n;
    let mr = mean(&mut returns.iter().map(|&r| r as f64));
    let vr = mean(&mut returns.iter().map(|&r| (r as f64 - mr).powi(2)));
    let diff: Vec<f64> = returns
        .iter()
        .zip(values)
        .map(|(&r, &v)| (r - v) as f64)
        .collect();
    let md = diff.iter().sum::<f64>() / n;
    let vd = diff.iter().map(|d| (d - md).powi(2)).sum::<f64>() / n;
    if vr == 0.0 {
        0.0
    } else {
        (1.0 - vd / vr) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f32, b: f64, tol: f64) {
        assert!((a as f64 - b).abs() < tol, "{a} vs {b}");
    }

    #[test]
    fn gae_by_hand() {
        // Three steps, rewards 0, 0, 1; values 0.5, 0.6, 0.7; γ = 0.9, λ = 0.8.
        let (g, l) = (0.9f32, 0.8f32);
        let mut adv = [0.0; 3];
        let mut ret = [0.0; 3];
        gae(&[0.0, 0.0, 1.0], &[0.5, 0.6, 0.7], g, l, &mut adv, &mut ret);
        // δ2 = 1 - 0.7 = 0.3; δ1 = 0 + 0.9·0.7 - 0.6 = 0.03; δ0 = 0.9·0.6 - 0.5 = 0.04.
        // A2 = 0.3; A1 = 0.03 + 0.72·0.3 = 0.246; A0 = 0.04 + 0.72·0.246 = 0.21712.
        close(adv[2], 0.3, 1e-6);
        close(adv[1], 0.246, 1e-6);
        close(adv[0], 0.21712, 1e-6);
        close(ret[0], 0.71712, 1e-6);
        close(ret[2], 1.0, 1e-6);
        // λ = 1: returns are the discounted rewards; λ = 0: one-step TD.
        gae(
            &[0.0, 0.0, 1.0],
            &[0.5, 0.6, 0.7],
            g,
            1.0,
            &mut adv,
            &mut ret,
        );
        close(ret[0], 0.81, 1e-6);
        gae(
            &[0.0, 0.0, 1.0],
            &[0.5, 0.6, 0.7],
            g,
            0.0,
            &mut adv,
            &mut ret,
        );
        close(adv[0], 0.04, 1e-6);
    }

    #[test]
    fn batch_advantages_restart_at_each_trajectory() {
        let batch = Batch {
            rewards: vec![1.0, 0.0, 2.0],
            values: vec![0.0, 0.0, 0.0],
            ends: vec![1, 3],
            actions: vec![0; 3],
            logp: vec![0.0; 3],
            ..Default::default()
        };
        let (adv, _) = batch.advantages(0.5, 1.0);
        assert_eq!(adv, vec![1.0, 1.0, 2.0]);
    }

    #[test]
    fn surrogate_clips_by_the_sign_of_the_advantage() {
        use reference::surrogate;
        // Positive advantage: gains above 1 + ε are cut off; below 1 - ε are kept.
        assert_eq!(surrogate(1.5, 2.0, 0.2), 1.2 * 2.0);
        assert_eq!(surrogate(0.5, 2.0, 0.2), 0.5 * 2.0);
        // Negative advantage: the pessimistic side, ratio below 1 - ε clipped at 0.8.
        assert_eq!(surrogate(0.5, -2.0, 0.2), 0.8 * -2.0);
        assert_eq!(surrogate(1.5, -2.0, 0.2), 1.5 * -2.0);
    }

    /// The policy loss of rows of logits through [`policy_sample`]: its mean, the means of
    /// its statistics, and the gradients (scale 1/n).
    fn sampled(
        logits: &[Vec<f64>],
        blocked: &[u8],
        actions: &[usize],
        old: &[f64],
        adv: &[f64],
        clip: f32,
        ent: f32,
    ) -> (PolicyStats, Vec<[f32; NUM_ACTIONS]>) {
        let n = logits.len() as f32;
        let mut grads = vec![[0.0f32; NUM_ACTIONS]; logits.len()];
        let sums: PolicyStats = (0..logits.len())
            .map(|i| {
                let l: Vec<f32> = logits[i].iter().map(|&v| v as f32).collect();
                policy_sample(
                    &l,
                    blocked[i],
                    actions[i],
                    old[i] as f32,
                    adv[i] as f32,
                    clip,
                    ent,
                    1.0 / n,
                    &mut grads[i],
                )
            })
            .sum();
        let mean = PolicyStats {
            loss: sums.loss / n,
            entropy: sums.entropy / n,
            approx_kl: sums.approx_kl / n,
            clip_fraction: sums.clip_fraction / n,
        };
        (mean, grads)
    }

    #[test]
    fn the_policy_loss_and_its_gradient_match_the_hand_computation() {
        let logits = vec![
            vec![0.1, 0.2, -0.3, 0.0, 0.5, -1.0],
            vec![1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            vec![-0.2, 0.4, 0.3, 0.1, 0.0, 2.0],
        ];
        let actions = [4usize, 0, 5];
        // Old log-probabilities that make ratios above, near and below 1.
        let old: Vec<f64> = logits
            .iter()
            .zip(&actions)
            .zip([-0.6, 0.05, 0.4])
            .map(|((l, &a), shift)| reference::log_softmax(l)[a] + shift)
            .collect();
        let adv = [1.5, -0.5, 2.0];
        let (clip, ent) = (0.2, 0.01);
        let expected = reference::policy_loss(&logits, &actions, &old, &adv, clip, ent);
        let (stats, grads) = sampled(&logits, &[0; 3], &actions, &old, &adv, 0.2, 0.01);
        close(stats.loss, expected, 1e-5);
        // Ratios e^0.6, e^-0.05, e^-0.4: the first and last are outside [0.8, 1.2].
        close(stats.clip_fraction, 2.0 / 3.0, 1e-6);
        let k: f64 = [0.6f64, -0.05, -0.4]
            .iter()
            .map(|r| (r.exp() - 1.0) - r)
            .sum::<f64>()
            / 3.0;
        close(stats.approx_kl, k, 1e-5);
        // The gradient, against central differences of the f64 loss.
        let h = 1e-6;
        for i in 0..3 {
            for j in 0..NUM_ACTIONS {
                let nudged = |s: f64| {
                    let mut l = logits.clone();
                    l[i][j] += s;
                    reference::policy_loss(&l, &actions, &old, &adv, clip, ent)
                };
                let numeric = (nudged(h) - nudged(-h)) / (2.0 * h);
                close(grads[i][j], numeric, 1e-4);
            }
        }
        // The value loss: 0.5 · 0.5 · (1 - 0)² and its gradient 0.5 · (1 - 0) · scale.
        let mut d = 0.0;
        close(value_sample(1.0, 0.0, 0.5, 0.5, &mut d), 0.25, 1e-7);
        close(d, 0.25, 1e-7);
        // Cross-entropy of uniform logits: ln 6, gradient (1/6 - 1) on the target.
        let mut d = [0.0; NUM_ACTIONS];
        close(
            cross_entropy_sample(&[0.0; 6], 2, 1.0, &mut d),
            6f64.ln(),
            1e-6,
        );
        close(d[2], 1.0 / 6.0 - 1.0, 1e-6);
        close(d[0], 1.0 / 6.0, 1e-6);
    }

    #[test]
    fn blocked_actions_get_no_probability_in_the_loss() {
        // Two samples with equal logits: the first with Left and Bomb blocked, the second
        // with nothing; each played action 0 at the probability the filter left it.
        let logits = vec![vec![0.0; 6], vec![0.0; 6]];
        let old = [0.25f64.ln(), (1.0f64 / 6.0).ln()];
        let (stats, grads) = sampled(
            &logits,
            &[0b10_1000, 0],
            &[0, 0],
            &old,
            &[1.0, 1.0],
            0.2,
            0.01,
        );
        // The ratio is 1 for both: nothing moved once the filter is applied alike.
        close(stats.approx_kl, 0.0, 1e-6);
        // Entropy: mean(ln 4, ln 6), finite although blocked logits are -1e9.
        close(stats.entropy, (4.0f64.ln() + 6.0f64.ln()) / 2.0, 1e-5);
        close(stats.loss, -1.0 - 0.01 * stats.entropy as f64, 1e-5);
        // No gradient reaches a blocked logit; the others' are finite.
        assert_eq!(grads[0][3], 0.0);
        assert_eq!(grads[0][5], 0.0);
        assert!(grads.iter().flatten().all(|g| g.is_finite()));
        assert!(grads[0][0] < 0.0, "the advantaged action's logit rises");
    }

    #[test]
    fn an_update_moves_towards_advantaged_actions_and_value_only_freezes_the_policy() {
        let cfg = PpoConfig {
            minibatch_size: 0,
            epochs: 4,
            ..PpoConfig::default()
        };
        let mut learner = Learner::new(&cfg, Layout::Egocentric, &[16], &[8], 1, 2);
        let f = Layout::Egocentric.row_len();
        let rows = crate::model::tests::game_rows(Layout::Egocentric, 2, 32);
        let mut batch = Batch::default();
        let policy0 = learner.policy.net.clone();
        let mut scratch = crate::nn::Scratch::default();
        let mut sparse = crate::model::SparseRow::default();
        for r in 0..32 {
            let row = &rows[r * f..(r + 1) * f];
            batch.rows.push_dense(row, learner.unread_inputs());
            sparse.set_except(row, learner.unread_inputs());
            let mut l = [0.0; NUM_ACTIONS];
            policy0.forward(&sparse.index, &sparse.value, &mut scratch, &mut l);
            let lp = reference::log_softmax(&l.map(|v| v as f64));
            let a = r % NUM_ACTIONS;
            batch.actions.push(a as u8);
            batch.blocked.push(0);
            batch.logp.push(lp[a] as f32);
            batch.values.push(0.0);
            // Action 5 (Bomb) is rewarded, everything else punished.
            batch.rewards.push(if a == 5 { 1.0 } else { -0.2 });
            batch.ends.push(r + 1);
        }
        let mut rng = rand::rngs::SmallRng::seed_from_u64(3);
        let value0 = learner.value.net.clone();
        let lr = cfg.learning_rate as f32;
        let frozen = learner.update(&batch, false, 0.0, &mut rng);
        assert_eq!(
            learner.policy.net, policy0,
            "a zero learning rate moves nothing"
        );
        assert!(frozen.minibatches > 0);
        let stats = learner.update(&batch, true, lr, &mut rng);
        assert_eq!(learner.policy.net, policy0, "value-only keeps the policy");
        assert_ne!(learner.value.net, value0, "the value network steps");
        assert!(stats.value_loss > 0.0);
        let stats = learner.update(&batch, false, lr, &mut rng);
        assert!(stats.approx_kl >= 0.0 && stats.entropy > 0.0);
        // Rows without on_board leave the folded networks folded.
        assert!(!learner.policy.net.reads_on_board(Layout::Egocentric));
        assert!(!learner.value.net.reads_on_board(Layout::Egocentric));
        let policy1 = learner.policy.net.clone();
        let mut mean_logp = |p: &crate::model::DenseMlp| {
            let mut s = 0.0;
            for r in 0..32 {
                sparse.set(&rows[r * f..(r + 1) * f]);
                let mut l = [0.0; NUM_ACTIONS];
                p.forward(&sparse.index, &sparse.value, &mut scratch, &mut l);
                s += reference::log_softmax(&l.map(|v| v as f64))[5];
            }
            s
        };
        let (after, before) = (mean_logp(&policy1), mean_logp(&policy0));
        assert!(after > before, "{after} vs {before}");
    }

    #[test]
    fn a_saved_learner_loads_back_exactly_and_other_widths_are_refused() {
        let cfg = PpoConfig::default();
        let mut a = Learner::new(&cfg, Layout::Egocentric, &[16], &[8], 1, 1);
        a.policy.adam.steps = 7;
        a.value.adam.m.layers[0].bias[0] = 0.25;
        let dir = tempfile::tempdir().unwrap();
        a.save(dir.path()).unwrap();
        let mut b = Learner::new(&cfg, Layout::Egocentric, &[16], &[8], 2, 1);
        b.load(dir.path()).unwrap();
        assert_eq!(b.policy.net, a.policy.net);
        assert_eq!(b.value.net, a.value.net);
        assert_eq!(b.policy.adam, a.policy.adam);
        assert_eq!(b.value.adam, a.value.adam);
        let mut wider = Learner::new(&cfg, Layout::Egocentric, &[32], &[8], 2, 1);
        let err = format!("{:#}", wider.load(dir.path()).unwrap_err());
        assert!(err.contains("widths"), "{err}");
    }

    #[test]
    fn a_start_policy_of_a_shorter_layout_computes_the_same_on_longer_rows() {
        let cfg = PpoConfig::default();
        let (short, long) = (Layout::EgocentricMemory, Layout::EgocentricMemoryBombers);
        let a = Learner::new(&cfg, short, &[16], &[8], 1, 1);
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("start.onnx");
        let meta = policy::Meta {
            layout: short,
            action_filter: false,
        };
        crate::onnx::write(&file, &a.policy.net, None, meta).unwrap();
        let mut b = Learner::new(&cfg, long, &[16], &[8], 2, 1);
        b.load_policy(&file).unwrap();
        assert_eq!(b.policy.net.inputs(), long.row_len());
        let rows = crate::model::tests::game_rows(long, 3, 20);
        for row in rows.chunks_exact(long.row_len()) {
            let mut row = row.to_vec();
            *row.last_mut().unwrap() = 1.0;
            let want = a.policy.net.forward_dense(&row[..short.row_len()]);
            assert_eq!(b.policy.net.forward_dense(&row), want);
        }
        // Rows that do not begin with the file's are refused.
        let mut board = Learner::new(&cfg, Layout::Board, &[16], &[8], 2, 1);
        let err = format!("{:#}", board.load_policy(&file).unwrap_err());
        assert!(err.contains("egocentric_memory layout"), "{err}");
    }
}
