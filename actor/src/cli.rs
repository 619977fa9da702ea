use common::config::ConfigArgs;
use common::telemetry::LogArgs;
use std::path::PathBuf;

/// Step the built-in world and push tuples to the learner (or, with `eval`, measure a policy).
#[derive(Debug, clap::Parser)]
#[command(name = "actor", version, args_conflicts_with_subcommands = true)]
pub struct Cli {
    #[command(subcommand)]
    pub cmd: Option<Cmd>,
    /// This actor's id (0-based); it seeds the actor's own worlds. Required to run an actor.
    #[arg(long)]
    pub id: Option<u32>,
    /// Stop after this many env steps, counting the actor's earlier incarnations (0 = this
    /// actor's share of `run.max_env_steps`, which 0 makes endless).
    #[arg(long, default_value_t = 0)]
    pub max_steps: u64,
    /// Where to write this actor's counters as JSON (default: <run dir>/stats/actor-<id>.json).
    #[arg(long)]
    pub stats_file: Option<PathBuf>,
    /// Test hook, only with `actor.use_annotator=false`: attach a centre-zoom long-term tuple every
    /// K steps and resolve its Δ′/G′ by a patch K/2 steps later (0 = off).
    #[arg(long, default_value_t = 0)]
    pub fake_long_every: u32,
    #[command(flatten)]
    pub config: ConfigArgs,
    #[command(flatten)]
    pub log: LogArgs,
}

#[derive(Debug, Clone, clap::Subcommand)]
pub enum Cmd {
    /// Run a policy on held-out world seeds and write its success rate and mean steps.
    Eval(crate::eval::EvalArgs),
    /// Sum the partial summaries of a sharded evaluation into its table.
    EvalMerge(crate::eval::MergeArgs),
}
