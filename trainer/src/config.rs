//! Every hyperparameter of a run in one struct, [`Config`], with the paper's values as
//! defaults (CleanRL style: what a run used is this struct, written into its run
//! directory as `config.toml`).
//!
//! A `--config FILE` TOML names any subset of the fields; the rest keep their defaults.
//! Unknown fields are refused with their name, so a typo never silently trains with a
//! default.

use features::reward::RewardConfig;
use features::Layout;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The networks (policy and value are separate; neither uses dropout).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelConfig {
    /// The feature layout both networks read (`egocentric_memory`, `egocentric` or `board`,
    /// see `features::Layout`), written into every checkpoint's metadata. The
    /// default remembers where enemies were last seen: against SmartSimple-NoBomb it won
    /// 0.548 where `egocentric` won 0.438 (docs/trainer.md).
    pub features: Layout,
    /// Hidden layer widths of the policy MLP (ReLU after each).
    pub policy_hidden: Vec<usize>,
    /// Hidden layer widths of the value MLP.
    pub value_hidden: Vec<usize>,
}

impl Default for ModelConfig {
    fn default() -> Self {
        ModelConfig {
            features: Layout::EgocentricMemory,
            policy_hidden: vec![128, 128],
            value_hidden: vec![64, 64],
        }
    }
}

/// Supervised imitation of SimpleAgent before RL.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImitationConfig {
    /// SimpleAgent games played (paper: 50,000). 0 skips imitation.
    pub games: u64,
    /// Fraction of the games held out for measuring action accuracy.
    pub holdout_fraction: f64,
    /// Each recorded (observation, action) pair is kept with this probability (1: all).
    pub keep_probability: f64,
    /// Passes over the recorded samples.
    pub epochs: usize,
    pub batch_size: usize,
    pub learning_rate: f64,
    /// Games played per chunk (samples are shuffled within a chunk, then trained on).
    pub chunk_games: u64,
}

impl Default for ImitationConfig {
    fn default() -> Self {
        ImitationConfig {
            games: 50_000,
            holdout_fraction: 0.02,
            keep_probability: 0.5,
            epochs: 1,
            batch_size: 512,
            learning_rate: 0.001,
            chunk_games: 2_000,
        }
    }
}

/// Clipped PPO with GAE.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PpoConfig {
    /// Games played in parallel per cycle; each cycle's update uses all their trajectories
    /// (64 games, two learning seats each: 128 trajectories).
    pub games_per_cycle: usize,
    pub learning_rate: f64,
    /// Discount factor γ.
    pub gamma: f32,
    /// GAE λ.
    pub gae_lambda: f32,
    /// PPO's ratio clip ε.
    pub clip: f32,
    /// Passes over each cycle's samples.
    pub epochs: usize,
    /// Samples per gradient step (0: the whole cycle's batch in one step).
    pub minibatch_size: usize,
    /// Weight of the entropy bonus in the policy loss.
    pub entropy_coef: f32,
    /// Weight of the value loss (the value network has its own optimizer, so this scales
    /// its step).
    pub value_coef: f32,
    /// Gradient norm clip of each network's step (0: none).
    pub max_grad_norm: f32,
    /// Normalize advantages over each minibatch.
    pub normalize_advantages: bool,
    /// Stop a cycle's epochs early when the approximate KL exceeds this (0: never).
    pub target_kl: f32,
    /// The learning rate falls linearly over the run's games, from `learning_rate` at the
    /// first to `learning_rate × final_lr_fraction` at the last (CleanRL's `anneal_lr` is
    /// 0). 1, the paper's: constant.
    pub final_lr_fraction: f64,
}

impl PpoConfig {
    /// The learning rate of both networks' steps at `progress` (games played over the
    /// run's total, 0 to 1).
    pub fn learning_rate_at(&self, progress: f64) -> f64 {
        let p = progress.clamp(0.0, 1.0);
        self.learning_rate * (1.0 - (1.0 - self.final_lr_fraction) * p)
    }
}

