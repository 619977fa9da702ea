//! What every LS-Imagine process shares: the wire types, the config, the tracing set-up, the
//! iceoryx2 services and the MCAP episode format.

pub mod tuple;
pub mod episode_file;
pub mod config;
pub mod telemetry;
pub mod shutdown;
pub mod service;
pub mod stats;
pub mod metrics;
pub mod stream;
