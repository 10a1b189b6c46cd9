//! Vanilla clipped PPO with GAE over one cycle's batch, and the learner that owns the two
//! networks and their Adam optimizers (policy and value separate, each with its own loss).
//!
//! - [`gae`]: advantages and returns of one trajectory (it ends in a terminal step: games
//!   always end, by a result or the step limit).
//! - [`policy_loss`], [`value_loss`]: the losses on burn tensors; [`reference`](mod@reference) computes
//!   the same by hand in f64 for the tests.
//! - [`Learner::update`]: epochs × shuffled minibatches over the whole cycle's batch; with
//!   `value_only` (the warm-up) the policy is frozen and only the value network steps.

use crate::config::PpoConfig;
use crate::model::{rows_tensor, tensor_vec, Mlp, SparseRow, NUM_ACTIONS};
use crate::store::RowStore;
use agents::safety::BLOCKED_LOGIT;
use anyhow::Context;
use burn::module::Module;
use burn::optim::grad_clipping::GradientClippingConfig;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::activation::{log_softmax, softmax};
use burn::tensor::{Device, Int, Tensor, TensorData};
use features::Layout;
use policy::Choice;
use rand::seq::SliceRandom;
use rand::Rng;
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

/// What one policy loss evaluation measured.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct PolicyStats {
    pub loss: f32,
    pub entropy: f32,
    pub approx_kl: f32,
    pub clip_fraction: f32,
}

/// The clipped surrogate loss minus the entropy bonus:
/// `-mean(min(ρA, clip(ρ, 1-ε, 1+ε)A)) - c_H·mean(H)`, with `ρ = exp(logπ(a) - logπ_old(a))`.
/// `actions` is `[n, 1]`. Returns the loss and tensors of the entropy, the approximate KL
/// (`mean((ρ - 1) - log ρ)`) and the clipped fraction (all scalars).
pub fn policy_loss(
    logits: Tensor<2>,
    actions: Tensor<2, Int>,
    old_logp: Tensor<1>,
    advantages: Tensor<1>,
    clip: f32,
    entropy_coef: f32,
) -> (Tensor<1>, [Tensor<1>; 3]) {
    let [n, _] = logits.dims();
    let logp_all = log_softmax(logits.clone(), 1);
    let probs = softmax(logits, 1);
    let logp = logp_all.clone().gather(1, actions).reshape([n]);
    let log_ratio = logp - old_logp;
    let ratio = log_ratio.clone().exp();
    let s1 = ratio.clone() * advantages.clone();
    let s2 = ratio.clone().clamp(1.0 - clip, 1.0 + clip) * advantages;
    let surrogate = s1.min_pair(s2).mean();
    let entropy = (probs * logp_all).sum_dim(1).mean().neg();
    let loss = surrogate.neg() - entropy.clone().mul_scalar(entropy_coef);
    let ratio_d = ratio.detach();
    let kl = ((ratio_d.clone() - 1.0) - log_ratio.detach()).mean();
    let clipped = (ratio_d - 1.0).abs().greater_elem(clip).float().mean();
    (loss, [entropy.detach(), kl, clipped])
}

/// `c_V · 0.5 · mean((V - R)^2)`.
pub fn value_loss(values: Tensor<1>, returns: Tensor<1>, value_coef: f32) -> Tensor<1> {
    (values - returns)
        .square()
        .mean()
        .mul_scalar(0.5 * value_coef)
}

