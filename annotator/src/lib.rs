//! The LS-Imagine annotator process. Its affordance pipeline (virtual exploration, the multimodal
//! U-Net, batched serving) is the annotator issue's work; until then it holds the affordance service
//! open and answers every request with `NOT_READY`, so actors can tell "no maps yet" from "no
//! annotator".

mod serve;

/// Error code of a response: no map could be made yet.
pub const NOT_READY: u32 = 1;

/// Affordance maps for the actors.
#[derive(Debug, clap::Parser)]
#[command(name = "annotator", version)]
pub struct Cli {
    #[command(flatten)]
    pub config: common::config::ConfigArgs,
    #[command(flatten)]
    pub log: common::telemetry::LogArgs,
}

pub fn main() -> std::process::ExitCode {
    use clap::Parser;
    let cli = Cli::parse();
    common::telemetry::init("annotator", &cli.log);
    common::telemetry::exit_on_error(serve::serve(cli))
}
