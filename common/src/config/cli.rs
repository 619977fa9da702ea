//! The config flags every process binary shares (flattened into each binary's clap parser).

use super::{Config, ConfigError};
use std::path::PathBuf;

#[derive(Clone, Debug, Default, clap::Args)]
pub struct ConfigArgs {
    /// TOML config file (its values override the preset's).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Preset to start from: paper, cpu or tiny.
    #[arg(long)]
    pub preset: Option<String>,
    /// Override one value, e.g. --set replay.batch=8 (repeatable; applied last).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
    /// The run directory (same as --set run.dir=...).
    #[arg(long)]
    pub run_dir: Option<PathBuf>,
    /// iceoryx2 service-name prefix (same as --set transport.prefix=...).
    #[arg(long)]
    pub prefix: Option<String>,
}

impl ConfigArgs {
    pub fn load(&self) -> Result<Config, ConfigError> {
        let mut o = self.overrides.clone();
        if let Some(d) = &self.run_dir {
            o.push(format!("run.dir={:?}", d.display().to_string()));
        }
        if let Some(p) = &self.prefix {
            o.push(format!("transport.prefix={p:?}"));
        }
        Config::load(self.preset.as_deref(), self.config.as_deref(), &o)
    }
}
