//! `trainer`: train, resume, evaluate and plot policies (see docs/trainer.md).

use clap::{Parser, Subcommand};
use features::reward::RewardMode;
use std::path::PathBuf;
use std::sync::Arc;
use trainer::config::Config;
use trainer::run::{Publish, RunOptions};

#[derive(Parser)]
#[command(
    name = "trainer",
    about = "Imitation + budgeted PPO curricula for Pommerman (School of hard knocks)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Args, Clone)]
struct PublishArgs {
    /// Upload each checkpoint to this server (http://HOST:PORT); the token comes from
    /// POMMER_ADMIN_TOKEN.
    #[arg(long, requires = "as_name")]
    publish: Option<String>,
    /// The agent name to publish as: ppo:NAME.
    #[arg(long = "as", value_name = "ppo:NAME", requires = "publish")]
    as_name: Option<String>,
    /// Stop after this many RL games (checkpointed), to continue later with `resume`.
    #[arg(long)]
    stop_after: Option<u64>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

/// How `eval` and `ablation` play their games.
#[derive(clap::Args)]
struct EvalArgs {
    /// Comma-separated: static, smart_simple, smart_simple_nobomb, ppo18 (or ST, SS, SS-NB, PPO-18).
    #[arg(long, default_value = "static,smart_simple,smart_simple_nobomb,ppo18")]
    opponents: String,
    /// Games against each opponent (per setting, for `ablation`).
    #[arg(long, default_value_t = 500)]
    games: u64,
    /// The PPO-18 opponent's ONNX file.
    #[arg(long)]
    ppo18: Option<PathBuf>,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[arg(long)]
    threads: Option<usize>,
    /// Greedy actions instead of sampling from the policy.
    #[arg(long)]
    greedy: bool,
}

/// `trainer train`: what the run's config takes from the command line.
#[derive(clap::Args)]
struct TrainArgs {
    /// Curriculum preset: agent0, agent20, agent40, agent60, focus, incrm (the paper's), ppo18,
    /// hunter (ours).
    #[arg(long)]
    preset: Option<String>,
    /// A custom curriculum (TOML) instead of a preset.
    #[arg(long)]
    curriculum: Option<PathBuf>,
    /// RL games in all, warm-up included (the curriculum is scaled to it).
    #[arg(long)]
    budget: Option<u64>,
    /// The run directory (created).
    #[arg(long)]
    run_dir: PathBuf,
    /// SimpleAgent games for imitation (0: none).
    #[arg(long)]
    imitation_games: Option<u64>,
    /// A TOML file of hyperparameters (any subset of config.toml's fields).
    #[arg(long)]
    config: Option<PathBuf>,
    #[arg(long)]
    seed: Option<u64>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Checkpoint every this many games.
    #[arg(long)]
    checkpoint_every: Option<u64>,
    /// The PPO-18 opponent's ONNX file.
    #[arg(long)]
    ppo18: Option<PathBuf>,
    /// Start from this policy (a run's start_policy.onnx or any checkpoint) instead of imitation.
    #[arg(long)]
    init_policy: Option<PathBuf>,
    /// Train on the environment reward only (ablation A1).
    #[arg(long)]
    env_reward: bool,
    /// Play the learning team behind SmartSimple's action filter (not in the paper).
    #[arg(long)]
    action_filter: bool,
    #[command(flatten)]
    run: PublishArgs,
}

impl TrainArgs {
    /// The run's config: the `--config` file (or the defaults), each flag given overriding
    /// its field.
    fn config(&self) -> anyhow::Result<Config> {
        let mut c = match &self.config {
            Some(f) => Config::load(f)?,
            None => Config::default(),
        };
        if let Some(p) = &self.preset {
            c.preset = p.clone();
        }
        if let Some(f) = &self.curriculum {
            c.curriculum_file = Some(f.clone());
        }
        if let Some(b) = self.budget {
            c.budget = b;
        }
        if let Some(g) = self.imitation_games {
            c.imitation.games = g;
        }
        if let Some(s) = self.seed {
            c.seed = s;
        }
        if let Some(t) = self.threads {
            c.threads = t;
        }
        if let Some(k) = self.checkpoint_every {
            c.checkpoint_every = k;
        }
        if self.ppo18.is_some() {
            c.ppo18_policy = self.ppo18.clone();
        }
        if self.init_policy.is_some() {
            c.init_policy = self.init_policy.clone();
        }
        if self.env_reward {
            c.reward.mode = RewardMode::Env;
        }
        if self.action_filter {
            c.action_filter = true;
        }
        c.validate()?;
        Ok(c)
    }
}

/// `trainer eval`.
#[derive(clap::Args)]
struct EvalCommand {
    #[arg(long)]
    policy: PathBuf,
    #[command(flatten)]
    eval: EvalArgs,
    /// The learning team's start ammo (ablation A2).
    #[arg(long)]
    ammo: Option<u8>,
    /// The learning team's start blast strength (ablation A2).
    #[arg(long)]
    blast: Option<u8>,
    /// JSON instead of a Markdown table.
    #[arg(long)]
    json: bool,
}

/// `trainer ablation`.
#[derive(clap::Args)]
struct AblationCommand {
    /// A policy to evaluate, as NAME=FILE.onnx (repeat for several).
    #[arg(long = "policy", value_name = "NAME=FILE", required = true)]
    policies: Vec<String>,
    #[command(flatten)]
    eval: EvalArgs,
    /// JSON instead of Markdown tables.
    #[arg(long)]
    json: bool,
}

/// `trainer plot`.
#[derive(clap::Args)]
struct PlotCommand {
    /// Run directories, each with a metrics.jsonl (legend: the directory names).
    #[arg(required = true)]
    run_dirs: Vec<PathBuf>,
    /// Where the PNGs go (default: RUN_DIR/plots when one run is given; required for several).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Moving-average window in games for rewards and win rate.
    #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u64).range(1..))]
    window: u64,
    /// Moving-average window in games for the game length.
    #[arg(long, default_value_t = 5000, value_parser = clap::value_parser!(u64).range(1..))]
    length_window: u64,
}

#[derive(Subcommand)]
enum Command {
    /// Start a run: imitation, then PPO over the curriculum.
    Train(TrainArgs),
    /// Continue a run from its last checkpoint.
    Resume {
        run_dir: PathBuf,
        #[command(flatten)]
        run: PublishArgs,
    },
    /// Evaluate a policy against opponents: wins, losses, ties with 95% intervals.
    Eval(EvalCommand),
    /// Ablation A2: win ratios of policies when the learning team starts with ammo 3, 5, 8
    /// or blast strength 5, 8 (opponents unchanged), against each opponent.
    Ablation(AblationCommand),
    /// Print a curriculum's games per opponent per phase at a budget.
    Curriculum {
        #[arg(long, default_value = "agent0")]
        preset: String,
        #[arg(long)]
        file: Option<PathBuf>,
        #[arg(long, default_value_t = 100_000)]
        budget: u64,
    },
    /// Draw PNG training curves (the paper's figures) from run directories' metrics.jsonl.
    Plot(PlotCommand),
    /// Print training win rates per opponent in bins of games, from run directories'
    /// metrics.jsonl (a live run's too).
    Winrates {
        /// Run directories, each with a metrics.jsonl.
        #[arg(required = true)]
        run_dirs: Vec<PathBuf>,
        /// Games per bin.
        #[arg(long, default_value_t = 10_000, value_parser = clap::value_parser!(u64).range(1..))]
        every: u64,
    },
    /// Write the mean of policy checkpoints of one shape (weight averaging) as one ONNX
    /// policy file, without a value output.
    Average {
        /// The policy file to write.
        #[arg(long)]
        out: PathBuf,
        /// The checkpoints to average (ONNX files of one run).
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
    },
}

fn options(a: &PublishArgs) -> anyhow::Result<RunOptions> {
    let publish = match (&a.publish, &a.as_name) {
        (Some(url), Some(name)) => Some(Publish::new(
            url,
            name,
            std::env::var("POMMER_ADMIN_TOKEN").ok(),
        )?),
        _ => None,
    };
    Ok(RunOptions {
        publish,
        stop_after: a.stop_after,
        progress: !a.quiet,
    })
}

fn main() {
    if let Err(e) = run_command(Cli::parse().command) {
        eprintln!("trainer: {e:#}");
        std::process::exit(1);
    }
}

/// Runs one subcommand.
fn run_command(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Train(args) => {
            let report = trainer::run::train(&args.run_dir, args.config()?, options(&args.run)?)?;
            print_report(&report);
        }
        Command::Resume { run_dir, run } => {
            let report = trainer::run::resume(&run_dir, options(&run)?)?;
            print_report(&report);
        }
        Command::Eval(args) => eval(&args)?,
        Command::Ablation(args) => ablation(&args)?,
        Command::Curriculum {
            preset,
            file,
            budget,
        } => {
            let c = match file {
                Some(f) => {
                    trainer::curriculum::Curriculum::load(&f).map_err(|e| anyhow::anyhow!(e))?
                }
                None => trainer::curriculum::Curriculum::preset(&preset)
                    .map_err(|e| anyhow::anyhow!(e))?,
            }
            .scaled(budget);
            print!("{}", c.table());
        }
        Command::Plot(args) => plot(args)?,
        Command::Winrates { run_dirs, every } => {
            for (i, dir) in run_dirs.iter().enumerate() {
                let run = trainer::metrics::read(dir)?;
                if i > 0 {
                    println!();
                }
                print!("{}", trainer::metrics::win_table(&run, every)?);
            }
        }
        Command::Average { out, inputs } => {
            let n = trainer::onnx::average(&inputs, &out)?;
            println!("{}: the mean of {n} policies", out.display());
        }
    }
    Ok(())
}