/// Supervised cross-entropy of `logits` against `targets` (`[n, 1]`): `-mean(log p(a))`.
pub fn cross_entropy(logits: Tensor<2>, targets: Tensor<2, Int>) -> Tensor<1> {
    let [n, _] = logits.dims();
    log_softmax(logits, 1)
        .gather(1, targets)
        .reshape([n])
        .mean()
        .neg()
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

fn adam(lr_clip: f32) -> ModuleOptimizer {
    let mut c = AdamConfig::new();
    if lr_clip > 0.0 {
        c = c.with_grad_clipping(Some(GradientClippingConfig::Norm(lr_clip)));
    }
    c.init()
}

/// The two networks, their optimizers and the PPO update.
pub struct Learner {
    pub device: Device,
    pub policy: Mlp,
    pub value: Mlp,
    policy_opt: ModuleOptimizer,
    value_opt: ModuleOptimizer,
    pub cfg: PpoConfig,
    /// The feature layout both networks read.
    pub layout: Layout,
    policy_hidden: Vec<usize>,
    value_hidden: Vec<usize>,
}

impl Learner {
    /// New networks with weights from `seed`.
    pub fn new(
        cfg: &PpoConfig,
        layout: Layout,
        policy_hidden: &[usize],
        value_hidden: &[usize],
        seed: u64,
    ) -> Learner {
        let device = Device::flex().autodiff();
        device.seed(seed);
        Learner {
            policy: Mlp::new(layout.row_len(), policy_hidden, NUM_ACTIONS, &device),
            value: Mlp::new(layout.row_len(), value_hidden, 1, &device),
            policy_opt: adam(cfg.max_grad_norm),
            value_opt: adam(cfg.max_grad_norm),
            cfg: cfg.clone(),
            layout,
            device,
            policy_hidden: policy_hidden.to_vec(),
            value_hidden: value_hidden.to_vec(),
        }
    }

    /// Fresh optimizer states (after imitation, before RL).
    pub fn reset_optimizers(&mut self) {
        self.policy_opt = adam(self.cfg.max_grad_norm);
        self.value_opt = adam(self.cfg.max_grad_norm);
    }

    /// One PPO update over the whole batch. With `value_only`, the policy does not change.
    ///
    /// The two networks have separate losses and optimizers, so the value network's steps
    /// run on a thread of their own beside the policy's (the same minibatches in the same
    /// order): the flex backend computes on one core per network.
    pub fn update(&mut self, batch: &Batch, value_only: bool, rng: &mut impl Rng) -> UpdateStats {
        let start = std::time::Instant::now();
        let mut stats = UpdateStats {
            samples: batch.len(),
            value_only,
            ..Default::default()
        };
        if batch.is_empty() {
            return stats;
        }
        let (advantages, returns) = batch.advantages(self.cfg.gamma, self.cfg.gae_lambda);
        stats.explained_variance = explained_variance(&batch.values, &returns);
        let Learner {
            device,
            policy,
            value,
            policy_opt,
            value_opt,
            cfg,
            layout,
            ..
        } = self;
        let data = UpdateData {
            epochs: shuffled_minibatches(batch.len(), cfg, rng),
            batch,
            advantages,
            returns,
            features: layout.row_len(),
            cfg,
            device,
        };
        let all_epochs = data.epochs.len();
        let ((value_loss_sum, value_steps), policy_sums) = if value_only {
            (data.value_steps(value, value_opt, all_epochs), None)
        } else if data.cfg.target_kl > 0.0 {
            // Early stopping decides the value network's epochs too: one after the other.
            let p = data.policy_steps(policy, policy_opt);
            (data.value_steps(value, value_opt, p.epochs), Some(p))
        } else {
            std::thread::scope(|scope| {
                let v = scope.spawn(|| data.value_steps(value, value_opt, all_epochs));
                let p = data.policy_steps(policy, policy_opt);
                (v.join().expect("the value update does not panic"), Some(p))
            })
        };
        stats.minibatches = value_steps;
        stats.value_loss = value_loss_sum / value_steps.max(1) as f32;
        if let Some(p) = policy_sums {
            let steps = p.steps.max(1) as f32;
            stats.policy_loss = p.loss / steps;
            stats.entropy = p.entropy / steps;
            stats.approx_kl = p.approx_kl / steps;
            stats.clip_fraction = p.clip_fraction / steps;
        }
        stats.seconds = start.elapsed().as_secs_f64();
        stats
    }

    /// One supervised step of the policy towards `targets` (imitation). Returns the loss.
    pub fn supervised_step(&mut self, rows: Vec<f32>, targets: &[u8], lr: f64) -> f32 {
        let n = targets.len();
        let x = rows_tensor(rows, self.layout.row_len(), &self.device);
        let t: Vec<i64> = targets.iter().map(|&a| a as i64).collect();
        let t = Tensor::<2, Int>::from_data(TensorData::new(t, [n, 1]), &self.device);
        let loss = cross_entropy(self.policy.forward(x), t);
        let value = loss.clone().into_scalar::<f32>();
        let grads = GradientsParams::from_grads(loss.backward(), &self.policy);
        self.policy = self.policy_opt.step(lr, self.policy.clone(), grads);
        value
    }

    /// Greedy actions of the policy for rows (batched, for accuracy measurements).
    pub fn greedy(&self, rows: Vec<f32>) -> Vec<u8> {
        let x = rows_tensor(
            rows,
            self.layout.row_len(),
            &self.device.clone().without_autodiff(),
        );
        let policy = self.policy.valid();
        let logits = tensor_vec(policy.forward(x));
        logits
            .chunks_exact(NUM_ACTIONS)
            .map(|l| {
                let l: &policy::Logits = l.try_into().expect("six logits");
                // A NaN row (never from a trained net) counts as Stop, a wrong answer.
                policy::decision::greedy(l).unwrap_or(0) as u8
            })
            .collect()
    }

    /// Saves networks and optimizer states into `dir`.
    pub fn save(&self, dir: &Path) -> anyhow::Result<()> {
        std::fs::create_dir_all(dir)?;
        let e = |what: &str| format!("saving {what} in {}", dir.display());
        self.policy
            .clone()
            .save_file(dir.join("policy.bpk"))
            .map_err(|x| anyhow::anyhow!("{x:?}"))
            .with_context(|| e("the policy"))?;
        self.value
            .clone()
            .save_file(dir.join("value.bpk"))
            .map_err(|x| anyhow::anyhow!("{x:?}"))
            .with_context(|| e("the value network"))?;
        self.policy_opt
            .save(dir.join("policy_optim.bpk"))
            .map_err(|x| anyhow::anyhow!("{x:?}"))
            .with_context(|| e("the policy optimizer"))?;
        self.value_opt
            .save(dir.join("value_optim.bpk"))
            .map_err(|x| anyhow::anyhow!("{x:?}"))
            .with_context(|| e("the value optimizer"))?;
        Ok(())
    }

    /// Loads what [`save`](Self::save) wrote (networks of the same widths).
    pub fn load(&mut self, dir: &Path) -> anyhow::Result<()> {
        let e = |what: &str| format!("loading {what} from {}", dir.display());
        let fresh = Learner::new(
            &self.cfg,
            self.layout,
            &self.policy_hidden,
            &self.value_hidden,
            0,
        );
        self.policy = fresh
            .policy
            .try_load_file(dir.join("policy.bpk"))
            .map_err(|x| anyhow::anyhow!("{x:?}"))
            .with_context(|| e("the policy"))?;
        self.value = fresh
            .value
            .try_load_file(dir.join("value.bpk"))
            .map_err(|x| anyhow::anyhow!("{x:?}"))
            .with_context(|| e("the value network"))?;
        let po = dir.join("policy_optim.bpk");
        if po.exists() {
            self.policy_opt = adam(self.cfg.max_grad_norm)
                .load(&po)
                .map_err(|x| anyhow::anyhow!("{x:?}"))
                .with_context(|| e("the policy optimizer"))?;
        }
        let vo = dir.join("value_optim.bpk");
        if vo.exists() {
            self.value_opt = adam(self.cfg.max_grad_norm)
                .load(&vo)
                .map_err(|x| anyhow::anyhow!("{x:?}"))
                .with_context(|| e("the value optimizer"))?;
        }
        Ok(())
    }

    /// Loads only the policy network from a `policy.bpk` file.
    pub fn load_policy(&mut self, file: &Path) -> anyhow::Result<()> {
        let fresh = Learner::new(
            &self.cfg,
            self.layout,
            &self.policy_hidden,
            &self.value_hidden,
            0,
        );
        self.policy = fresh
            .policy
            .try_load_file(file)
            .map_err(|x| anyhow::anyhow!("{x:?}"))
            .with_context(|| {
                format!(
                    "loading the policy from {} (this run's networks read the {} layout, {} \
                     features, and have hidden widths {:?}: the file must be of a run with \
                     the same [model])",
                    file.display(),
                    self.layout.name(),
                    self.layout.row_len(),
                    self.policy_hidden
                )
            })?;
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
                minibatches.push(chunk.to_vec());
            }
            minibatches
        })
        .collect()
}

