use common::config::ConfigArgs;
use common::telemetry::LogArgs;
use std::path::PathBuf;

/// Receive tuples from the actors into the replay and train on them.
#[derive(Debug, clap::Parser)]
#[command(name = "learner", version)]
pub struct Cli {
    #[command(subcommand)]
    pub cmd: Option<Cmd>,
    /// Where to write the learner's counters as JSON (default: <run dir>/stats/learner.json).
    #[arg(long)]
    pub stats_file: Option<PathBuf>,
    /// Reload the replay from the run's MCAP episodes before serving.
    #[arg(long)]
    pub reload: bool,
    /// Continue a stopped or killed run: agent and counters from its last checkpoint, replay from
    /// its MCAP episodes.
    #[arg(long)]
    pub resume: bool,
    #[command(flatten)]
    pub config: ConfigArgs,
    #[command(flatten)]
    pub log: LogArgs,
}

#[derive(Clone, Debug, clap::Subcommand)]
pub enum Cmd {
    /// Load and validate the config (all layers), print it as TOML, and exit.
    CheckConfig,
    /// Print the hash of the settings that shape the annotator's U-Net (`deploy/local.sh` names
    /// its U-Net cache by it), and exit.
    AnnotatorFingerprint,
    /// Print one status line of a run (from its stats files).
    Status {
        #[arg(long)]
        run_dir: PathBuf,
    },
    /// Draw the world model before and after a jumpy transition (a recorded long-term tuple),
    /// from the run's checkpoint: <run dir>/plots/imagination.png unless --out.
    Strip {
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// What the checkpoint's model predicts at the successes on disk: reward and end at the
    /// success step, and per action one step before it (reward, end, value, actor probability).
    Probe {
        /// The most recent successful episodes to read.
        #[arg(long, default_value_t = 50)]
        episodes: usize,
    },
    /// Redraw a run's curves (<run dir>/plots/*.png) from its metrics, as the learner does at
    /// every checkpoint.
    Plots {
        #[arg(long)]
        run_dir: PathBuf,
    },
    /// One curve of several runs in one PNG, each run its own colour (an experiment's runs side
    /// by side).
    Compare {
        /// A run to draw, as LABEL=RUN_DIR; repeat for each run.
        #[arg(long = "run", value_name = "LABEL=RUN_DIR", required = true, value_parser = parse_labelled)]
        runs: Vec<(String, PathBuf)>,
        /// The series, as KIND/NAME: `episode/…` from the episode writer (success, return,
        /// jump_frequency, …), anything else from the training log (e.g. train/actor_entropy).
        #[arg(long, default_value = "episode/success")]
        metric: String,
        #[arg(long, default_value = "Success rate (EMA over episodes)")]
        title: String,
        /// The PNG to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// Load a directory of MCAP episodes into a replay and print its digest and size as JSON.
    Digest {
        /// Directory holding *.mcap episodes (e.g. <run dir>/episodes).
        dir: PathBuf,
    },
}

fn parse_labelled(s: &str) -> Result<(String, PathBuf), String> {
    match s.split_once('=') {
        Some((label, dir)) if !label.is_empty() && !dir.is_empty() => Ok((label.to_owned(), PathBuf::from(dir))),
        _ => Err(format!("{s:?}: expected LABEL=RUN_DIR")),
    }
}
