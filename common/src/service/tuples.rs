//! Tuples, actors → learner: one publish-subscribe service of u64 slices (8-aligned bodies) with a
//! [`TupleHeader`]; short tuples, long tuples and label patches share it so they stay in order.

use super::{IceResult, Ipc, Services};
use crate::shutdown::Shutdown;
use crate::tuple::{checksum, decode, Body, DecodeError, Received, TupleHeader, MAX_BODY_WORDS};
use anyhow::{bail, Result};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::BackpressureAction;
use iceoryx2::prelude::*;
use std::mem::MaybeUninit;
use std::time::{Duration, Instant};

type TuplePort = iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [u64], TupleHeader>;

/// A blocked delivery gives up after this long so the sender can clean up dead nodes and retry.
const BLOCKED_RETRY: Duration = Duration::from_millis(500);

impl Services {
    fn tuple_service(&self) -> Result<TuplePort> {
        self.node
            .service_builder(&self.service_name("tuples")?)
            .publish_subscribe::<[u64]>()
            .user_header::<TupleHeader>()
            .max_publishers(self.max_ports())
            .max_subscribers(2)
            .max_nodes(self.max_nodes())
            .subscriber_max_buffer_size(self.cfg.subscriber_buffer)
            .history_size(0)
            .enable_safe_overflow(false)
            .open_or_create()
            .ice("cannot open the tuple service")
    }

    /// The sending end of one actor process.
    pub fn tuple_sender(&self, actor: u32, incarnation: u64, shutdown: Shutdown) -> Result<TupleSender> {
        let service = self.tuple_service()?;
        let stop = shutdown.clone();
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(MAX_BODY_WORDS)
            .allocation_strategy(AllocationStrategy::Static)
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            // Wait while the learner's queue is full, but not for ever: a dead learner would freeze us.
            .set_backpressure_handler(move |info: &iceoryx2::port::BackpressureInfo| {
                if stop.requested() || info.elapsed_time > BLOCKED_RETRY {
                    BackpressureAction::DiscardDataAndFail
                } else {
                    BackpressureAction::Retry
                }
            })
            .create()
            .ice("cannot create the tuple publisher")?;
        Ok(TupleSender { service, publisher, actor, incarnation, seq: 0, shutdown, stats: SendStats::default() })
    }

    /// The receiving end, in the learner.
    pub fn tuple_receiver(&self) -> Result<TupleReceiver> {
        let service = self.tuple_service()?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(self.cfg.subscriber_buffer)
            .create()
            .ice("cannot create the tuple subscriber")?;
        Ok(TupleReceiver { _service: service, subscriber, verify: self.cfg.verify_checksums })
    }
}

#[derive(Clone, Copy, Debug, Default)]
pub struct SendStats {
    pub sent: [u64; 4],
    /// Sends that reached no subscriber or were given up on, and were sent again.
    pub retries: u64,
}

pub struct TupleSender {
    service: TuplePort,
    publisher: Publisher<Ipc, [u64], TupleHeader>,
    actor: u32,
    incarnation: u64,
    seq: u64,
    shutdown: Shutdown,
    pub stats: SendStats,
}

impl TupleSender {
    /// Build a body in place in shared memory and deliver it; `fill` gets a zeroed body and may be
    /// called again if the first attempt reached nobody. Returns once the learner has it queued.
    pub fn send_with<B: Body>(&mut self, mut fill: impl FnMut(&mut B)) -> Result<()> {
        self.deliver::<B>(|bytes| {
            bytes.fill(0);
            fill(bytemuck::from_bytes_mut(bytes));
        })
    }

    /// Send a body that already exists: one copy into shared memory, no zeroing first.
    pub fn send<B: Body>(&mut self, body: &B) -> Result<()> {
        self.deliver::<B>(|bytes| bytes.copy_from_slice(bytemuck::bytes_of(body)))
    }