/// What every minibatch step of one update reads: the batch, its advantages and returns,
/// and the minibatches of each epoch, drawn up front so that the policy's and the value
/// network's steps (on two threads) see the same ones in the same order.
struct UpdateData<'a> {
    batch: &'a Batch,
    advantages: Vec<f32>,
    returns: Vec<f32>,
    epochs: Vec<Vec<Vec<usize>>>,
    features: usize,
    cfg: &'a PpoConfig,
    device: &'a Device,
}

/// Sums over the policy's minibatch steps of one update.
#[derive(Default)]
struct PolicySums {
    loss: f32,
    entropy: f32,
    approx_kl: f32,
    clip_fraction: f32,
    steps: usize,
    /// Epochs begun (fewer than planned when the target KL stopped them).
    epochs: usize,
}

impl UpdateData<'_> {
    /// Value-network steps over the minibatches of the first `epochs` epochs: the sum of
    /// their losses and their number.
    fn value_steps(
        &self,
        value: &mut Mlp,
        opt: &mut ModuleOptimizer,
        epochs: usize,
    ) -> (f32, usize) {
        let (mut loss_sum, mut steps) = (0.0f32, 0usize);
        let mut buf = Vec::new();
        for idx in self.epochs.iter().take(epochs).flatten() {
            let x = dense_rows(self.batch, idx, self.features, &mut buf, self.device);
            let predicted = value.forward(x).reshape([idx.len()]);
            let returns = gather(idx, &self.returns, self.device);
            let loss = value_loss(predicted, returns, self.cfg.value_coef);
            loss_sum += loss.clone().into_scalar::<f32>();
            let grads = GradientsParams::from_grads(loss.backward(), &*value);
            *value = opt.step(self.cfg.learning_rate, value.clone(), grads);
            steps += 1;
        }
        (loss_sum, steps)
    }

    /// Policy steps, epoch by epoch; with a target KL, no further epoch once an epoch's
    /// mean approximate KL exceeds it.
    fn policy_steps(&self, policy: &mut Mlp, opt: &mut ModuleOptimizer) -> PolicySums {
        let mut sums = PolicySums::default();
        let mut buf = Vec::new();
        for minibatches in &self.epochs {
            sums.epochs += 1;
            let mut epoch_kl = 0.0f32;
            for idx in minibatches {
                let (loss, [entropy, approx_kl, clipped]) =
                    self.policy_loss_on(policy, idx, &mut buf);
                sums.loss += loss.clone().into_scalar::<f32>();
                sums.entropy += entropy.into_scalar::<f32>();
                let kl = approx_kl.into_scalar::<f32>();
                sums.approx_kl += kl;
                epoch_kl += kl;
                sums.clip_fraction += clipped.into_scalar::<f32>();
                let grads = GradientsParams::from_grads(loss.backward(), &*policy);
                *policy = opt.step(self.cfg.learning_rate, policy.clone(), grads);
                sums.steps += 1;
            }
            let target = self.cfg.target_kl;
            if target > 0.0
                && !minibatches.is_empty()
                && epoch_kl / minibatches.len() as f32 > target
            {
                break;
            }
        }
        sums
    }

    /// [`policy_loss`] of minibatch `idx` under `policy`, scored behind the action filter
    /// as the samples were played, with its advantages normalized when the config asks.
    fn policy_loss_on(
        &self,
        policy: &Mlp,
        idx: &[usize],
        buf: &mut Vec<f32>,
    ) -> (Tensor<1>, [Tensor<1>; 3]) {
        let (batch, device) = (self.batch, self.device);
        let x = dense_rows(batch, idx, self.features, buf, device);
        let actions: Vec<i64> = idx.iter().map(|&i| batch.actions[i] as i64).collect();
        let actions = Tensor::<2, Int>::from_data(TensorData::new(actions, [idx.len(), 1]), device);
        let mut advantages: Vec<f32> = idx.iter().map(|&i| self.advantages[i]).collect();
        if self.cfg.normalize_advantages && advantages.len() > 1 {
            normalize(&mut advantages);
        }
        let advantages = Tensor::from_data(TensorData::new(advantages, [idx.len()]), device);
        let old_logp = gather(idx, &batch.logp, device);
        let mut logits = policy.forward(x);
        if idx.iter().any(|&i| batch.blocked[i] != 0) {
            logits = logits + blocked_offsets(batch, idx, device);
        }
        policy_loss(
            logits,
            actions,
            old_logp,
            advantages,
            self.cfg.clip,
            self.cfg.entropy_coef,
        )
    }
}

