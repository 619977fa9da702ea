//! The LS-Imagine annotator (paper §3.2.1–3.2.2): affordance maps by virtual exploration of
//! random-agent frames, a multimodal U-Net trained on them, and the service that answers the
//! actors' map requests with the U-Net. See docs/annotator.md.

pub mod annotate;
pub mod cli;
pub mod collect;
pub mod conditioning;
pub mod dataset;
pub mod eval;
pub mod explore;
pub mod fuse;
pub mod probe;
pub mod progress;
pub mod replicas;
pub mod scorer;
pub mod serve;
pub mod text;
pub mod train;
pub mod unet;

pub use serve::{BAD_SIZE, BAD_TASK, FAILED, NOT_READY, OK};

pub fn main() -> std::process::ExitCode {
    use clap::Parser;
    let cli = cli::Cli::parse();
    common::telemetry::init("annotator", &cli.log);
    common::telemetry::exit_on_error(cli::run(cli))
}
