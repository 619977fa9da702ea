//! Tuples, actors → learner: one publish-subscribe service of u64 slices (8-aligned bodies) with a
//! [`TupleHeader`]; short tuples, long tuples and label patches share it so they stay in order.

use super::slots::{ActorSlots, ArenaSubscriber, SLOT_BYTES};
use super::{IceResult, Ipc, Services};
use crate::shutdown::Shutdown;
use crate::tuple::{checksum, decode, Body, DecodeError, LongTuple, Received, ShortTuple, SlotNote, TupleHeader, TupleKind, MAX_BODY_WORDS, OBS_BYTES};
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
        // Without the announcement service (never, in this project) tuples travel whole.
        let arena = self.arena_subscriber().map_err(|e| tracing::warn!("{e:#}")).ok();
        Ok(TupleSender {
            service,
            publisher,
            actor,
            incarnation,
            seq: 0,
            shutdown,
            stats: SendStats::default(),
            arena,
            slots: None,
            scratch: None,
            warned_slots: false,
            since_refresh: 0,
        })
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
    /// By [`TupleKind`] as index; a tuple sent through a slot counts as its short or long kind.
    pub sent: [u64; 4],
    /// Sends that reached no subscriber or were given up on, and were sent again.
    pub retries: u64,
    /// Short and long tuples whose pixels went through a learner slot (service::slots).
    pub in_slots: u64,
}

pub struct TupleSender {
    service: TuplePort,
    publisher: Publisher<Ipc, [u64], TupleHeader>,
    actor: u32,
    incarnation: u64,
    seq: u64,
    shutdown: Shutdown,
    pub stats: SendStats,
    arena: Option<ArenaSubscriber>,
    slots: Option<ActorSlots>,
    /// Where a short or long tuple is built before its pixels go into a slot.
    scratch: Option<Box<ShortTuple>>,
    warned_slots: bool,
    since_refresh: u32,
}

/// Sends between two looks at the slot announcements while slots are mapped.
const REFRESH_EVERY: u32 = 64;

impl TupleSender {
    /// Build a body and deliver it; `fill` gets a zeroed body and may be called again if the first
    /// attempt reached nobody. Returns once the learner has it queued.
    pub fn send_with<B: Body>(&mut self, mut fill: impl FnMut(&mut B)) -> Result<()> {
        if self.use_slots::<B>() {
            // Reused, not reallocated: taken out only while `deliver_in_slot` borrows `self`.
            let mut scratch = self.scratch.take().unwrap_or_else(bytemuck::allocation::zeroed_box);
            bytemuck::bytes_of_mut(&mut *scratch).fill(0);
            fill(bytemuck::from_bytes_mut(&mut bytemuck::bytes_of_mut(&mut *scratch)[..std::mem::size_of::<B>()]));
            let r = self.deliver_in_slot(B::KIND == TupleKind::Long, &scratch);
            self.scratch = Some(scratch);
            return r;
        }
        // In place in shared memory: the full body travels on the service.
        self.deliver::<B>(|bytes| {
            bytes.fill(0);
            fill(bytemuck::from_bytes_mut(bytes));
        })
    }

    /// Send a body that already exists.
    pub fn send<B: Body>(&mut self, body: &B) -> Result<()> {
        if self.use_slots::<B>() {
            let t: &ShortTuple = bytemuck::from_bytes(&bytemuck::bytes_of(body)[..std::mem::size_of::<ShortTuple>()]);
            return self.deliver_in_slot(B::KIND == TupleKind::Long, t);
        }
        self.deliver::<B>(|bytes| bytes.copy_from_slice(bytemuck::bytes_of(body)))
    }

    /// Short and long tuples go through a slot once the learner has announced its pools.
    fn use_slots<B: Body>(&mut self) -> bool {
        const _: () = assert!(std::mem::size_of::<ShortTuple>() == std::mem::size_of::<LongTuple>());
        matches!(B::KIND, TupleKind::Short | TupleKind::Long) && {
            // A look at the announcements costs about what the note's send does: not every time
            // once mapped (a send that fails looks every time, so a new learner is seen at once).
            self.since_refresh += 1;
            if self.slots.is_none() || self.since_refresh >= REFRESH_EVERY {
                self.refresh_slots();
                self.since_refresh = 0;
            }
            self.slots.is_some()
        }
    }

    /// Map the newest announced pools (a new learner announces new ones).
    fn refresh_slots(&mut self) {
        let Some(sub) = &self.arena else { return };
        let info = match sub.poll() {
            Ok(Some(info)) => info,
            Ok(None) => return,
            Err(e) => {
                tracing::warn!(actor = self.actor, "{e:#}");
                return;
            }
        };
        if self.slots.as_ref().is_some_and(|s| s.info == info) {
            return;
        }
        self.slots = None;
        if (self.actor as usize) >= info.actors as usize {
            tracing::warn!(actor = self.actor, actors = info.actors, "the learner has no replay slots for this actor id: sending whole tuples");
            return;
        }
        match ActorSlots::open(info) {
            Ok(s) => {
                tracing::info!(actor = self.actor, generation = format!("{:016x}", info.generation), "writing tuples into the learner's replay slots");
                self.slots = Some(s);
            }
            // E.g. another PID namespace: the service still carries whole tuples.
            Err(e) if !self.warned_slots => {
                tracing::warn!(actor = self.actor, "{e:#}: sending whole tuples");
                self.warned_slots = true;
            }
            Err(_) => {}
        }
    }

