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
