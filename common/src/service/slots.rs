//! Replay slots in shared memory, owned by the learner and filled by the actors.
//!
//! The learner maps a memfd (anonymous shared memory: no /dev/shm file, so no tmpfs size limit,
//! and it lives exactly as long as the learner) holding its replay's pixel slots and, per actor
//! id, a ring of slot grants. An actor writes a tuple's o_t and M_t straight into a granted slot
//! and sends only a [`SlotNote`] on the tuple service; the learner checks the pixels' CRC where
//! they lie and keeps the slot. What the learner no longer does is copy 16 KB per tuple into its
//! replay, the half of its receive cost that remained (docs/transport.md).
//!
//! A ring has one producer (the learner) and one consumer (the actor id, over all its
//! incarnations): its counters live in the learner's memory, so a restarted actor goes on where
//! the dead one stopped, and slots the dead one took but never announced show up as gaps in the
//! learner's record of what it granted (the learner frees them).
//!
//! Actors find the memfd through `/proc/<learner pid>/fd/<fd>`, announced on a small service with
//! history ([`ArenaInfo`]); a new learner announces a new generation and notes of an older one are
//! refused, since their slots belong to memory the new learner never had.

use super::{IceResult, Ipc, Services};
use crate::tuple::{MAP_BYTES, OBS_BYTES};
use anyhow::{bail, Context, Result};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use std::fs::File;
use std::os::fd::{AsRawFd, FromRawFd};
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};

/// One slot: o_t then M_t, a whole number of cache lines (16 KiB).
pub const SLOT_BYTES: usize = OBS_BYTES + MAP_BYTES;
const _: () = assert!(SLOT_BYTES % 64 == 0 && OBS_BYTES % 64 == 0);
/// Grants an actor may hold: well above a subscriber queue's worth of tuples in flight, so an
/// actor never waits for a grant while the learner keeps up.
pub const RING: usize = 512;
const MAGIC: u64 = u64::from_le_bytes(*b"LSISLOTS");
const PAGE: usize = 4096;

#[repr(C, align(64))]
struct Header {
    magic: u64,
    generation: u64,
    slots: u64,
    actors: u64,
}

/// The counters sit on lines of their own: each side writes one and only reads the other.
#[repr(C, align(64))]
struct Grants {
    /// Grants taken, written by the actor.
    taken: AtomicU64,
    _pad0: [u64; 7],
    /// Grants given, written by the learner.
    given: AtomicU64,
    _pad1: [u64; 7],
    ring: [AtomicU32; RING],
}

/// Where the learner's slots are, for the actors.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("lsi::ArenaInfo")]
pub struct ArenaInfo {
    pub pid: u32,
    pub actors: u32,
    /// Random per learner start; every [`crate::tuple::SlotNote`] carries it.
    pub generation: u64,
    pub short_fd: u32,
    pub long_fd: u32,
    pub short_slots: u64,
    pub long_slots: u64,
}

/// One memfd of slots with its grant rings.
pub struct SlotPool {
    map: memmap2::MmapRaw,
    _file: File,
    slots: usize,
    actors: usize,
    generation: u64,
}

fn layout(actors: usize, slots: usize) -> (usize, usize) {
    let head = std::mem::size_of::<Header>() + actors * std::mem::size_of::<Grants>();
    let data = head.div_ceil(PAGE) * PAGE;
    (data, data + slots * SLOT_BYTES)
}

impl SlotPool {
    /// The learner's side: a new, zeroed pool (pages cost memory only once written).
    pub fn create(name: &str, slots: usize, actors: usize, generation: u64) -> Result<Self> {
        let cname = std::ffi::CString::new(name).context("slot pool name")?;
        // SAFETY: memfd_create with a valid C string; the fd is owned by the File below.
        let fd = unsafe { libc::memfd_create(cname.as_ptr(), libc::MFD_CLOEXEC) };
        if fd < 0 {
            bail!("cannot create the shared replay slots (memfd_create): {}", std::io::Error::last_os_error());
        }
        // SAFETY: a fresh fd nobody else owns.
        let file = unsafe { File::from_raw_fd(fd) };
        let (_, len) = layout(actors, slots);
        file.set_len(len as u64).with_context(|| format!("cannot size the shared replay slots to {} MiB", len >> 20))?;
        let pool = Self::map(file, slots, actors, generation)?;
        // SAFETY: the header lies at the start of the mapping, which is ours alone so far.
        unsafe { pool.map.as_mut_ptr().cast::<Header>().write(Header { magic: MAGIC, generation, slots: slots as u64, actors: actors as u64 }) };
        Ok(pool)
    }

    /// An actor's side: the pool a learner announced.
    pub fn open(pid: u32, fd: u32, slots: usize, actors: usize, generation: u64) -> Result<Self> {
        let path = format!("/proc/{pid}/fd/{fd}");
        let file = File::options().read(true).write(true).open(&path).with_context(|| format!("cannot open the learner's replay slots at {path}"))?;
        let (_, len) = layout(actors, slots);
        let got = file.metadata()?.len();
        if got != len as u64 {
            bail!("the learner's replay slots at {path} are {got} bytes, not {len}");
        }
        let pool = Self::map(file, slots, actors, generation)?;
        // SAFETY: the mapping holds at least a header (checked length).
        let h = unsafe { &*pool.map.as_ptr().cast::<Header>() };
        if (h.magic, h.generation, h.slots, h.actors) != (MAGIC, generation, slots as u64, actors as u64) {
            bail!("{path} is not the announced replay slots (generation {generation:016x})");
        }
        Ok(pool)
    }

