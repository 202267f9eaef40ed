//! Command-line interface (clap) and the commands' entry points.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, Parser, Subcommand};

use crate::experiments::{rooms::Layout, tolman};

/// The classic Tolman & Honzik layout, shipped in `configs/mazes/tolman.txt`.
pub const TOLMAN_LAYOUT: &str = include_str!("../../../configs/mazes/tolman.txt");

#[derive(Debug, Parser)]
#[command(name = "aifnav", version, about = "Active-inference navigation: explore, reach goals, run experiments and benchmarks")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run one of the paper's experiments.
    #[command(subcommand)]
    Experiment(Experiment),
    /// Measure the inference core.
    #[command(subcommand)]
    Bench(Bench),
}

#[derive(Debug, Subcommand)]
pub enum Experiment {
    /// The Tolman detour maze: route choice with no block, block A, block B.
    Tolman(TolmanArgs),
}

#[derive(Debug, Args)]
pub struct TolmanArgs {
    /// Maze layout file (one character per room: # S G A B 1 2 3 .); default: the classic maze.
    #[arg(long)]
    pub maze: Option<PathBuf>,
    /// Number of agents.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub agents: u32,
    /// Runs per condition.
    #[arg(long, default_value_t = 12, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub runs: u32,
    /// Kidnap the agent back to the start every N steps (0: never).
    #[arg(long, default_value_t = 20)]
    pub kidnap_every: u32,
    /// Step limit of one run.
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    pub max_steps: u32,
    /// Seed of the whole experiment.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Print every step of every agent to stderr.
    #[arg(long)]
    pub trace: bool,
}

#[derive(Debug, Subcommand)]
pub enum Bench {
    /// Time one full inference step on a generated warehouse-like map.
    Step(StepArgs),
}

#[derive(Debug, Args)]
pub struct StepArgs {
    /// Number of states of the generated map.
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(10..=2_000_000))]
    pub states: u64,
    /// Timed steps.
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    pub iterations: u64,
    /// Seed of the generated map.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Experiment(Experiment::Tolman(a)) => run_tolman(a),
        Command::Bench(Bench::Step(a)) => run_bench_step(a),
    }
}

fn run_tolman(a: TolmanArgs) -> anyhow::Result<()> {
    let text = match &a.maze {
        Some(p) => std::fs::read_to_string(p)
            .with_context(|| format!("cannot read maze file {}", p.display()))?,
        None => TOLMAN_LAYOUT.to_string(),
    };
    let name = a
        .maze
        .as_ref()
        .map_or("configs/mazes/tolman.txt (built in)".to_string(), |p| p.display().to_string());
    let layout = Layout::parse(&text).with_context(|| format!("invalid maze layout {name}"))?;
    let cfg = tolman::TolmanConfig {
        agents: a.agents as usize,
        runs: a.runs as usize,
        kidnap_every: a.kidnap_every as usize,
        max_steps: a.max_steps as usize,
        seed: a.seed,
        trace: a.trace,
        ..Default::default()
    };
    let (result, _) = tolman::run(&layout, &cfg);
    if a.json {
        println!("{}", serde_json::to_string(&result)?);
    } else {
        println!(
            "Tolman maze {name}: {} agents, {} runs per condition, kidnapped every {} steps, seed {}",
            cfg.agents, cfg.runs, cfg.kidnap_every, cfg.seed
        );
        print!("{}", tolman::table(&result));
    }
    Ok(())
}

fn run_bench_step(a: StepArgs) -> anyhow::Result<()> {
    let _ = a;
    anyhow::bail!("pending")
}