impl Default for PpoConfig {
    fn default() -> Self {
        PpoConfig {
            games_per_cycle: 64,
            learning_rate: 0.001,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip: 0.2,
            epochs: 1,
            minibatch_size: 4096,
            entropy_coef: 0.01,
            value_coef: 0.5,
            max_grad_norm: 0.5,
            normalize_advantages: true,
            target_kl: 0.0,
            final_lr_fraction: 1.0,
        }
    }
}

/// Everything a run uses.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Seed of everything: boards, agents, sampling, initial weights.
    pub seed: u64,
    /// The curriculum preset (`agent0`, `agent20`, `agent40`, `agent60`, `focus`, `incrm`,
    /// `ppo18`) unless `curriculum_file` is set.
    pub preset: String,
    /// A custom curriculum (TOML), used instead of the preset when set.
    pub curriculum_file: Option<PathBuf>,
    /// RL games in all, the value-only warm-up included (paper: 100,000, of which 5,000
    /// warm-up); a curriculum of another total is scaled to it.
    pub budget: u64,
    /// Worker threads for games (0: the machine's cores).
    pub threads: usize,
    /// Write an ONNX checkpoint (and resume state) every this many games, and at each
    /// phase's end.
    pub checkpoint_every: u64,
    /// The PPO-18 opponent's ONNX file; when absent, a frozen copy of the policy the RL
    /// phase starts from (the imitation policy) plays PPO-18.
    pub ppo18_policy: Option<PathBuf>,
    /// Start from this policy file (a trainer checkpoint directory's `policy.bpk`) instead
    /// of imitation.
    pub init_policy: Option<PathBuf>,
    /// The learning team plays behind SmartSimple's action filter (definitely suicidal
    /// actions blocked, in rollouts and in the update alike), and its checkpoints ask the
    /// server for the same filter. Not in the paper (default off); see docs/trainer.md.
    pub action_filter: bool,
    pub model: ModelConfig,
    pub reward: RewardConfig,
    pub imitation: ImitationConfig,
    pub ppo: PpoConfig,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            seed: 1,
            preset: "agent0".into(),
            curriculum_file: None,
            budget: 100_000,
            threads: 0,
            checkpoint_every: 5_000,
            ppo18_policy: None,
            init_policy: None,
            action_filter: false,
            model: ModelConfig::default(),
            reward: RewardConfig::default(),
            imitation: ImitationConfig::default(),
            ppo: PpoConfig::default(),
        }
    }
}

