//! Curricula: which opponents the learning team meets, in which phases, for how many
//! games — the paper's six presets (Table "Naming convention for different agents
//! trained"), our `ppo18` and `hunter`,
//! its 5,000-game value-only warm-up, scaling to a smaller budget with exact
//! integer accounting, custom curricula from TOML, and the per-cycle schedule that plays
//! each phase's games per opponent exactly.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The paper's budget, the scale of the preset tables.
pub const PAPER_BUDGET: u64 = 100_000;
/// The paper's value-only warm-up at its budget.
pub const PAPER_WARMUP: u64 = 5_000;

/// The paper's four opponents, in the table's column order.
pub const PAPER_OPPONENTS: [&str; 4] = ["static", "smart_simple", "smart_simple_nobomb", "ppo18"];

/// The preset names.
pub const PRESETS: [&str; 8] = [
    "agent0", "agent20", "agent40", "agent60", "focus", "incrm", "ppo18", "hunter",
];

/// The opponent name of self-play: the run's own past policies, its checkpoints (ours, not
/// the paper's; `rollout::Players::past`).
pub const PAST: &str = "past";

/// An opponent's canonical name: an engine registry agent (`static`, `smart_simple`, ...),
/// `ppo18` (the PPO-18 policy file) or [`PAST`]. Accepts the paper's acronyms (ST, SS,
/// SS-NB, PPO-18) too.
pub fn canonical_opponent(name: &str) -> Result<String, String> {
    let lower = name.trim().to_ascii_lowercase();
    let canon = match lower.as_str() {
        "st" | "static" => "static",
        "ss" | "smart_simple" => "smart_simple",
        "ss-nb" | "ss_nb" | "ssnb" | "smart_simple_nobomb" => "smart_simple_nobomb",
        "ppo-18" | "ppo18" | "ppo_18" => "ppo18",
        PAST => PAST,
        other => {
            if agents::registry::known(other) {
                other
            } else {
                let known: Vec<&str> = agents::registry::AGENTS
                    .iter()
                    .chain(&agents::registry::PLANNERS)
                    .map(|(n, _)| *n)
                    .chain(["ppo18", PAST])
                    .collect();
                return Err(format!(
                    "unknown opponent '{name}': known opponents are {} (or ST, SS, SS-NB, PPO-18)",
                    known.join(", ")
                ));
            }
        }
    };
    Ok(canon.to_string())
}

/// One phase: games per opponent, and whether only the value network learns.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Phase {
    pub name: String,
    pub value_only: bool,
    /// `(opponent, games)` in a fixed order; games may be 0.
    pub games: Vec<(String, u64)>,
}

impl Phase {
    /// Games in this phase.
    pub fn total(&self) -> u64 {
        self.games.iter().map(|(_, g)| g).sum()
    }
}

/// Phases in order.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Curriculum {
    pub name: String,
    pub phases: Vec<Phase>,
}

fn row(values: [u64; 4]) -> Vec<(String, u64)> {
    PAPER_OPPONENTS
        .iter()
        .zip(values)
        .map(|(o, g)| (o.to_string(), g))
        .collect()
}

fn phase(name: &str, values: [u64; 4]) -> Phase {
    Phase {
        name: name.into(),
        value_only: false,
        games: row(values),
    }
}

fn warmup_phase(games: Vec<(String, u64)>) -> Phase {
    Phase {
        name: "warmup".into(),
        value_only: true,
        games,
    }
}

