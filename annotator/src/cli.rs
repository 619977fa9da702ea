//! `annotator [collect|annotate|train|eval|serve|init|probe]`; no subcommand = serve (what deploy/local.sh starts).

use anyhow::Result;
use common::config::Config;
use world::TaskKind;

#[derive(Debug, clap::Parser)]
#[command(name = "annotator", version, about = "Affordance maps: virtual exploration, the multimodal U-Net, the map service")]
pub struct Cli {
    #[command(flatten)]
    pub config: common::config::ConfigArgs,
    #[command(flatten)]
    pub log: common::telemetry::LogArgs,
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Debug, Clone, clap::Args)]
pub struct Tasks {
    /// Tasks, comma-separated (log,water,sand,wool,iron) or "all"; default: world.task.
    #[arg(long)]
    pub tasks: Option<String>,
}

#[derive(Debug, Clone, clap::Args)]
pub struct EvalArgs {
    #[command(flatten)]
    pub tasks: Tasks,
    /// Which frames to score: the held-out ones, or the training ones (to tell under- from
    /// over-fitting).
    #[arg(long, value_enum, default_value = "heldout")]
    pub split: crate::dataset::Split,
}

#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Random-agent frames (with the world's semantic maps) as MCAP under <run>/annotator/<task>/.
    Collect(Tasks),
    /// Affordance maps of the collected frames by virtual exploration.
    Annotate(Tasks),
    /// Train the multimodal U-Net on the annotated frames of the given tasks (one model).
    Train(Tasks),
    /// Held-out MSE and peak agreement, and a PNG strip per task.
    Eval(EvalArgs),
    /// collect, annotate, train and eval in a row.
    All(Tasks),
    /// Answer the actors' affordance requests over iceoryx2 (the default).
    Serve,
    /// Write a randomly initialised U-Net checkpoint for the tasks (unless one exists).
    Init(Tasks),
    /// Play one actor against the service (or map its frames offline); maps to --out, summary JSON.
    Probe(crate::probe::ProbeArgs),
}

pub fn parse_tasks(t: &Tasks, cfg: &Config) -> Result<Vec<TaskKind>> {
    let s = t.tasks.clone().unwrap_or_else(|| cfg.world.task.clone());
    if s.trim() == "all" {
        return Ok(TaskKind::ALL.to_vec());
    }
    s.split(',').map(|x| x.parse::<TaskKind>().map_err(|e| anyhow::anyhow!("--tasks: {e}"))).collect()
}

pub fn run(cli: Cli) -> Result<()> {
    let cfg = cli.config.load()?;
    match cli.command.unwrap_or(Command::Serve) {
        Command::Collect(t) => crate::collect::collect(&cfg, &parse_tasks(&t, &cfg)?),
        Command::Annotate(t) => crate::annotate::annotate(&cfg, &parse_tasks(&t, &cfg)?),
        Command::Train(t) => crate::train::train(&cfg, &parse_tasks(&t, &cfg)?).map(|_| ()),
        Command::Eval(e) => {
            let tasks = if e.tasks.tasks.is_some() { parse_tasks(&e.tasks, &cfg)? } else { Vec::new() };
            for m in crate::eval::eval(&cfg, &tasks, e.split)? {
                println!("{}", serde_json::to_string(&m)?);
            }
            Ok(())
        }
        Command::All(t) => {
            let tasks = parse_tasks(&t, &cfg)?;
            crate::collect::collect(&cfg, &tasks)?;
            crate::annotate::annotate(&cfg, &tasks)?;
            crate::train::train(&cfg, &tasks)?;
            for m in crate::eval::eval(&cfg, &tasks, crate::dataset::Split::Heldout)? {
                println!("{}", serde_json::to_string(&m)?);
            }
            Ok(())
        }
        Command::Init(t) => crate::probe::init(&cfg, &parse_tasks(&t, &cfg)?),
        Command::Probe(a) => {
            println!("{}", serde_json::to_string(&crate::probe::probe(&cfg, &a)?)?);
            Ok(())
        }
        Command::Serve => crate::serve::serve(&cfg, &common::shutdown::Shutdown::install()?, || {}),
    }
}