    /// Write `t`'s pixels into a granted slot and deliver its note; if the learner changes on the
    /// way (a new generation), start again in the new one's slots, or send `t` whole if none.
    fn deliver_in_slot(&mut self, long: bool, t: &ShortTuple) -> Result<()> {
        let kind = if long { TupleKind::LongInSlot } else { TupleKind::ShortInSlot };
        let started = Instant::now();
        let mut held: Option<(u64, u32, u32)> = None;
        let mut warned = false;
        loop {
            if self.shutdown.requested() {
                bail!("stopped while sending a tuple");
            }
            let Some(slots) = &self.slots else {
                let body = bytemuck::bytes_of(t);
                let write = |bytes: &mut [u8]| bytes.copy_from_slice(body);
                return if long { self.deliver::<LongTuple>(write) } else { self.deliver::<ShortTuple>(write) };
            };
            let generation = slots.info.generation;
            if held.is_some_and(|h| h.0 != generation) {
                held = None;
            }
            let (_, slot, crc) = match held {
                Some(h) => h,
                None => {
                    let pool = if long { &slots.long } else { &slots.short };
                    let Some(slot) = pool.take(self.actor as usize) else {
                        // The learner tops the ring up as it takes tuples: a wait here is backpressure.
                        warned |= self.warn_waiting(started, warned, "waiting for a replay slot from the learner");
                        std::thread::sleep(Duration::from_micros(200));
                        self.refresh_slots();
                        continue;
                    };
                    // SAFETY: the slot was granted to this actor alone and is SLOT_BYTES long.
                    let dst = unsafe { std::slice::from_raw_parts_mut(pool.slot_ptr(slot), SLOT_BYTES) };
                    // A plain copy: the learner reads the slot next, from this core's cache (a
                    // streaming copy sent it to memory and made the learner's CRC read slower).
                    dst[..OBS_BYTES].copy_from_slice(&t.obs);
                    dst[OBS_BYTES..].copy_from_slice(&t.affordance);
                    let crc = checksum(dst);
                    *held.insert((generation, slot, crc))
                }
            };
            let note = SlotNote::of(t, generation, slot, crc);
            if self.try_send(kind, bytemuck::bytes_of(&note))? {
                self.stats.sent[if long { 2 } else { 1 }] += 1;
                self.stats.in_slots += 1;
                return Ok(());
            }
            warned |= self.warn_waiting(started, warned, "waiting for the learner to take tuples");
            std::thread::sleep(Duration::from_millis(1));
            self.refresh_slots();
        }
    }

    /// Loan, let `write` initialise every byte of the body, checksum, send; retry until delivered.
    fn deliver<B: Body>(&mut self, mut write: impl FnMut(&mut [u8])) -> Result<()> {
        let started = Instant::now();
        let mut warned = false;
        loop {
            if self.shutdown.requested() {
                bail!("stopped while sending a tuple");
            }
            if self.try_send_with(B::KIND, std::mem::size_of::<B>(), &mut write)? {
                self.stats.sent[B::KIND as usize] += 1;
                return Ok(());
            }
            warned |= self.warn_waiting(started, warned, "waiting for the learner to take tuples");
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    fn try_send(&mut self, kind: TupleKind, body: &[u8]) -> Result<bool> {
        self.try_send_with(kind, body.len(), &mut |bytes: &mut [u8]| bytes.copy_from_slice(body))
    }

    /// One attempt: true once a subscriber has the message queued. Nobody connected yet, or the
    /// learner's queue stayed full: false, and the caller tries again (never drops).
    fn try_send_with(&mut self, kind: TupleKind, len: usize, write: &mut dyn FnMut(&mut [u8])) -> Result<bool> {
        let mut sample = self.publisher.loan_slice_uninit(len.div_ceil(8)).ice("cannot loan a tuple sample")?;
        let payload: &mut [MaybeUninit<u64>] = sample.payload_mut();
        // SAFETY: `write` initialises every byte (all callers do), before anything reads them;
        // u64 has no invalid bit patterns.
        let bytes: &mut [u8] = unsafe { std::slice::from_raw_parts_mut(payload.as_mut_ptr() as *mut u8, len) };
        write(bytes);
        let crc = checksum(bytes);
        *sample.user_header_mut() =
            TupleHeader { kind: kind as u32, actor: self.actor, seq: self.seq, incarnation: self.incarnation, checksum: crc, body_len: len as u32 };
        // SAFETY: the payload is fully initialised above.
        let sample = unsafe { sample.assume_init() };
        match sample.send() {
            Ok(n) if n > 0 => {
                self.seq += 1;
                Ok(true)
            }
            Ok(_) | Err(_) => {
                self.stats.retries += 1;
                Ok(false)
            }
        }
    }

    /// Warn once when a send has waited for 2 s; returns whether it warned now.
    fn warn_waiting(&self, started: Instant, warned: bool, what: &str) -> bool {
        if warned || started.elapsed() <= Duration::from_secs(2) {
            return false;
        }
        tracing::warn!(actor = self.actor, subscribers = self.service.dynamic_config().number_of_subscribers(), "{what}");
        true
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