impl Curriculum {
    /// The preset `name` at the paper's budget (100,000 games, the first 5,000 the
    /// value-only warm-up against all four opponents).
    pub fn preset(name: &str) -> Result<Curriculum, String> {
        let q = PAPER_WARMUP / 4;
        let mut phases = vec![warmup_phase(row([q, q, q, q]))];
        let k = |x: f64| (x * 1000.0).round() as u64;
        match name {
            "agent0" => phases.push(phase("phase1", [k(23.75); 4])),
            "agent20" | "agent40" | "agent60" => {
                let st: u64 = name[5..].parse::<u64>().expect("preset digits") * 1000;
                let each = (PAPER_BUDGET - PAPER_WARMUP - st) / 4;
                phases.push(phase("phase1", [st, 0, 0, 0]));
                phases.push(phase("phase2", [each; 4]));
            }
            "focus" => {
                let g = k(23.75);
                phases.push(phase("phase1", [g, 0, 0, 0]));
                phases.push(phase("phase2", [0, g, 0, 0]));
                phases.push(phase("phase3", [0, 0, g, 0]));
                phases.push(phase("phase4", [0, 0, 0, g]));
            }
            "incrm" => {
                phases.push(phase("phase1", [k(6.0), 0, 0, 0]));
                phases.push(phase("phase2", [k(5.8), k(8.0), 0, 0]));
                phases.push(phase("phase3", [k(6.0), k(8.0), k(11.6), 0]));
                phases.push(phase("phase4", [k(6.2), k(7.8), k(11.6), k(24.0)]));
            }
            "hunter" => {
                // Ours, not the paper's: the games go where they are lost. ST is won from
                // the start (1.000 in every run), SS-NB is where agent0's games tie.
                phases.push(phase("phase1", [k(5.0), k(25.0), k(40.0), k(25.0)]));
            }
            "ppo18" => {
                // The trainer's own PPO-18: imitation, then PPO against SimpleAgent alone.
                phases = vec![
                    warmup_phase(vec![("simple".into(), PAPER_WARMUP)]),
                    Phase {
                        name: "phase1".into(),
                        value_only: false,
                        games: vec![("simple".into(), PAPER_BUDGET - PAPER_WARMUP)],
                    },
                ];
            }
            _ => {
                return Err(format!(
                    "unknown curriculum preset '{name}': presets are {}",
                    PRESETS.join(", ")
                ))
            }
        }
        Ok(Curriculum {
            name: name.into(),
            phases,
        })
    }

    /// A custom curriculum from a TOML file (see [`CurriculumFile`]).
    pub fn load(path: &Path) -> Result<Curriculum, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("reading curriculum {}: {e}", path.display()))?;
        let name = path
            .file_stem()
            .map_or("custom".into(), |s| s.to_string_lossy().into_owned());
        Curriculum::from_toml(&name, &text)
            .map_err(|e| format!("curriculum {}: {e}", path.display()))
    }

    /// A custom curriculum from TOML text.
    pub fn from_toml(name: &str, text: &str) -> Result<Curriculum, String> {
        let file: CurriculumFile = toml::from_str(text).map_err(|e| e.to_string())?;
        file.into_curriculum(name)
    }

    /// Games in all phases.
    pub fn total(&self) -> u64 {
        self.phases.iter().map(Phase::total).sum()
    }

    /// The opponents any phase uses.
    pub fn opponents(&self) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        for p in &self.phases {
            for (o, g) in &p.games {
                if *g > 0 && !out.contains(o) {
                    out.push(o.clone());
                }
            }
        }
        out
    }

    /// This curriculum scaled to `budget` games: every (phase, opponent) count becomes its
    /// share of `budget` (largest remainder, ties to the earlier cell), so the counts sum to
    /// `budget` exactly and keep their proportions; phases left without games are dropped.
    pub fn scaled(&self, budget: u64) -> Curriculum {
        let total = self.total();
        if total == budget || total == 0 {
            return self.clone();
        }
        let cells: Vec<(usize, usize, u64)> = self
            .phases
            .iter()
            .enumerate()
            .flat_map(|(p, ph)| ph.games.iter().enumerate().map(move |(o, g)| (p, o, g.1)))
            .collect();
        let counts = largest_remainder(&cells.iter().map(|c| c.2).collect::<Vec<_>>(), budget);
        let mut out = self.clone();
        for ((p, o, _), n) in cells.into_iter().zip(counts) {
            out.phases[p].games[o].1 = n;
        }
        out.phases.retain(|p| p.total() > 0);
        out
    }

    /// A table of games per opponent per phase (Markdown).
    pub fn table(&self) -> String {
        let mut opponents: Vec<String> = Vec::new();
        for p in &self.phases {
            for (o, _) in &p.games {
                if !opponents.contains(o) {
                    opponents.push(o.clone());
                }
            }
        }
        let mut out = format!("| phase | {} | total |\n", opponents.join(" | "));
        out += &format!("|---{}|---|\n", "|---".repeat(opponents.len()));
        for p in &self.phases {
            let cells: Vec<String> = opponents
                .iter()
                .map(|o| {
                    p.games
                        .iter()
                        .find(|(n, _)| n == o)
                        .map_or(0, |g| g.1)
                        .to_string()
                })
                .collect();
            let name = if p.value_only {
                format!("{} (value only)", p.name)
            } else {
                p.name.clone()
            };
            out += &format!("| {name} | {} | {} |\n", cells.join(" | "), p.total());
        }
        out
    }
}

