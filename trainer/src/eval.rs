//! Evaluation: a policy file against each opponent — wins, losses and ties of the
//! learning team with 95% Wilson intervals (the engine's [`Rate`]), game length, the
//! intermediate rewards by kind, and the jitter measure of ablation A3 per 50-step bin.

use crate::curriculum::{canonical_opponent, PAST};
use crate::rollout::{self, GameSpec, PlayOptions, Players, PolicyNet};
use crate::study::{self, HuntSummary};
use agents::battle::Rate;
use features::reward::RewardConfig;
use policy::Pick;
use serde::Serialize;
use std::sync::Arc;

/// How to evaluate.
#[derive(Clone, Debug)]
pub struct EvalSpec {
    pub opponents: Vec<String>,
    pub games: u64,
    pub seed: u64,
    pub threads: usize,
    /// How the evaluated policy picks its actions.
    pub pick: Pick,
    /// The learning team's start stats (ablation A2).
    pub start: Option<rules::StartStats>,
}

/// The results against one opponent.
#[derive(Clone, Debug, Serialize)]
pub struct OpponentResult {
    pub opponent: String,
    pub games: u64,
    pub wins: Rate,
    pub losses: Rate,
    pub ties: Rate,
    pub mean_length: f64,
    pub explore_reward: f64,
    pub wood_reward: f64,
    pub powerup_reward: f64,
    pub kills_per_game: f64,
    /// Fraction of the learning seats' steps that were jitter, per 50-step bin.
    pub jitter: Vec<f64>,
    /// Per 50-step bin: the learning seats' steps that were jitter, and all their steps
    /// (what `jitter` is the ratio of; pooled over opponents by [`jitter_markdown`]).
    pub jitter_steps: Vec<[u64; 2]>,
    /// The hunt study ([`crate::study`]) of the wins, the ties and the losses.
    pub hunt: Vec<(&'static str, HuntSummary)>,
    pub seconds: f64,
}

/// Plays `spec.games` games against each opponent.
pub fn evaluate(
    policy: Arc<PolicyNet>,
    ppo18: Option<Arc<PolicyNet>>,
    spec: &EvalSpec,
) -> anyhow::Result<Vec<OpponentResult>> {
    let mut out = Vec::new();
    let players = Players {
        policy,
        value: None,
        ppo18,
        past: Vec::new(),
        pick: spec.pick,
        ppo18_pick: Pick::Sample,
        learner_start: spec.start,
    };
    for name in &spec.opponents {
        let opponent = canonical_opponent(name).map_err(|e| anyhow::anyhow!(e))?;
        if opponent == "ppo18" && players.ppo18.is_none() {
            anyhow::bail!("evaluating against ppo18 needs --ppo18 FILE");
        }
        if opponent == PAST {
            anyhow::bail!(
                "'{}' is a training opponent only (a run's own checkpoints); evaluate against \
                 one of them with --ppo18 FILE and the opponent ppo18",
                PAST
            );
        }
        let specs: Vec<GameSpec> = (0..spec.games)
            .map(|i| GameSpec {
                index: i,
                opponent: opponent.clone(),
            })
            .collect();
        let t = std::time::Instant::now();
        let (summaries, _, _) = rollout::play(
            &specs,
            spec.seed,
            &players,
            &RewardConfig::default(),
            spec.threads,
            PlayOptions::EVALUATION,
        )?;
        let n = summaries.len();
        let count = |r: &str| summaries.iter().filter(|s| s.result == r).count();
        let mean = |f: &dyn Fn(&rollout::GameSummary) -> f64| {
            summaries.iter().map(f).sum::<f64>() / n.max(1) as f64
        };
        let mut bins: Vec<[u64; 2]> = Vec::new();
        for s in &summaries {
            for (i, b) in s.jitter_bins.iter().enumerate() {
                if bins.len() <= i {
                    bins.resize(i + 1, [0, 0]);
                }
                bins[i][0] += b[0] as u64;
                bins[i][1] += b[1] as u64;
            }
        }
        out.push(OpponentResult {
            opponent,
            games: n as u64,
            wins: Rate::of(count("win"), n),
            losses: Rate::of(count("loss"), n),
            ties: Rate::of(count("tie"), n),
            mean_length: mean(&|s| s.length as f64),
            explore_reward: mean(&|s| s.explore_reward as f64),
            wood_reward: mean(&|s| s.wood_reward as f64),
            powerup_reward: mean(&|s| s.powerup_reward as f64),
            kills_per_game: mean(&|s| s.kills as f64),
            jitter: bins.iter().map(|&b| jitter_fraction(b)).collect(),
            jitter_steps: bins,
            hunt: ["win", "tie", "loss"]
                .map(|r| {
                    let hunts = summaries.iter().filter(|s| s.result == r);
                    (r, HuntSummary::of(hunts.filter_map(|s| s.hunt.as_ref())))
                })
                .to_vec(),
            seconds: t.elapsed().as_secs_f64(),
        });
    }
    Ok(out)
}

/// The results as the paper's table (Markdown).
pub fn markdown(results: &[OpponentResult]) -> String {
    let pct = |r: &Rate| format!("{:.3} [{:.3}, {:.3}]", r.rate, r.low, r.high);
    let mut s = String::from(
        "| opponent | games | win [95% CI] | loss [95% CI] | tie [95% CI] | length | explore | wood | power-ups |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in results {
        s += &format!(
            "| {} | {} | {} | {} | {} | {:.1} | {:.3} | {:.3} | {:.3} |\n",
            r.opponent,
            r.games,
            pct(&r.wins),
            pct(&r.losses),
            pct(&r.ties),
            r.mean_length,
            r.explore_reward,
            r.wood_reward,
            r.powerup_reward
        );
    }
    s
}

/// The hunt study of every opponent (Markdown, see [`study::markdown`]).
pub fn hunt_markdown(results: &[OpponentResult]) -> String {
    let rows: Vec<_> = results
        .iter()
        .flat_map(|r| {
            r.hunt
                .iter()
                .map(|(k, h)| (r.opponent.clone(), *k, h.clone()))
        })
        .collect();
    study::markdown(&rows)
}

/// Jitter steps over steps (0 for an empty bin).
fn jitter_fraction([jitter, steps]: [u64; 2]) -> f64 {
    if steps == 0 {
        0.0
    } else {
        jitter as f64 / steps as f64
    }
}

/// Ablation A3 as a Markdown table: the fraction of the learning seats' steps that were
/// jitter (alternating between two cells, or standing still over 40 steps), per 50-step bin
/// of the game, one row per opponent and a row `all` pooling the steps of every game (the
/// data of the paper's figure, which averages over 2,000 games, 500 per opponent). A bin no
/// game of a row reached shows `–`.
pub fn jitter_markdown(results: &[OpponentResult]) -> String {
    let bins = results
        .iter()
        .map(|r| r.jitter_steps.len())
        .max()
        .unwrap_or(0);
    let mut md = String::from("| opponent |");
    for b in 0..bins {
        let start = b * rollout::JITTER_BIN;
        md += &format!(" {}–{} |", start, start + rollout::JITTER_BIN - 1);
    }
    md += &format!("\n|---|{}\n", "---|".repeat(bins));
    let mut all = vec![[0u64; 2]; bins];
    let mut row = |name: &str, steps: &[[u64; 2]]| {
        md += &format!("| {name} |");
        for b in 0..bins {
            match steps.get(b) {
                Some(&c) if c[1] > 0 => md += &format!(" {:.3} |", jitter_fraction(c)),
                _ => md += " – |",
            }
        }
        md += "\n";
    };
    for r in results {
        row(&r.opponent, &r.jitter_steps);
        for (a, c) in all.iter_mut().zip(&r.jitter_steps) {
            a[0] += c[0];
            a[1] += c[1];
        }
    }
    if results.len() > 1 {
        row("all", &all);
    }
    md
}

/// The start settings of ablation A2: the default (ammo 1, blast 2), then ammo 3, 5, 8 and
/// blast strength 5, 8 for the learning team only (the paper's Table "Win ratio … with
/// different initial ammo and blast strength").
pub const A2_SETTINGS: [(&str, Option<u8>, Option<u8>); 6] = [
    ("default", None, None),
    ("ammo 3", Some(3), None),
    ("ammo 5", Some(5), None),
    ("ammo 8", Some(8), None),
    ("blast 5", None, Some(5)),
    ("blast 8", None, Some(8)),
];

/// The learning team's start stats for an ammo and a blast strength (others default).
pub fn start_stats(ammo: Option<u8>, blast: Option<u8>) -> Option<rules::StartStats> {
    if ammo.is_none() && blast.is_none() {
        return None;
    }
    let mut s = rules::StartStats::default();
    if let Some(a) = ammo {
        s.ammo = a;
    }
    if let Some(b) = blast {
        s.blast_strength = b;
    }
    Some(s)
}

/// One policy under one start setting of ablation A2.
#[derive(Clone, Debug, Serialize)]
pub struct AblationCell {
    pub policy: String,
    pub setting: String,
    /// Wins over all games against all opponents (the paper's average win ratio: the
    /// same number of games against each opponent).
    pub wins: Rate,
    pub per_opponent: Vec<OpponentResult>,
}

/// Ablation A2: each named policy under each of [`A2_SETTINGS`], `spec.games` games against
/// each of `spec.opponents` (`spec.start` is ignored: the settings replace it).
pub fn ablation(
    policies: &[(String, Arc<PolicyNet>)],
    ppo18: Option<Arc<PolicyNet>>,
    spec: &EvalSpec,
) -> anyhow::Result<Vec<AblationCell>> {
    let mut out = Vec::new();
    for (name, net) in policies {
        for (setting, ammo, blast) in A2_SETTINGS {
            let spec = EvalSpec {
                start: start_stats(ammo, blast),
                ..spec.clone()
            };
            let per_opponent = evaluate(net.clone(), ppo18.clone(), &spec)?;
            let wins: usize = per_opponent.iter().map(|r| r.wins.count).sum();
            let games: u64 = per_opponent.iter().map(|r| r.games).sum();
            out.push(AblationCell {
                policy: name.clone(),
                setting: setting.to_string(),
                wins: Rate::of(wins, games as usize),
                per_opponent,
            });
        }
    }
    Ok(out)
}

/// Ablation A2 as two Markdown tables: the average win ratio of each policy per setting
/// (the paper's table), then each policy's win ratio per opponent per setting (the data
/// of the paper's figure for Agent_0).
pub fn ablation_markdown(cells: &[AblationCell]) -> String {
    let settings: Vec<&str> = A2_SETTINGS.iter().map(|s| s.0).collect();
    let header = |first: &str| {
        format!(
            "| {first} | {} |\n|---|{}\n",
            settings.join(" | "),
            "---|".repeat(settings.len())
        )
    };
    let mut policies: Vec<&str> = cells.iter().map(|c| c.policy.as_str()).collect();
    policies.dedup();
    let cell = |p: &str, s: &str| cells.iter().find(|c| c.policy == p && c.setting == s);
    let mut md = String::from("Average win ratio over all opponents [95% CI]:\n\n");
    md += &header("policy");
    for p in &policies {
        md += &format!("| {p} |");
        for s in &settings {
            match cell(p, s) {
                Some(c) => {
                    md += &format!(
                        " {:.3} [{:.3}, {:.3}] |",
                        c.wins.rate, c.wins.low, c.wins.high
                    )
                }
                None => md += " – |",
            }
        }
        md += "\n";
    }
    for p in &policies {
        md += &format!("\n{p}: win ratio per opponent:\n\n");
        md += &header("opponent");
        let opponents: Vec<String> = cell(p, settings[0])
            .map(|c| c.per_opponent.iter().map(|r| r.opponent.clone()).collect())
            .unwrap_or_default();
        for o in &opponents {
            md += &format!("| {o} |");
            for s in &settings {
                let r = cell(p, s).and_then(|c| c.per_opponent.iter().find(|r| &r.opponent == o));
                match r {
                    Some(r) => md += &format!(" {:.3} |", r.wins.rate),
                    None => md += " – |",
                }
            }
            md += "\n";
        }
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{tests::random_net, NUM_ACTIONS};
    use crate::onnx::Meta;
    use features::Layout;

    const EGO: Meta = Meta {
        layout: Layout::Egocentric,
        action_filter: false,
    };

    #[test]
    fn a_table_per_opponent_whose_rates_add_up() {
        let p = Arc::new(PolicyNet::mlp(
            random_net(&[EGO.layout.row_len(), 16, NUM_ACTIONS], 1),
            EGO,
        ));
        let spec = EvalSpec {
            opponents: vec!["ST".into(), "smart_simple".into()],
            games: 6,
            seed: 2,
            threads: 2,
            pick: Pick::Sample,
            start: None,
        };
        let r = evaluate(p.clone(), None, &spec).unwrap();
        assert_eq!(r.len(), 2);
        assert_eq!(r[0].opponent, "static");
        for o in &r {
            assert_eq!(o.wins.count + o.losses.count + o.ties.count, 6);
            assert!(o.wins.low <= o.wins.rate + 1e-12 && o.wins.rate <= o.wins.high + 1e-12);
            assert!(!o.jitter.is_empty());
            // Every game is studied, under its own result.
            let hunted: u64 = o.hunt.iter().map(|(_, h)| h.games).sum();
            assert_eq!(hunted, 6);
            assert_eq!(o.hunt[1].1.games, o.ties.count as u64);
        }
        assert!(markdown(&r).contains("| static | 6 |"));
        for o in &r {
            assert_eq!(o.jitter.len(), o.jitter_steps.len());
            let steps: u64 = o.jitter_steps.iter().map(|b| b[1]).sum();
            // Every step of both learning seats while alive is in a bin; games are at least
            // one step long.
            assert!(steps >= 6 * 2, "{steps}");
        }
        let bad = EvalSpec {
            opponents: vec!["ppo18".into()],
            ..spec
        };
        assert!(evaluate(p, None, &bad).is_err());
    }

    #[test]
    fn jitter_table_pools_opponents_by_steps() {
        let result = |opponent: &str, jitter_steps: Vec<[u64; 2]>| OpponentResult {
            opponent: opponent.into(),
            games: 1,
            wins: Rate::of(0, 1),
            losses: Rate::of(0, 1),
            ties: Rate::of(1, 1),
            mean_length: 0.0,
            explore_reward: 0.0,
            wood_reward: 0.0,
            powerup_reward: 0.0,
            kills_per_game: 0.0,
            jitter: Vec::new(),
            jitter_steps,
            hunt: Vec::new(),
            seconds: 0.0,
        };
        let r = [
            result("static", vec![[10, 100]]),
            result("smart_simple", vec![[30, 100], [25, 50]]),
        ];
        assert_eq!(
            jitter_markdown(&r),
            "| opponent | 0–49 | 50–99 |\n|---|---|---|\n\
             | static | 0.100 | – |\n\
             | smart_simple | 0.300 | 0.500 |\n\
             | all | 0.200 | 0.500 |\n"
        );
    }

    #[test]
    fn the_ablation_plays_every_setting_against_every_opponent() {
        let p = Arc::new(PolicyNet::mlp(
            random_net(&[EGO.layout.row_len(), 8, NUM_ACTIONS], 4),
            Meta {
                action_filter: true,
                ..EGO
            },
        ));
        let spec = EvalSpec {
            opponents: vec!["static".into(), "smart_simple".into()],
            games: 3,
            seed: 9,
            threads: 2,
            pick: Pick::Greedy,
            start: None,
        };
        let cells = ablation(&[("tiny".into(), p)], None, &spec).unwrap();
        assert_eq!(cells.len(), A2_SETTINGS.len());
        for c in &cells {
            assert_eq!(c.per_opponent.len(), 2);
            let wins: usize = c.per_opponent.iter().map(|r| r.wins.count).sum();
            assert_eq!(c.wins.count, wins);
        }
        assert_eq!(start_stats(None, None), None);
        let s = start_stats(Some(5), None).unwrap();
        assert_eq!((s.ammo, s.blast_strength), (5, 2));
        let s = start_stats(None, Some(8)).unwrap();
        assert_eq!((s.ammo, s.blast_strength), (1, 8));
        let md = ablation_markdown(&cells);
        assert!(md.contains("| policy | default | ammo 3 | ammo 5 | ammo 8 | blast 5 | blast 8 |"));
        assert!(md.contains("| tiny |"));
        assert!(md.contains("| smart_simple |"));
    }
}
