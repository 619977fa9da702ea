//! Affordance maps, actors ↔ annotator: request/response with fixed-size frames. The frame travels at
//! render resolution (the annotator scores and zooms at full size, reference §4), the map comes back
//! at the same resolution, quantised to u8.

use super::{IceResult, Ipc, Services};
use anyhow::Result;
use iceoryx2::prelude::*;

/// Largest frame a request carries: 256×160 RGB (the MineDojo render size).
pub const MAX_FRAME_BYTES: usize = 256 * 160 * 3;
pub const MAX_MAP_BYTES: usize = 256 * 160;

#[repr(C)]
#[derive(Debug, ZeroCopySend)]
#[type_name("lsi::AffordanceRequest")]
pub struct AffordanceRequest {
    pub actor: u32,
    /// Index into the world's task table (the instruction).
    pub task: u32,
    pub width: u32,
    pub height: u32,
    pub seq: u64,
    pub frame: [u8; MAX_FRAME_BYTES],
}

#[repr(C)]
#[derive(Debug, ZeroCopySend)]
#[type_name("lsi::AffordanceResponse")]
pub struct AffordanceResponse {
    pub seq: u64,
    /// 0 = ok; otherwise the request was malformed (see `error` codes in the annotator).
    pub error: u32,
    pub width: u32,
    pub height: u32,
    pub _pad: u32,
    pub map: [u8; MAX_MAP_BYTES],
}

/// `AffordanceResponse::error` codes.
pub mod affordance_error {
    pub const OK: u32 = 0;
    /// No trained U-Net for this task (yet).
    pub const NOT_READY: u32 = 1;
    /// `task` is not an index of the world's task table.
    pub const BAD_TASK: u32 = 2;
    /// `width`/`height` are zero or the frame is larger than the request can carry.
    pub const BAD_SIZE: u32 = 3;
    /// The forward pass failed (logged by the annotator).
    pub const FAILED: u32 = 4;
}

pub type AffordancePort =
    iceoryx2::service::port_factory::request_response::PortFactory<Ipc, AffordanceRequest, (), AffordanceResponse, ()>;

impl Services {
    pub fn affordance_service(&self) -> Result<AffordancePort> {
        self.node
            .service_builder(&self.service_name("affordance")?)
            .request_response::<AffordanceRequest, AffordanceResponse>()
            .max_clients(self.max_ports())
            .max_servers(2)
            .max_nodes(self.max_nodes())
            .max_active_requests_per_client(4)
            .open_or_create()
            .ice("cannot open the affordance service")
    }
}

/// An actor's side of the service: one frame in, its map out, blocking (with one clear log line)
/// while no annotator answers, so an annotator restart pauses actors instead of failing them.
pub struct AffordanceClient {
    _port: AffordancePort,
    client: iceoryx2::port::client::Client<Ipc, AffordanceRequest, (), AffordanceResponse, ()>,
    actor: u32,
    task: u32,
    seq: u64,
}

/// A map, or why there is none.
pub enum MapReply {
    Map(Vec<u8>),
    /// The annotator has no trained model for the task yet: act without maps.
    NotReady,
}

impl Services {
    pub fn affordance_client(&self, actor: u32, task: u32) -> Result<AffordanceClient> {
        let port = self.affordance_service()?;
        let client = port.client_builder().create().ice("cannot create the affordance client")?;
        Ok(AffordanceClient { _port: port, client, actor, task, seq: 0 })
    }
}

impl AffordanceClient {
    /// Ask for the map of an RGB frame (`width`×`height`×3). Waits for an answer; a request nobody
    /// answered within a second is sent again.
    pub fn map(&mut self, frame: &[u8], width: usize, height: usize, stop: &crate::shutdown::Shutdown) -> Result<MapReply> {
        anyhow::ensure!(frame.len() == width * height * 3 && frame.len() <= MAX_FRAME_BYTES, "frame of {width}×{height} does not fit a request");
        let mut warned = false;
        loop {
            self.seq += 1;
            let req = self.client.loan_uninit().ice("cannot loan an affordance request")?;
            // SAFETY: every field is written below before the request is sent; the frame bytes
            // past `frame.len()` are never read by the annotator (it reads width·height·3).
            let mut req = unsafe { req.assume_init() };
            let p = req.payload_mut();
            (p.actor, p.task, p.width, p.height, p.seq) = (self.actor, self.task, width as u32, height as u32, self.seq);
            p.frame[..frame.len()].copy_from_slice(frame);
            let pending = req.send().ice("cannot send an affordance request")?;
            let sent = std::time::Instant::now();
            while sent.elapsed() < std::time::Duration::from_secs(1) {
                if stop.requested() {
                    anyhow::bail!("stopped while waiting for an affordance map");
                }
                if let Some(r) = pending.receive().ice("cannot receive an affordance map")? {
                    let r = r.payload();
                    return match r.error {
                        affordance_error::OK => Ok(MapReply::Map(r.map[..width * height].to_vec())),
                        affordance_error::NOT_READY => Ok(MapReply::NotReady),
                        e => anyhow::bail!("the annotator refused a {width}×{height} frame (error {e})"),
                    };
                }
                // Sleep, not spin: several actors share two cores with the annotator itself.
                std::thread::sleep(std::time::Duration::from_micros(50));
            }
            if !warned {
                tracing::warn!(actor = self.actor, "no answer from the annotator: waiting for it (is it running?)");
                warned = true;
            }
        }
    }
}