/// Splits `total` over `weights` in proportion (largest remainder; ties go to the earlier
/// index); zero weights get zero. The result sums to `total` when any weight is positive.
pub fn largest_remainder(weights: &[u64], total: u64) -> Vec<u64> {
    let sum: u128 = weights.iter().map(|&w| w as u128).sum();
    if sum == 0 {
        return vec![0; weights.len()];
    }
    let mut out: Vec<u64> = Vec::with_capacity(weights.len());
    let mut rems: Vec<(u128, usize)> = Vec::with_capacity(weights.len());
    for (i, &w) in weights.iter().enumerate() {
        let num = w as u128 * total as u128;
        out.push((num / sum) as u64);
        rems.push((num % sum, i));
    }
    let given: u64 = out.iter().sum();
    let mut left = total - given;
    rems.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
    for (rem, i) in rems {
        if left == 0 {
            break;
        }
        if rem > 0 {
            out[i] += 1;
            left -= 1;
        }
    }
    out
}

/// A custom curriculum file.
///
/// ```toml
/// warmup_games = 5000                # value-only games first (default 0)
/// warmup_opponents = ["ST", "SS", "SS-NB", "PPO-18"]   # default: the paper's four
///
/// [[phase]]
/// games = 20000
/// mix = { static = 1 }               # weights; games are split in proportion
///
/// [[phase]]
/// name = "mixed"                     # optional
/// games = 75000
/// mix = { static = 1, smart_simple = 1, smart_simple_nobomb = 1, ppo18 = 1 }
/// ```
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CurriculumFile {
    #[serde(default)]
    pub warmup_games: u64,
    #[serde(default)]
    pub warmup_opponents: Option<Vec<String>>,
    #[serde(default)]
    pub phase: Vec<PhaseFile>,
}

/// One `[[phase]]` of a [`CurriculumFile`].
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhaseFile {
    #[serde(default)]
    pub name: Option<String>,
    pub games: u64,
    pub mix: BTreeMap<String, f64>,
    #[serde(default)]
    pub value_only: bool,
}

impl CurriculumFile {
    fn into_curriculum(self, name: &str) -> Result<Curriculum, String> {
        let mut phases = Vec::new();
        if self.warmup_games > 0 {
            let names: Vec<String> = match self.warmup_opponents {
                Some(list) => list,
                None => PAPER_OPPONENTS.iter().map(|s| s.to_string()).collect(),
            };
            if names.is_empty() {
                return Err("warmup_opponents is empty".into());
            }
            let mut canon = Vec::new();
            for n in &names {
                canon.push(canonical_opponent(n).map_err(|e| format!("warmup_opponents: {e}"))?);
            }
            let counts = largest_remainder(&vec![1; canon.len()], self.warmup_games);
            phases.push(warmup_phase(canon.into_iter().zip(counts).collect()));
        }
        for (i, p) in self.phase.into_iter().enumerate() {
            let label = p.name.clone().unwrap_or_else(|| format!("phase{}", i + 1));
            if p.mix.is_empty() {
                return Err(format!("phase {} ({label}): mix is empty", i + 1));
            }
            let mut names = Vec::new();
            let mut weights = Vec::new();
            for (opp, w) in &p.mix {
                let canon =
                    canonical_opponent(opp).map_err(|e| format!("phase {} mix: {e}", i + 1))?;
                if !w.is_finite() || *w < 0.0 {
                    return Err(format!(
                        "phase {} mix: weight of '{opp}' must be a non-negative number",
                        i + 1
                    ));
                }
                if names.contains(&canon) {
                    return Err(format!("phase {} mix: '{opp}' named twice", i + 1));
                }
                names.push(canon);
                // Weights as integers in millionths keep the split exact and deterministic.
                weights.push((w * 1e6).round() as u64);
            }
            if weights.iter().all(|&w| w == 0) {
                return Err(format!("phase {} mix: all weights are 0", i + 1));
            }
            let counts = largest_remainder(&weights, p.games);
            phases.push(Phase {
                name: label,
                value_only: p.value_only,
                games: names.into_iter().zip(counts).collect(),
            });
        }
        let c = Curriculum {
            name: name.into(),
            phases,
        };
        if c.total() == 0 {
            return Err("the curriculum has no games".into());
        }
        Ok(c)
    }
}