    fn map(file: File, slots: usize, actors: usize, generation: u64) -> Result<Self> {
        let map = memmap2::MmapOptions::new().map_raw(&file).context("cannot map the shared replay slots")?;
        Ok(Self { map, _file: file, slots, actors, generation })
    }

    pub fn fd(&self) -> u32 {
        self._file.as_raw_fd() as u32
    }
    pub fn slots(&self) -> usize {
        self.slots
    }
    pub fn actors(&self) -> usize {
        self.actors
    }
    pub fn generation(&self) -> u64 {
        self.generation
    }

    fn grants(&self, actor: usize) -> &Grants {
        assert!(actor < self.actors, "actor {actor} has no grant ring");
        // SAFETY: within the mapping (layout), aligned (64-byte header and rings, page-aligned
        // mapping), and only touched through atomics.
        unsafe { &*self.map.as_ptr().add(std::mem::size_of::<Header>() + actor * std::mem::size_of::<Grants>()).cast::<Grants>() }
    }

    /// Slot `i`'s bytes. A slot is written only by the actor it was granted to, before that
    /// actor's note, and read by the learner after the note: the two never overlap in time.
    pub fn slot_ptr(&self, i: u32) -> *mut u8 {
        assert!((i as usize) < self.slots, "slot {i} out of {}", self.slots);
        let (data, _) = layout(self.actors, self.slots);
        // SAFETY: in bounds (checked above).
        unsafe { self.map.as_mut_ptr().add(data + i as usize * SLOT_BYTES) }
    }

    /// Grants the learner may still give `actor`. Saturating: `taken` is written by another
    /// process, and a corrupt value must not bring the learner down.
    pub fn room(&self, actor: usize) -> usize {
        let g = self.grants(actor);
        let out = g.given.load(Ordering::Relaxed).saturating_sub(g.taken.load(Ordering::Acquire));
        RING.saturating_sub(out.min(RING as u64) as usize)
    }

    /// The learner grants `slot` to `actor`; the caller checked [`Self::room`].
    pub fn give(&self, actor: usize, slot: u32) {
        let g = self.grants(actor);
        let given = g.given.load(Ordering::Relaxed);
        g.ring[given as usize % RING].store(slot, Ordering::Relaxed);
        g.given.store(given + 1, Ordering::Release);
    }

    /// The actor takes its next grant, if one is there.
    pub fn take(&self, actor: usize) -> Option<u32> {
        let g = self.grants(actor);
        let taken = g.taken.load(Ordering::Relaxed);
        if taken == g.given.load(Ordering::Acquire) {
            return None;
        }
        let slot = g.ring[taken as usize % RING].load(Ordering::Relaxed);
        g.taken.store(taken + 1, Ordering::Release);
        Some(slot)
    }
}

type ArenaPort = iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, ArenaInfo, ()>;

impl Services {
    /// Configured as the weights service (history 1, newest only); one builder for both would
    /// need iceoryx2's fixed-size and slice payload paths, which are separate impls.
    fn arena_service(&self) -> Result<ArenaPort> {
        self.node
            .service_builder(&self.service_name("arena")?)
            .publish_subscribe::<ArenaInfo>()
            .max_publishers(2)
            .max_subscribers(self.max_ports())
            .max_nodes(self.max_nodes())
            .history_size(1)
            .subscriber_max_buffer_size(1)
            .enable_safe_overflow(true)
            .open_or_create()
            .ice("cannot open the arena service")
    }

    pub fn arena_publisher(&self) -> Result<ArenaPublisher> {
        let service = self.arena_service()?;
        let publisher = service.publisher_builder().create().ice("cannot create the arena publisher")?;
        Ok(ArenaPublisher { _service: service, publisher })
    }

    pub fn arena_subscriber(&self) -> Result<ArenaSubscriber> {
        let service = self.arena_service()?;
        let subscriber = service.subscriber_builder().buffer_size(1).history_request(1).create().ice("cannot create the arena subscriber")?;
        Ok(ArenaSubscriber { _service: service, subscriber })
    }
}

pub struct ArenaPublisher {
    _service: ArenaPort,
    publisher: Publisher<Ipc, ArenaInfo, ()>,
}

impl ArenaPublisher {
    pub fn publish(&self, info: ArenaInfo) -> Result<()> {
        self.publisher.send_copy(info).ice("cannot announce the replay slots")?;
        Ok(())
    }
    /// Deliver the announcement to late joiners.
    pub fn update_connections(&self) {
        let _ = self.publisher.update_connections();
    }
}

pub struct ArenaSubscriber {
    _service: ArenaPort,
    subscriber: Subscriber<Ipc, ArenaInfo, ()>,
}

impl ArenaSubscriber {
    /// The newest announcement since the last call, if any; never blocks.
    pub fn poll(&self) -> Result<Option<ArenaInfo>> {
        let mut newest = None;
        while let Some(s) = self.subscriber.receive().ice("cannot receive the arena announcement")? {
            newest = Some(*s.payload());
        }
        Ok(newest)
    }
}

/// An actor's view of the learner's two pools, short- and long-term tuples.
pub struct ActorSlots {
    pub info: ArenaInfo,
    pub short: SlotPool,
    pub long: SlotPool,
}

impl ActorSlots {
    pub fn open(info: ArenaInfo) -> Result<Self> {
        let (a, g) = (info.actors as usize, info.generation);
        Ok(Self {
            short: SlotPool::open(info.pid, info.short_fd, info.short_slots as usize, a, g)?,
            long: SlotPool::open(info.pid, info.long_fd, info.long_slots as usize, a, g)?,
            info,
        })
    }
}