/// `trainer eval`: the tables of one policy against each opponent.
fn eval(args: &EvalCommand) -> anyhow::Result<()> {
    let net = Arc::new(trainer::rollout::PolicyNet::load(&args.policy)?);
    let (spec, ppo18) = eval_spec(&args.eval)?;
    let spec = trainer::eval::EvalSpec {
        start: trainer::eval::start_stats(args.ammo, args.blast),
        ..spec
    };
    let results = trainer::eval::evaluate(net, ppo18, &spec)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&results)?);
    } else {
        println!("{}", args.policy.display());
        print!("{}", trainer::eval::markdown(&results));
        println!(
            "\nJitter (ablation A3): fraction of the learning seats' steps per {}-step bin\n",
            trainer::rollout::JITTER_BIN
        );
        print!("{}", trainer::eval::jitter_markdown(&results));
        println!(
            "\nThe hunt (after the first opponent died, or the whole game): prey in view and in a bomb's reach (fraction of steps), bombs laid, least distance, T per 200-step quarter\n"
        );
        print!("{}", trainer::eval::hunt_markdown(&results));
    }
    Ok(())
}

/// `trainer ablation`: the A2 grid for each `--policy NAME=FILE`.
fn ablation(args: &AblationCommand) -> anyhow::Result<()> {
    let mut nets = Vec::new();
    for p in &args.policies {
        let (name, file) = p
            .split_once('=')
            .ok_or_else(|| anyhow::anyhow!("--policy takes NAME=FILE.onnx, got '{p}'"))?;
        let net = trainer::rollout::PolicyNet::load(std::path::Path::new(file))?;
        nets.push((name.to_string(), Arc::new(net)));
    }
    let (spec, ppo18) = eval_spec(&args.eval)?;
    let cells = trainer::eval::ablation(&nets, ppo18, &spec)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&cells)?);
    } else {
        print!("{}", trainer::eval::ablation_markdown(&cells));
    }
    Ok(())
}

