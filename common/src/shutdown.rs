//! One stop flag per process, raised by SIGINT/SIGTERM. iceoryx2's own node signal handling is
//! disabled (see `service`), so loops only need to poll [`Shutdown::requested`].

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(Clone)]
pub struct Shutdown(Arc<AtomicBool>);

impl Shutdown {
    /// Install the handlers; a second signal while stopping exits at once.
    pub fn install() -> anyhow::Result<Self> {
        let flag = Arc::new(AtomicBool::new(false));
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            signal_hook::flag::register_conditional_shutdown(sig, 130, flag.clone())?;
            signal_hook::flag::register(sig, flag.clone())?;
        }
        Ok(Self(flag))
    }
    /// A flag no signal raises (tests, benchmarks).
    pub fn manual() -> Self {
        Self(Arc::new(AtomicBool::new(false)))
    }
    pub fn requested(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
    pub fn request(&self) {
        self.0.store(true, Ordering::Relaxed)
    }
}