/// Where a run stands in its curriculum: the phase and the games played against each of
/// its opponents. Saved with each checkpoint so a resumed run plays exactly the rest.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Progress {
    pub phase: usize,
    /// Games played per opponent in the current phase (same order as the phase's list).
    pub done: Vec<u64>,
    /// Games played in all.
    pub games: u64,
}

impl Progress {
    /// Whether every phase is done.
    pub fn finished(&self, c: &Curriculum) -> bool {
        self.phase >= c.phases.len()
    }

    /// The opponents of the next cycle of at most `cycle` games: the current phase's
    /// remaining games split over its opponents in proportion to what each has left (so a
    /// phase ends with each opponent's count exact). Cycles never straddle phases. Empty
    /// when the curriculum is finished.
    pub fn next_cycle(&self, c: &Curriculum, cycle: usize) -> Vec<String> {
        let Some(phase) = c.phases.get(self.phase) else {
            return Vec::new();
        };
        let left: Vec<u64> = phase
            .games
            .iter()
            .enumerate()
            .map(|(i, (_, g))| g - self.done.get(i).copied().unwrap_or(0))
            .collect();
        let total: u64 = left.iter().sum();
        let n = total.min(cycle as u64);
        let counts = largest_remainder(&left, n);
        let mut out = Vec::with_capacity(n as usize);
        // Interleave opponents so that a cycle's games are spread evenly over the threads.
        let mut remaining = counts.clone();
        while out.len() < n as usize {
            for (i, r) in remaining.iter_mut().enumerate() {
                if *r > 0 {
                    *r -= 1;
                    out.push(phase.games[i].0.clone());
                }
            }
        }
        out
    }