/// `trainer plot`: the PNG figures of the runs, one path printed per file written.
fn plot(args: PlotCommand) -> anyhow::Result<()> {
    let out = match (args.out, args.run_dirs.as_slice()) {
        (Some(out), _) => out,
        (None, [one]) => one.join("plots"),
        (None, _) => anyhow::bail!("--out DIR is required when plotting several runs"),
    };
    let options = trainer::plot::PlotOptions {
        out,
        window: args.window as usize,
        length_window: args.length_window as usize,
        size: trainer::plot::DEFAULT_SIZE,
    };
    for file in trainer::plot::plot(&args.run_dirs, &options)? {
        println!("{}", file.display());
    }
    Ok(())
}

/// The evaluation settings of `eval` and `ablation`, and the PPO-18 policy when given.
fn eval_spec(
    a: &EvalArgs,
) -> anyhow::Result<(
    trainer::eval::EvalSpec,
    Option<Arc<trainer::rollout::PolicyNet>>,
)> {
    let opponents: Vec<String> = a
        .opponents
        .split(',')
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .collect();
    if opponents.is_empty() {
        anyhow::bail!("--opponents names no opponent");
    }
    let ppo18 = match &a.ppo18 {
        Some(p) => Some(Arc::new(trainer::rollout::PolicyNet::load(p)?)),
        None => None,
    };
    let spec = trainer::eval::EvalSpec {
        opponents,
        games: a.games,
        seed: a.seed,
        threads: a
            .threads
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
        pick: if a.greedy {
            policy::Pick::Greedy
        } else {
            policy::Pick::Sample
        },
        start: None,
    };
    Ok((spec, ppo18))
}

fn print_report(r: &trainer::run::RunReport) {
    println!(
        "{} of {} games{} in {:.0} s",
        r.games,
        r.budget,
        if r.finished {
            " (finished)"
        } else {
            " (stopped; continue with `trainer resume`)"
        },
        r.rl_seconds
    );
    for p in &r.phases {
        println!(
            "  {}: {} games, {:.1} games/s, win {:.3}, {:.0} steps/game; rollout {:.0} s ({:.0} CPU s; inference {:.0}, opponents {:.0}, engine {:.0} thread-s), update {:.0} s ({:.0} CPU s), {} samples",
            p.phase, p.games, p.games_per_second, p.win_rate, p.mean_length, p.rollout_seconds,
            p.rollout_cpu_seconds, p.inference_seconds, p.opponent_seconds, p.engine_seconds,
            p.update_seconds, p.update_cpu_seconds, p.samples
        );
    }
    if let Some(last) = r.checkpoints.last() {
        println!("  last checkpoint: checkpoints/{last}");
    }
}