/// Dense `[idx.len(), features]` rows of the batch.
fn dense_rows(
    batch: &Batch,
    idx: &[usize],
    features: usize,
    buf: &mut Vec<f32>,
    device: &Device,
) -> Tensor<2> {
    buf.clear();
    buf.resize(idx.len() * features, 0.0);
    for (k, &i) in idx.iter().enumerate() {
        batch
            .rows
            .write_dense(i, &mut buf[k * features..(k + 1) * features]);
    }
    rows_tensor(std::mem::take(buf), features, device)
}

/// `[n, 6]`: [`BLOCKED_LOGIT`] where the filter blocked an action when it was played, else
/// 0 — added to the logits, it puts the update's policy behind the same filter.
fn blocked_offsets(batch: &Batch, idx: &[usize], device: &Device) -> Tensor<2> {
    let v: Vec<f32> = idx
        .iter()
        .flat_map(|&i| {
            let bits = batch.blocked[i];
            (0..NUM_ACTIONS).map(move |a| {
                if bits & (1 << a) != 0 {
                    BLOCKED_LOGIT
                } else {
                    0.0
                }
            })
        })
        .collect();
    Tensor::from_data(TensorData::new(v, [idx.len(), NUM_ACTIONS]), device)
}

fn gather(idx: &[usize], src: &[f32], device: &Device) -> Tensor<1> {
    let v: Vec<f32> = idx.iter().map(|&i| src[i]).collect();
    Tensor::from_data(TensorData::new(v, [idx.len()]), device)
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

    #[test]
    fn tensor_losses_match_the_hand_computation() {
        let device = Device::flex();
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
        let flat: Vec<f32> = logits.iter().flatten().map(|&v| v as f32).collect();
        let lt = Tensor::<2>::from_data(TensorData::new(flat, [3, 6]), &device);
        let at = Tensor::<2, Int>::from_data(
            TensorData::new(
                actions.iter().map(|&a| a as i64).collect::<Vec<_>>(),
                [3, 1],
            ),
            &device,
        );
        let ot = Tensor::<1>::from_data(
            TensorData::new(old.iter().map(|&v| v as f32).collect::<Vec<_>>(), [3]),
            &device,
        );
        let advt = Tensor::<1>::from_data(
            TensorData::new(adv.iter().map(|&v| v as f32).collect::<Vec<_>>(), [3]),
            &device,
        );
        let (loss, [_, kl, clipped]) = policy_loss(lt, at, ot, advt, clip as f32, ent as f32);
        close(loss.into_scalar::<f32>(), expected, 1e-5);
        // Ratios e^0.6, e^-0.05, e^-0.4: the first and last are outside [0.8, 1.2].
        close(clipped.into_scalar::<f32>(), 2.0 / 3.0, 1e-6);
        let k: f64 = [0.6f64, -0.05, -0.4]
            .iter()
            .map(|r| (r.exp() - 1.0) - r)
            .sum::<f64>()
            / 3.0;
        close(kl.into_scalar::<f32>(), k, 1e-5);

        let v = Tensor::<1>::from_data(TensorData::new(vec![1.0f32, 2.0], [2]), &device);
        let r = Tensor::<1>::from_data(TensorData::new(vec![0.0f32, 4.0], [2]), &device);
        // 0.5 · 0.5 · mean(1, 4) = 0.625.
        close(value_loss(v, r, 0.5).into_scalar::<f32>(), 0.625, 1e-6);
    }

    #[test]
    fn blocked_actions_get_no_probability_in_the_loss() {
        let device = Device::flex();
        // Two samples: the first with Left and Bomb blocked, the second with nothing.
        let batch = Batch {
            actions: vec![0, 0],
            blocked: vec![0b10_1000, 0],
            ..Default::default()
        };
        let offsets = blocked_offsets(&batch, &[0, 1], &device);
        let logits = Tensor::<2>::zeros([2, NUM_ACTIONS], &device) + offsets;
        let lp = tensor_vec(log_softmax(logits.clone(), 1));
        // Four actions left in the first row: each ln(1/4); all six in the second.
        for a in 0..NUM_ACTIONS {
            if a == 3 || a == 5 {
                assert!(lp[a] < -1e8, "blocked action {a}: {}", lp[a]);
            } else {
                close(lp[a], 0.25f64.ln(), 1e-5);
            }
            close(lp[NUM_ACTIONS + a], (1.0f64 / 6.0).ln(), 1e-5);
        }
        let actions = Tensor::<2, Int>::from_data(TensorData::new(vec![0i64, 0], [2, 1]), &device);
        let old = Tensor::<1>::from_data(
            TensorData::new(vec![(0.25f32).ln(), (1.0f32 / 6.0).ln()], [2]),
            &device,
        );
        let adv = Tensor::<1>::from_data(TensorData::new(vec![1.0f32, 1.0], [2]), &device);
        let (loss, [entropy, kl, _]) = policy_loss(logits, actions, old, adv, 0.2, 0.0);
        // The ratio is 1 for both: nothing moved once the filter is applied alike.
        close(loss.into_scalar::<f32>(), -1.0, 1e-5);
        close(kl.into_scalar::<f32>(), 0.0, 1e-6);
        // Entropy: mean(ln 4, ln 6), finite although blocked logits are -1e9.
        let h = entropy.into_scalar::<f32>();
        close(h, (4.0f64.ln() + 6.0f64.ln()) / 2.0, 1e-5);
    }

    #[test]
    fn an_update_moves_towards_advantaged_actions_and_value_only_freezes_the_policy() {
        let cfg = PpoConfig {
            minibatch_size: 0,
            epochs: 4,
            ..PpoConfig::default()
        };
        let mut learner = Learner::new(&cfg, Layout::Egocentric, &[16], &[8], 1);
        let f = Layout::Egocentric.row_len();
        let rows = crate::model::tests::game_rows(Layout::Egocentric, 2, 32);
        let mut batch = Batch::default();
        let policy0 = learner.policy.to_dense();
        let mut scratch = crate::model::Scratch::default();
        let mut sparse = crate::model::SparseRow::default();
        for r in 0..32 {
            let row = &rows[r * f..(r + 1) * f];
            batch.rows.push_dense(row);
            sparse.set(row);
            let mut l = [0.0; NUM_ACTIONS];
            policy0.forward(&sparse, &mut scratch, &mut l);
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
        use rand::SeedableRng;
        let stats = learner.update(&batch, true, &mut rng);
        assert_eq!(
            learner.policy.to_dense(),
            policy0,
            "value-only keeps the policy"
        );
        assert!(stats.value_loss > 0.0);
        let stats = learner.update(&batch, false, &mut rng);
        assert!(stats.approx_kl >= 0.0 && stats.entropy > 0.0);
        let policy1 = learner.policy.to_dense();
        let mut mean_logp = |p: &crate::model::DenseMlp| {
            let mut s = 0.0;
            for r in 0..32 {
                sparse.set(&rows[r * f..(r + 1) * f]);
                let mut l = [0.0; NUM_ACTIONS];
                p.forward(&sparse, &mut scratch, &mut l);
                s += reference::log_softmax(&l.map(|v| v as f64))[5];
            }
            s
        };
        let (after, before) = (mean_logp(&policy1), mean_logp(&policy0));
        assert!(after > before, "{after} vs {before}");
    }
}