    /// Records a cycle's games (as [`next_cycle`](Self::next_cycle) gave them) and moves to
    /// the next phase when this one is done. Returns whether a phase ended.
    pub fn record(&mut self, c: &Curriculum, opponents: &[String]) -> bool {
        let Some(phase) = c.phases.get(self.phase) else {
            return false;
        };
        if self.done.len() != phase.games.len() {
            self.done = vec![0; phase.games.len()];
        }
        for o in opponents {
            if let Some(i) = phase.games.iter().position(|(n, _)| n == o) {
                self.done[i] += 1;
            }
        }
        self.games += opponents.len() as u64;
        let complete = phase.games.iter().zip(&self.done).all(|((_, g), d)| d >= g);
        if complete {
            self.phase += 1;
            self.done = c
                .phases
                .get(self.phase)
                .map_or(Vec::new(), |p| vec![0; p.games.len()]);
        }
        complete
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn counts(c: &Curriculum) -> Vec<Vec<u64>> {
        c.phases
            .iter()
            .map(|p| p.games.iter().map(|g| g.1).collect())
            .collect()
    }

    #[test]
    fn presets_are_the_papers_table() {
        for name in PRESETS {
            let c = Curriculum::preset(name).unwrap();
            assert_eq!(c.total(), PAPER_BUDGET, "{name}");
            assert!(c.phases[0].value_only);
            assert_eq!(c.phases[0].total(), PAPER_WARMUP);
        }
        let w = vec![1250; 4];
        assert_eq!(
            counts(&Curriculum::preset("agent0").unwrap()),
            vec![w.clone(), vec![23_750; 4]]
        );
        assert_eq!(
            counts(&Curriculum::preset("hunter").unwrap()),
            vec![w.clone(), vec![5_000, 25_000, 40_000, 25_000]]
        );
        assert_eq!(
            counts(&Curriculum::preset("agent20").unwrap()),
            vec![w.clone(), vec![20_000, 0, 0, 0], vec![18_750; 4]]
        );
        assert_eq!(
            counts(&Curriculum::preset("agent40").unwrap())[1..],
            [vec![40_000, 0, 0, 0], vec![13_750; 4]]
        );
        assert_eq!(
            counts(&Curriculum::preset("agent60").unwrap())[1..],
            [vec![60_000, 0, 0, 0], vec![8_750; 4]]
        );
        assert_eq!(
            counts(&Curriculum::preset("focus").unwrap())[1..],
            [
                vec![23_750, 0, 0, 0],
                vec![0, 23_750, 0, 0],
                vec![0, 0, 23_750, 0],
                vec![0, 0, 0, 23_750]
            ]
        );
        assert_eq!(
            counts(&Curriculum::preset("incrm").unwrap())[1..],
            [
                vec![6_000, 0, 0, 0],
                vec![5_800, 8_000, 0, 0],
                vec![6_000, 8_000, 11_600, 0],
                vec![6_200, 7_800, 11_600, 24_000]
            ]
        );
        assert!(Curriculum::preset("agent5")
            .unwrap_err()
            .contains("agent0, agent20"));
    }

    #[test]
    fn scaled_budgets_keep_exact_proportions() {
        let c = Curriculum::preset("incrm").unwrap().scaled(10_000);
        assert_eq!(
            counts(&c),
            vec![
                vec![125; 4],
                vec![600, 0, 0, 0],
                vec![580, 800, 0, 0],
                vec![600, 800, 1_160, 0],
                vec![620, 780, 1_160, 2_400]
            ]
        );
        let c = Curriculum::preset("agent20").unwrap().scaled(6_400);
        assert_eq!(
            counts(&c),
            vec![vec![80; 4], vec![1_280, 0, 0, 0], vec![1_200; 4]]
        );
    }

    #[test]
    fn uneven_scaling_sums_to_the_budget_by_largest_remainder() {
        // 1000 games: the warm-up's 12.5 per opponent rounds up for the first two.
        let c = Curriculum::preset("incrm").unwrap().scaled(1_000);
        assert_eq!(
            counts(&c),
            vec![
                vec![13, 13, 12, 12],
                vec![60, 0, 0, 0],
                vec![58, 80, 0, 0],
                vec![60, 80, 116, 0],
                vec![62, 78, 116, 240]
            ]
        );
        for name in PRESETS {
            for budget in [1, 7, 333, 640, 9_999, 12_345, 100_000, 250_000] {
                let c = Curriculum::preset(name).unwrap().scaled(budget);
                assert_eq!(c.total(), budget, "{name} at {budget}");
            }
        }
    }

    #[test]
    fn a_schedule_plays_each_phase_exactly() {
        let c = Curriculum::preset("incrm").unwrap().scaled(3_333);
        let mut progress = Progress::default();
        let mut seen: Vec<BTreeMap<String, u64>> = vec![BTreeMap::new(); c.phases.len()];
        let mut phase_ends = 0;
        while !progress.finished(&c) {
            let cycle = progress.next_cycle(&c, 64);
            assert!(!cycle.is_empty() && cycle.len() <= 64);
            for o in &cycle {
                *seen[progress.phase].entry(o.clone()).or_default() += 1;
            }
            phase_ends += progress.record(&c, &cycle) as usize;
        }
        assert_eq!(phase_ends, c.phases.len());
        assert_eq!(progress.games, 3_333);
        for (p, s) in c.phases.iter().zip(&seen) {
            for (o, g) in &p.games {
                assert_eq!(s.get(o).copied().unwrap_or(0), *g, "{} {o}", p.name);
            }
        }
        // A cycle of a mixed phase mixes its opponents.
        let c = Curriculum::preset("agent0").unwrap();
        let p = Progress {
            phase: 1,
            done: vec![0; 4],
            games: 5_000,
        };
        let cycle = p.next_cycle(&c, 64);
        for o in PAPER_OPPONENTS {
            assert_eq!(cycle.iter().filter(|c| *c == o).count(), 16);
        }
    }

    #[test]
    fn custom_files_parse_and_errors_name_the_field() {
        let text = r#"
warmup_games = 100
warmup_opponents = ["ST", "SS"]
[[phase]]
games = 300
mix = { static = 2, "SS-NB" = 1 }
[[phase]]
name = "last"
games = 100
mix = { "PPO-18" = 1 }
"#;
        let c = Curriculum::from_toml("mine", text).unwrap();
        assert_eq!(c.total(), 500);
        assert_eq!(counts(&c), vec![vec![50, 50], vec![100, 200], vec![100]]);
        assert_eq!(c.phases[1].games[0].0, "smart_simple_nobomb");
        assert_eq!(c.phases[2].name, "last");
        assert_eq!(c.scaled(50).total(), 50);

        let err =
            Curriculum::from_toml("x", "[[phase]]\ngames = 1\nmix = { statik = 1 }").unwrap_err();
        assert!(err.contains("statik"), "{err}");
        let err =
            Curriculum::from_toml("x", "[[phase]]\ngame = 1\nmix = { static = 1 }").unwrap_err();
        assert!(err.contains("game"), "{err}");
        let err = Curriculum::from_toml("x", "[[phase]]\ngames = 1\nmix = {}").unwrap_err();
        assert!(err.contains("mix is empty"), "{err}");
    }
}
