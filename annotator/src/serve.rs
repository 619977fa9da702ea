use crate::{Cli, NOT_READY};
use anyhow::Result;
use common::service::{AffordanceResponse, Services};
use common::shutdown::Shutdown;
use std::time::Duration;

pub fn serve(cli: Cli) -> Result<()> {
    let cfg = cli.config.load()?;
    let shutdown = Shutdown::install()?;
    let mut services = Services::new("annotator", &cfg.service_prefix(), cfg.actor.count, &cfg.transport)?;
    let port = services.affordance_service()?;
    let server = port.server_builder().create().map_err(|e| anyhow::anyhow!("cannot create the affordance server: {e:?}"))?;
    tracing::info!(prefix = services.prefix(), "annotator serving (no affordance model yet: answers NOT_READY)");
    let mut answered = 0u64;
    while !shutdown.requested() {
        let mut any = false;
        while let Some(req) = server.receive().map_err(|e| anyhow::anyhow!("cannot receive requests: {e:?}"))? {
            any = true;
            let seq = req.payload().seq;
            let resp = req.loan_uninit().map_err(|e| anyhow::anyhow!("cannot loan a response: {e:?}"))?;
            let mut resp = resp.write_payload(AffordanceResponse {
                seq,
                error: NOT_READY,
                width: 0,
                height: 0,
                _pad: 0,
                map: [0; common::service::MAX_MAP_BYTES],
            });
            let _ = &mut resp;
            resp.send().map_err(|e| anyhow::anyhow!("cannot send a response: {e:?}"))?;
            answered += 1;
        }
        services.maybe_cleanup();
        if !any {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    tracing::info!(answered, "annotator stopped");
    Ok(())
}
