//! Policy weights, learner → actors: a byte-slice service with a versioned, checksummed header.
//! History 1 and safe overflow: a late or slow actor gets the newest version, never a queue of old ones.

use super::{IceResult, Ipc, Services};
use anyhow::Result;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;

type WeightsPort = iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [u8], WeightsHeader>;

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, ZeroCopySend)]
#[type_name("lsi::WeightsHeader")]
pub struct WeightsHeader {
    /// Increases with every broadcast; actors keep the newest they have seen.
    pub version: u64,
    pub len: u64,
    pub checksum: u32,
    pub _pad: u32,
}

impl Services {
    fn weights_service(&self) -> Result<WeightsPort> {
        self.node
            .service_builder(&self.service_name("weights")?)
            .publish_subscribe::<[u8]>()
            .user_header::<WeightsHeader>()
            .max_publishers(2)
            .max_subscribers(self.max_ports())
            .max_nodes(self.max_nodes())
            .history_size(1)
            .subscriber_max_buffer_size(1)
            .enable_safe_overflow(true)
            .open_or_create()
            .ice("cannot open the weights service")
    }

    pub fn weights_publisher(&self) -> Result<WeightsPublisher> {
        let service = self.weights_service()?;
        // One static segment sized for the largest model avoids power-of-two regrowth.
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(self.cfg.max_weights_mib << 20)
            .allocation_strategy(AllocationStrategy::Static)
            .create()
            .ice("cannot create the weights publisher")?;
        Ok(WeightsPublisher { _service: service, publisher, version: 0 })
    }

    pub fn weights_subscriber(&self) -> Result<WeightsSubscriber> {
        let service = self.weights_service()?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(1)
            .history_request(1)
            .create()
            .ice("cannot create the weights subscriber")?;
        Ok(WeightsSubscriber { _service: service, subscriber, version: 0 })
    }
}

pub struct WeightsPublisher {
    _service: WeightsPort,
    publisher: Publisher<Ipc, [u8], WeightsHeader>,
    version: u64,
}

impl WeightsPublisher {
    /// Broadcast a new version; returns its number.
    pub fn publish(&mut self, blob: &[u8]) -> Result<u64> {
        self.version += 1;
        let sample = self.publisher.loan_slice_uninit(blob.len()).ice("cannot loan a weights sample (blob larger than transport.max_weights_mib?)")?;
        let mut sample = sample.write_from_slice(blob);
        *sample.user_header_mut() =
            WeightsHeader { version: self.version, len: blob.len() as u64, checksum: crc32fast::hash(blob), _pad: 0 };
        sample.send().ice("cannot send weights")?;
        Ok(self.version)
    }

    /// Deliver the history to late joiners (they attach on our next send or update).
    pub fn update_connections(&self) {
        let _ = self.publisher.update_connections();
    }
}

pub struct WeightsSubscriber {
    _service: WeightsPort,
    subscriber: Subscriber<Ipc, [u8], WeightsHeader>,
    version: u64,
}

impl WeightsSubscriber {
    /// The newest intact blob newer than the last one returned, if any; never blocks.
    pub fn poll(&mut self) -> Result<Option<(u64, Vec<u8>)>> {
        let mut newest = None;
        while let Some(s) = self.subscriber.receive().ice("cannot receive weights")? {
            let h = *s.user_header();
            if h.version > self.version && h.len as usize == s.payload().len() && crc32fast::hash(s.payload()) == h.checksum {
                self.version = h.version;
                newest = Some((h.version, s.payload().to_vec()));
            } else if h.version > self.version {
                tracing::warn!(version = h.version, "dropped a corrupt weights blob");
            }
        }
        Ok(newest)
    }
}