    /// Loan, let `write` initialise every byte of the body, checksum, send; retry until delivered.
    fn deliver<B: Body>(&mut self, mut write: impl FnMut(&mut [u8])) -> Result<()> {
        let len = std::mem::size_of::<B>();
        let words = len / 8;
        let started = Instant::now();
        let mut warned = false;
        loop {
            if self.shutdown.requested() {
                bail!("stopped while sending a tuple");
            }
            let mut sample = self.publisher.loan_slice_uninit(words).ice("cannot loan a tuple sample")?;
            let payload: &mut [MaybeUninit<u64>] = sample.payload_mut();
            // SAFETY: `write` initialises every byte (both callers do), before anything reads them;
            // u64 has no invalid bit patterns.
            let bytes: &mut [u8] = unsafe { std::slice::from_raw_parts_mut(payload.as_mut_ptr() as *mut u8, len) };
            write(bytes);
            let crc = checksum(bytes);
            *sample.user_header_mut() = TupleHeader {
                kind: B::KIND as u32,
                actor: self.actor,
                seq: self.seq,
                incarnation: self.incarnation,
                checksum: crc,
                body_len: len as u32,
            };
            // SAFETY: the payload is fully initialised above.
            let sample = unsafe { sample.assume_init() };
            match sample.send() {
                Ok(n) if n > 0 => {
                    self.seq += 1;
                    self.stats.sent[B::KIND as usize] += 1;
                    return Ok(());
                }
                // Nobody connected yet (or the learner's queue stayed full): never drop, try again.
                Ok(_) | Err(_) => {
                    self.stats.retries += 1;
                    if !warned && started.elapsed() > Duration::from_secs(2) {
                        tracing::warn!(
                            actor = self.actor,
                            subscribers = self.service.dynamic_config().number_of_subscribers(),
                            "waiting for the learner to take tuples"
                        );
                        warned = true;
                    }
                    std::thread::sleep(Duration::from_millis(1));
                }
            }
        }
    }

    pub fn seq(&self) -> u64 {
        self.seq
    }
}

pub struct TupleReceiver {
    _service: TuplePort,
    subscriber: Subscriber<Ipc, [u64], TupleHeader>,
    verify: bool,
}

impl TupleReceiver {
    /// Hand up to `max` waiting messages, in place, to `f`; returns how many there were.
    pub fn drain(&mut self, max: usize, mut f: impl FnMut(&TupleHeader, Result<Received<'_>, DecodeError>)) -> Result<usize> {
        let mut n = 0;
        while n < max {
            let Some(sample) = self.subscriber.receive().ice("cannot receive tuples")? else { break };
            let header = *sample.user_header();
            let bytes: &[u8] = bytemuck::cast_slice(sample.payload());
            f(&header, decode(&header, bytes, self.verify));
            n += 1;
        }
        Ok(n)
    }
}

/// What a receive loop does when it found nothing: sleep at once, and longer while nothing keeps
/// coming. A spin before sleeping buys latency the learner has no use for (tuples only feed the
/// replay) and, with tuples arriving every few microseconds, catches each next one in time and so
/// never sleeps: the receiver then burns a core to take tuples one by one. Sleeping instead lets
/// them queue and be taken in batches, with one wake-up per batch. The first sleep is short
/// enough that even a fast actor's queue (hundreds of tuples) cannot fill before the next drain;
/// an idle learner backs off to [`IDLE_MAX_SLEEP`], a few hundred wake-ups a second.
pub fn idle(spins: &mut u32, got: usize) {
    if got > 0 {
        *spins = 0;
        return;
    }
    let sleep = IDLE_FIRST_SLEEP.saturating_mul(1 << (*spins).min(8)).min(IDLE_MAX_SLEEP);
    *spins = spins.saturating_add(1);
    std::thread::sleep(sleep);
}

/// The first sleep of [`idle`] after tuples stopped coming.
const IDLE_FIRST_SLEEP: Duration = Duration::from_micros(100);
/// The longest: a 256-tuple queue takes longer than this to fill even at 500,000 tuples/s.
const IDLE_MAX_SLEEP: Duration = Duration::from_micros(400);
