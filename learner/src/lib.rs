//! The LS-Imagine learner process: keeps the replay, trains the world model and the actor-critic,
//! broadcasts policy weights.

mod checkpoint;
mod cli;
mod ingest;
mod plots;
mod probe;
mod run;
mod status;
mod strip;
mod train;
mod writer;
pub mod replay;

pub use cli::{Cli, Cmd};
pub use ingest::Ingest;

/// The binary's entry point.
pub fn main() -> std::process::ExitCode {
    use clap::Parser;
    let cli = Cli::parse();
    common::telemetry::init("learner", &cli.log);
    common::telemetry::exit_on_error(match cli.cmd.clone() {
        None => run::serve(cli),
        Some(Cmd::Digest { dir }) => run::digest(&dir),
        Some(Cmd::CheckConfig) => cli.config.load().map(|c| print!("{}", c.to_toml())).map_err(Into::into),
        Some(Cmd::AnnotatorFingerprint) => cli.config.load().map(|c| println!("{}", c.annotator_fingerprint())).map_err(Into::into),
        Some(Cmd::Status { run_dir }) => status::print(&run_dir),
        Some(Cmd::Plots { run_dir }) => plots::redraw(&run_dir),
        Some(Cmd::Compare { runs, metric, title, out }) => plots::compare(&runs, &metric, &title, &out),
        Some(Cmd::Probe { episodes }) => cli.config.load().map_err(Into::into).and_then(|c| probe::run(&c, episodes)),
        Some(Cmd::Strip { out }) => cli.config.load().map_err(Into::into).and_then(|c| {
            let out = out.unwrap_or_else(|| c.run.dir.join("plots").join("imagination.png"));
            strip::draw(&c, &out)
        }),
    })
}