impl Config {
    /// The config in a TOML file (fields not named keep their defaults).
    pub fn load(path: &Path) -> anyhow::Result<Config> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| anyhow::anyhow!("reading config {}: {e}", path.display()))?;
        Config::from_toml(&text).map_err(|e| anyhow::anyhow!("config {}: {e}", path.display()))
    }

    /// The config of a TOML text.
    pub fn from_toml(text: &str) -> anyhow::Result<Config> {
        let config: Config = toml::from_str(text).map_err(|e| anyhow::anyhow!("{e}"))?;
        config.validate()?;
        Ok(config)
    }

    /// The config as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("a config always serializes")
    }

    /// Checks values that would make training meaningless or impossible.
    pub fn validate(&self) -> anyhow::Result<()> {
        use anyhow::bail;
        let p = &self.ppo;
        if p.games_per_cycle == 0 {
            bail!("ppo.games_per_cycle must be at least 1");
        }
        if p.epochs == 0 {
            bail!("ppo.epochs must be at least 1");
        }
        if !(0.0..=1.0).contains(&p.gamma) || !(0.0..=1.0).contains(&p.gae_lambda) {
            bail!("ppo.gamma and ppo.gae_lambda must lie in [0, 1]");
        }
        if p.clip <= 0.0 {
            bail!("ppo.clip must be positive");
        }
        if p.learning_rate <= 0.0 || self.imitation.learning_rate <= 0.0 {
            bail!("learning rates must be positive");
        }
        if !(0.0..=1.0).contains(&p.final_lr_fraction) {
            bail!("ppo.final_lr_fraction must lie in [0, 1]");
        }
        if self.imitation.batch_size == 0 || self.imitation.chunk_games == 0 {
            bail!("imitation.batch_size and imitation.chunk_games must be at least 1");
        }
        if !(0.0..1.0).contains(&self.imitation.holdout_fraction) {
            bail!("imitation.holdout_fraction must lie in [0, 1)");
        }
        if !(0.0..=1.0).contains(&self.imitation.keep_probability)
            || self.imitation.keep_probability == 0.0
        {
            bail!("imitation.keep_probability must lie in (0, 1]");
        }
        if self.checkpoint_every == 0 {
            bail!("checkpoint_every must be at least 1");
        }
        if self.budget == 0 {
            bail!("budget must be at least 1 game");
        }
        if self.model.policy_hidden.contains(&0) || self.model.value_hidden.contains(&0) {
            bail!("hidden layer widths must be at least 1");
        }
        for name in &self.reward.threat_against {
            let canon = crate::curriculum::canonical_opponent(name)
                .map_err(|e| anyhow::anyhow!("reward.threat_against: {e}"))?;
            if &canon != name {
                bail!("reward.threat_against: write '{canon}' for '{name}'");
            }
        }
        Ok(())
    }

    /// What the run's checkpoints say to whoever plays them: layout and action filter.
    pub fn meta(&self) -> policy::Meta {
        policy::Meta {
            layout: self.model.features,
            action_filter: self.action_filter,
        }
    }

    /// Worker threads to use.
    pub fn worker_threads(&self) -> usize {
        if self.threads > 0 {
            self.threads
        } else {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers() {
        let c = Config::default();
        assert_eq!(c.budget, 100_000);
        assert_eq!(c.imitation.games, 50_000);
        assert_eq!(c.ppo.games_per_cycle, 64);
        assert_eq!(c.ppo.learning_rate, 0.001);
        assert_eq!(c.ppo.gamma, 0.99);
        assert_eq!(c.ppo.gae_lambda, 0.95);
        assert_eq!(c.reward.env_weight, 0.5);
        assert_eq!(c.reward.own_death, -1.0);
        assert_eq!(c.ppo.learning_rate_at(0.7), 0.001);
    }

    #[test]
    fn an_annealed_learning_rate_falls_linearly_to_its_final_fraction() {
        let ppo = PpoConfig {
            learning_rate: 0.002,
            final_lr_fraction: 0.25,
            ..PpoConfig::default()
        };
        assert_eq!(ppo.learning_rate_at(0.0), 0.002);
        assert!((ppo.learning_rate_at(0.5) - 0.00125).abs() < 1e-12);
        assert!((ppo.learning_rate_at(1.0) - 0.0005).abs() < 1e-12);
        assert!((ppo.learning_rate_at(3.0) - 0.0005).abs() < 1e-12);
        let err = Config::from_toml("[ppo]\nfinal_lr_fraction = 1.5\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("final_lr_fraction"), "{err}");
    }

    #[test]
    fn toml_round_trips_and_partial_files_keep_defaults() {
        let c = Config::default();
        assert_eq!(Config::from_toml(&c.to_toml()).unwrap(), c);
        let partial = Config::from_toml("budget = 640\n[ppo]\nepochs = 3\n").unwrap();
        assert_eq!(partial.budget, 640);
        assert_eq!(partial.ppo.epochs, 3);
        assert_eq!(partial.ppo.clip, 0.2);
    }

    #[test]
    fn unknown_and_bad_fields_are_named() {
        let err = Config::from_toml("[ppo]\nepoch = 3\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("epoch"), "{err}");
        let err = Config::from_toml("[ppo]\nepochs = \"x\"\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("epochs"), "{err}");
        let err = Config::from_toml("[ppo]\nepochs = 0\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("ppo.epochs"), "{err}");
        let threat =
            |names: &str| Config::from_toml(&format!("[reward]\nthreat_against = [{names}]\n"));
        assert!(threat("\"smart_simple_nobomb\", \"static\"").is_ok());
        let err = threat("\"nobody\"").unwrap_err().to_string();
        assert!(
            err.contains("threat_against") && err.contains("nobody"),
            "{err}"
        );
        let err = threat("\"SS-NB\"").unwrap_err().to_string();
        assert!(err.contains("'smart_simple_nobomb'"), "{err}");
    }
}
