//! The LS-Imagine actor process: steps an environment, builds the paper's tuples and pushes them
//! through iceoryx2 to the learner.

pub mod affordance;
mod cli;
mod env;
mod episode;
pub mod eval;
mod fake_long;
mod policy;
mod run;
pub mod shaping;

pub use cli::Cli;
pub use env::{Environment, StepResult, WorldEnv};
pub use run::run;

/// The binary's entry point.
pub fn main() -> std::process::ExitCode {
    use clap::Parser;
    let cli = Cli::parse();
    common::telemetry::init("actor", &cli.log);
    let result = match &cli.cmd {
        Some(cli::Cmd::Eval(args)) => eval::eval(args),
        Some(cli::Cmd::EvalMerge(args)) => eval::merge(args),
        None => run(cli),
    };
    common::telemetry::exit_on_error(result)
}
