use common::episode_file::{self, EpisodeData};
use common::tuple::{flags, LabelPatch, LongTuple, ShortTuple, StepKey, JUMP_ACTION, NO_ACTION};
use rand::{rngs::StdRng, SeedableRng};

use super::*;
use common::service::{SlotPool, RING};
use common::tuple::SlotNote;

/// A step whose content says where it came from: reward = step, intrinsic = episode, and the
/// first pixels repeat both, so a sampled step can be traced back.
fn step(actor: u32, episode: u64, step: u32, len: u32) -> ShortTuple {
    let mut t: ShortTuple = bytemuck::Zeroable::zeroed();
    t.key = StepKey { episode, actor, step };
    t.obs.iter_mut().enumerate().for_each(|(i, p)| *p = (i as u32 ^ step ^ episode as u32) as u8);
    t.obs[..2].copy_from_slice(&[episode as u8, step as u8]);
    t.affordance.fill(step as u8);
    t.action = if step == 0 { NO_ACTION } else { step % 12 };
    t.flags = if step == 0 { flags::IS_FIRST } else { 0 } | if step + 1 == len { flags::IS_LAST } else { 0 };
    (t.reward, t.intrinsic, t.score, t.delta, t.g) = (step as f32, episode as f32, 0.5, 1.0, step as f32);
    t
}

fn long(actor: u32, episode: u64, step: u32) -> LongTuple {
    let mut l: LongTuple = bytemuck::Zeroable::zeroed();
    l.key = StepKey { episode, actor, step };
    l.obs.fill(200u8.wrapping_add(step as u8));
    l.affordance.fill(100);
    l.action = JUMP_ACTION;
    (l.reward, l.intrinsic, l.score, l.delta, l.g) = (step as f32 + 0.25, 0.125, 0.75, 1000.0, 0.0);
    l
}

/// Inserts `steps` of an episode of `len` steps (the last one finishes it).
fn fill(r: &mut Replay, actor: u32, episode: u64, len: u32, steps: std::ops::Range<u32>) {
    for s in steps {
        r.insert_short(&step(actor, episode, s, len)).unwrap();
    }
}

fn patch(actor: u32, episode: u64, step: u32, delta: f32, g: f32, flags: u32) -> LabelPatch {
    LabelPatch { key: StepKey { episode, actor, step }, delta, g, flags, _pad: 0 }
}

#[test]
fn starts_are_length_weighted_and_uniform() {
    let mut r = Replay::new(1000);
    fill(&mut r, 0, 1, 10, 0..10);
    fill(&mut r, 1, 2, 90, 0..90);
    // In progress episodes are sampled too.
    fill(&mut r, 2, 3, 1000, 0..50);
    let mut rng = StdRng::seed_from_u64(0);
    let n = 15_000;
    let mut per_episode = [0usize; 4];
    let mut per_start = vec![0usize; 90];
    let mut batch = Batch::default();
    for _ in 0..n {
        assert!(r.sample_into(&mut rng, 1, 1, &mut batch));
        let (ep, s) = (batch.intrinsic[0] as usize, batch.reward[0] as usize);
        per_episode[ep] += 1;
        let len = [0, 10, 90, 50][ep];
        assert!(s <= len - 2, "start {s} of an episode of {len} steps");
        if ep == 2 {
            per_start[s] += 1;
        }
    }
    for (ep, len) in [(1, 10.0), (2, 90.0), (3, 50.0)] {
        let p = per_episode[ep] as f64 / n as f64;
        assert!((p - len / 150.0).abs() < 0.02, "episode {ep}: {p}");
    }
    // Uniform over [0, 88]: about 100 each.
    let (lo, hi) = (per_start[..89].iter().min().unwrap(), per_start[..89].iter().max().unwrap());
    assert!(*lo > 50 && *hi < 170, "starts range {lo}..{hi}");
    assert_eq!(per_start[89], 0);
}

#[test]
fn chunks_continue_into_other_episodes_with_is_first_at_seams() {
    let mut r = Replay::new(1000);
    for e in 0..4u64 {
        let mut ep = EpisodeData::default();
        for s in 0..3 {
            let mut t = step(0, e, s, 3);
            // The seam must be marked by the sampler, not by the stored flag.
            t.flags &= !flags::IS_FIRST;
            ep.steps.push(t);
        }
        r.import_episode(&ep).unwrap();
    }
    let mut rng = StdRng::seed_from_u64(1);
    let b = r.sample(&mut rng, 8, 10).unwrap();
    assert_eq!((b.batch, b.seq_len, b.obs.len()), (8, 10, 80 * 64 * 64 * 3));
    for row in 0..8 {
        for t in 0..10 {
            let i = row * 10 + t;
            let s = b.reward[i];
            let seam = t > 0 && s == 0.0;
            assert_eq!(b.is_first[i], if t == 0 || seam { 1.0 } else { 0.0 }, "row {row} t {t}");
            if t > 0 && !seam {
                assert_eq!((s, b.intrinsic[i]), (b.reward[i - 1] + 1.0, b.intrinsic[i - 1]), "consecutive within an episode");
            }
            assert_eq!(b.obs[i * 64 * 64 * 3 + 1], s as u8, "pixels travel with their step");
            assert_eq!(b.is_last[i], if s == 2.0 { 1.0 } else { 0.0 });
        }
    }
}

#[test]
fn long_pairs_ride_along_at_their_step() {
    let mut r = Replay::new(1000);
    for s in 0..8 {
        r.insert_short(&step(0, 7, s, 8)).unwrap();
        if s == 2 || s == 5 {
            r.insert_long(&long(0, 7, s)).unwrap();
        }
    }
    let mut rng = StdRng::seed_from_u64(2);
    let b = r.sample(&mut rng, 16, 8).unwrap();
    let zoomed: Vec<i64> = (0..16 * 8).filter(|&i| b.is_zoomed[i] == 1.0).flat_map(|i| [i as i64 / 8, i as i64 % 8]).collect();
    assert!(!zoomed.is_empty());
    assert_eq!(b.long.index, zoomed, "one long tuple per zoomed (b, t), in (b, t) order");
    assert_eq!(b.long.obs.len(), zoomed.len() / 2 * 64 * 64 * 3);
    for (n, i) in flat(&b).into_iter().enumerate() {
        let s = b.reward[i] as u32;
        assert!(s == 2 || s == 5, "zoomed at step {s}");
        assert_eq!(b.long.obs[n * 64 * 64 * 3], 200 + s as u8);
        assert_eq!(b.long.reward[n], s as f32 + 0.25);
        assert_eq!((b.long.delta[n], b.long.g[n], b.is_calculated[i], b.long.is_calculated[n]), (1000.0, 0.0, 0.0, 0.0));
    }
    let ep = r.export_episode(EpisodeId { actor: 0, episode: 7 }).unwrap();
    assert_eq!(ep.steps.iter().filter(|t| t.flags & flags::IS_ZOOMED != 0).count(), 2, "IS_ZOOMED set on the steps");
}

#[test]
fn patches_land_in_place_and_later_samples_see_them() {
    let mut r = Replay::new(1000);
    fill(&mut r, 1, 9, 4, 0..2);
    r.insert_long(&long(1, 9, 1)).unwrap();
    fill(&mut r, 1, 9, 4, 2..4);
    r.insert_long(&long(1, 9, 3)).unwrap();
    r.apply_patch(&patch(1, 9, 1, 2.0, 0.5, flags::IS_CALCULATED)).unwrap();
    r.apply_patch(&patch(1, 9, 3, 1000.0, 0.0, flags::UNRESOLVED)).unwrap();
    let b = r.sample(&mut StdRng::seed_from_u64(3), 32, 4).unwrap();
    let mut seen = [false; 2];
    for (n, i) in flat(&b).into_iter().enumerate() {
        match b.reward[i] as u32 {
            1 => {
                assert_eq!((b.long.delta[n], b.long.g[n], b.is_calculated[i], b.long.is_calculated[n]), (2.0, 0.5, 1.0, 1.0));
                seen[0] = true;
            }
            3 => {
                assert_eq!(b.is_calculated[i], 0.0, "an unresolved pair stays masked");
                assert_ne!(b.long.flags[n] & flags::UNRESOLVED, 0);
                seen[1] = true;
            }
            s => panic!("long tuple at step {s}"),
        }
    }
    assert_eq!(seen, [true, true]);
    let ep = r.export_episode(EpisodeId { actor: 1, episode: 9 }).unwrap();
    assert_eq!((ep.long[0].delta, ep.long[0].g), (2.0, 0.5));
    assert_ne!(ep.long[0].flags & flags::IS_CALCULATED, 0);
}

/// b·T + t of each long tuple of the batch.
fn flat(b: &Batch) -> Vec<usize> {
    b.long.index.chunks(2).map(|p| p[0] as usize * b.seq_len + p[1] as usize).collect()
}

#[test]
fn capacity_evicts_whole_oldest_finished_episodes() {
    let mut r = Replay::new(10);
    fill(&mut r, 0, 1, 4, 0..4);
    fill(&mut r, 0, 2, 4, 0..4);
    fill(&mut r, 0, 3, 6, 0..2);
    assert_eq!((r.num_steps(), r.num_episodes()), (10, 3));
    r.insert_short(&step(0, 3, 2, 6)).unwrap();
    assert_eq!((r.num_steps(), r.num_episodes()), (7, 2), "episode 1 went whole");
    assert!(r.export_episode(EpisodeId { actor: 0, episode: 1 }).is_none());
    assert_eq!(r.episode_ids().map(|e| e.episode).collect::<Vec<_>>(), vec![2, 3]);
    fill(&mut r, 0, 3, 6, 3..6);
    assert_eq!(r.num_steps(), 10);
    // Only in-progress episodes left after this one evicts episode 2: the capacity bends.
    fill(&mut r, 0, 4, 20, 0..12);
    assert_eq!(r.episode_ids().map(|e| e.episode).collect::<Vec<_>>(), vec![4]);
    assert_eq!(r.num_steps(), 12);
    let ids: Vec<u64> = r.take_finished().into_iter().map(|e| e.episode).collect();
    assert_eq!(ids, vec![1, 2, 3]);
    assert!(r.take_finished().is_empty());
}

/// A replay with finished and in-progress episodes, long tuples and patches.
fn populated() -> Replay {
    let mut r = Replay::new(1000);
    for (actor, episode, len, upto) in [(0, 11, 6, 6), (1, 12, 9, 9), (2, 13, 30, 5)] {
        for s in 0..upto {
            r.insert_short(&step(actor, episode, s, len)).unwrap();
            if s % 3 == 1 {
                r.insert_long(&long(actor, episode, s)).unwrap();
            }
        }
        r.apply_patch(&patch(actor, episode, 1, 3.0, 0.25, flags::IS_CALCULATED)).unwrap();
    }
    r
}

#[test]
fn import_of_export_is_the_same_episode() {
    let r = populated();
    assert_eq!(r.in_progress().collect::<Vec<_>>(), vec![EpisodeId { actor: 2, episode: 13 }]);
    let mut fresh = Replay::new(1000);
    for id in r.episode_ids() {
        let ep = r.export_episode(id).unwrap();
        assert_eq!(fresh.import_episode(&ep).unwrap(), id);
        assert!(fresh.export_episode(id).unwrap().bytes_eq(&ep));
    }
    assert_eq!(fresh.digest(), r.digest());
    assert_eq!((fresh.num_steps(), fresh.num_episodes()), (20, 3));
    assert!(fresh.take_finished().is_empty(), "imported episodes are already on disk");
    assert_eq!(fresh.in_progress().count(), 0, "imported episodes take no further steps");
}

#[test]
fn digest_survives_a_trip_through_mcap_files() {
    let mut r = populated();
    let dir = tempfile::tempdir().unwrap();
    for id in r.episode_ids() {
        let ep = r.export_episode(id).unwrap();
        let name = episode_file::episode_file_name(id.actor, id.episode, ep.steps.len());
        episode_file::write_episode(&dir.path().join(name), &ep).unwrap();
    }
    let mut fresh = Replay::new(1000);
    for path in episode_file::list_episodes(dir.path()).unwrap() {
        fresh.import_episode(&episode_file::read_episode(&path).unwrap()).unwrap();
    }
    assert_eq!(fresh.digest(), r.digest());
    assert_ne!(fresh.digest(), 0);
    r.apply_patch(&patch(0, 11, 4, 1.0, 1.0, flags::IS_CALCULATED)).unwrap();
    assert_ne!(fresh.digest(), r.digest(), "the digest sees a patch");
}

#[test]
fn bad_inputs_are_errors_and_change_nothing() {
    let mut r = Replay::new(1000);
    fill(&mut r, 0, 5, 4, 0..2);
    r.insert_long(&long(0, 5, 1)).unwrap();
    let before = r.digest();
    let key = |step| StepKey { episode: 5, actor: 0, step };
    assert_eq!(r.insert_short(&step(0, 6, 1, 4)), Err(ReplayError::UnknownEpisode(StepKey { episode: 6, actor: 0, step: 1 })));
    assert_eq!(r.insert_short(&step(0, 5, 1, 4)), Err(ReplayError::OutOfOrder { key: key(1), expected: 2 }));
    assert_eq!(r.insert_short(&step(0, 5, 3, 4)), Err(ReplayError::OutOfOrder { key: key(3), expected: 2 }));
    assert_eq!(r.insert_short(&step(0, 5, 0, 4)), Err(ReplayError::DuplicateEpisode(EpisodeId { actor: 0, episode: 5 })));
    assert_eq!(r.insert_long(&long(0, 5, 2)), Err(ReplayError::UnknownStep(key(2))));
    assert_eq!(r.insert_long(&long(0, 5, 1)), Err(ReplayError::DuplicateLong(key(1))));
    assert_eq!(r.insert_long(&long(3, 5, 1)).unwrap_err().to_string(), "a3/e0000000000000005 step 1: unknown episode");
    assert_eq!(r.apply_patch(&patch(0, 5, 0, 1.0, 0.0, flags::IS_CALCULATED)), Err(ReplayError::NoLongTuple(key(0))));
    assert_eq!(r.apply_patch(&patch(0, 5, 1, 1.0, 0.0, 0)), Err(ReplayError::BadPatchFlags(key(1), 0)));
    assert_eq!(r.digest(), before);
    r.apply_patch(&patch(0, 5, 1, 1.0, 0.0, flags::IS_CALCULATED)).unwrap();
    assert_eq!(r.apply_patch(&patch(0, 5, 1, 1.0, 0.0, flags::IS_CALCULATED)), Err(ReplayError::AlreadyPatched(key(1))));
    fill(&mut r, 0, 5, 4, 2..4);
    assert_eq!(r.insert_short(&step(0, 5, 4, 4)), Err(ReplayError::EpisodeFinished(key(4))));
    assert!(matches!(r.import_episode(&EpisodeData::default()), Err(ReplayError::InvalidEpisode(_))));
    assert_eq!(r.num_steps(), 4);
}

#[test]
fn sampling_needs_an_episode_of_two_steps_and_reuses_buffers() {
    let mut r = Replay::new(100);
    let mut rng = StdRng::seed_from_u64(4);
    assert!(r.sample(&mut rng, 2, 4).is_none());
    r.insert_short(&step(0, 1, 0, 5)).unwrap();
    assert!(r.sample(&mut rng, 2, 4).is_none(), "a one-step episode has no transition");
    r.insert_short(&step(0, 1, 1, 5)).unwrap();
    let mut b = r.sample(&mut rng, 2, 4).unwrap();
    assert_eq!(b.action, [-1, 1].repeat(4), "the only episode, again and again; NO_ACTION is -1");
    let ptr = b.obs.as_ptr();
    assert!(r.sample_into(&mut rng, 2, 4, &mut b));
    assert_eq!(b.obs.as_ptr(), ptr, "the second batch reuses the first one's buffer");
}

#[test]
fn reward_share_puts_a_rewarded_step_in_that_share_of_chunks() {
    // Three 200-step episodes; only the last step of one has a task reward (a success).
    let mut r = Replay::new(1000);
    for (actor, episode) in [(0, 1), (1, 2), (2, 3)] {
        for s in 0..200 {
            let mut t = step(actor, episode, s, 200);
            t.reward = if episode == 2 && s == 199 { 1.0 } else { 0.0 };
            r.insert_short(&t).unwrap();
        }
    }
    let (seq, n) = (16, 4000);
    let holds = |b: &Batch, row: usize| b.reward[row * seq..][..seq].iter().any(|&x| x > 0.0);
    let mut rng = StdRng::seed_from_u64(1);
    let mut batch = Batch::default();
    // Uniform chunks hold it in about 16 / 600 of rows.
    let uniform = (0..n).filter(|_| r.sample_rewarded_into(&mut rng, 1, seq, 0.0, &mut batch) && holds(&batch, 0)).count();
    assert!((uniform as f64 / n as f64) < 0.05, "uniform: {uniform} of {n}");
    let mut places = [0usize; 16];
    let mut with = 0;
    for _ in 0..n {
        assert!(r.sample_rewarded_into(&mut rng, 1, seq, 0.25, &mut batch));
        if let Some(k) = batch.reward[..seq].iter().position(|&x| x > 0.0) {
            with += 1;
            places[k] += 1;
            // Its own episode's steps lead up to it: it is never a chunk's first step.
            assert!(k >= 1 && batch.is_first[k] == 0.0, "the rewarded step has context");
        }
    }
    let share = with as f64 / n as f64;
    assert!((0.23..0.31).contains(&share), "share 0.25 (plus the uniform rows that hit it): {share}");
    // Spread over places 1..15 in the chunk, not always the last.
    assert!(places[1..].iter().all(|&c| c > 20), "places {places:?}");
}

/// The actor's side of a shared slot, in this process: take the next grant of `actor`, write
/// `t`'s pixels there and return the note the actor would send.
fn write_in_slot(actor_view: &SlotPool, actor: u32, t: &ShortTuple) -> SlotNote {
    let slot = actor_view.take(actor as usize).expect("a grant");
    // SAFETY: granted to this actor alone; SLOT_BYTES long.
    let dst = unsafe { std::slice::from_raw_parts_mut(actor_view.slot_ptr(slot), common::service::SLOT_BYTES) };
    dst[..t.obs.len()].copy_from_slice(&t.obs);
    dst[t.obs.len()..].copy_from_slice(&t.affordance);
    SlotNote::of(t, actor_view.generation(), slot, common::tuple::checksum(dst))
}

fn shared(capacity: usize, slots: usize, actors: usize) -> (Replay, SlotPool, SlotPool) {
    let mut r = Replay::with_shared_slots(capacity, slots, actors, 0xfeed).unwrap();
    let info = r.arena_info().unwrap();
    assert_eq!(info.pid, std::process::id());
    // The actors' mappings, opened as an actor opens them: through /proc.
    let open = |fd, n| SlotPool::open(info.pid, fd, n as usize, actors, info.generation).unwrap();
    let (s, l) = (open(info.short_fd, info.short_slots), open(info.long_fd, info.long_slots));
    assert!(r.grant() > 0);
    (r, s, l)
}

#[test]
fn tuples_written_into_shared_slots_equal_tuples_sent_whole() {
    let (mut r, short, longs) = shared(1000, 2000, 2);
    let mut whole = Replay::new(1000);
    for actor in 0..2 {
        for s in 0..40 {
            let t = step(actor, 7 + actor as u64, s, 40);
            whole.insert_short(&t).unwrap();
            r.insert(Incoming::InSlot { actor, note: &write_in_slot(&short, actor, &t) }).unwrap();
            if s % 10 == 3 {
                let l = long(actor, 7 + actor as u64, s);
                whole.insert_long(&l).unwrap();
                let note = write_in_slot(&longs, actor, long_as_short(&l));
                r.insert_long_from(Incoming::InSlot { actor, note: &note }).unwrap();
            }
            r.grant();
        }
    }
    // A whole tuple (e.g. sent before the actor saw the announcement) lands in a free slot too.
    whole.insert_short(&step(0, 99, 0, 1)).unwrap();
    r.insert_short(&step(0, 99, 0, 1)).unwrap();
    assert_eq!((r.num_steps(), r.num_episodes()), (81, 3));
    assert_eq!(r.digest(), whole.digest());
}

#[test]
fn a_dead_incarnations_unannounced_slots_are_freed_and_bad_notes_refused() {
    let (mut r, short, _) = shared(1000, 2000, 1);
    // The dead incarnation took two grants and never announced them.
    let lost = [short.take(0).unwrap(), short.take(0).unwrap()];
    let t0 = step(0, 1, 0, 3);
    let note = write_in_slot(&short, 0, &t0);
    assert!(!lost.contains(&note.slot));
    r.insert(Incoming::InSlot { actor: 0, note: &note }).unwrap();
    // Both went back to the free list: the top-up refills the ring, and every slot is again
    // free, granted or stored.
    assert_eq!(r.grant(), 3);
    assert_eq!(r.short.free(), 2000 - RING - 1);

    let t1 = step(0, 1, 1, 3);
    let mut bad = write_in_slot(&short, 0, &t1);
    bad.pixels_crc ^= 1;
    let e = r.insert(Incoming::InSlot { actor: 0, note: &bad }).unwrap_err();
    assert_eq!(e, ReplayError::Slot(SlotError::Checksum { slot: bad.slot }));
    let e = r.insert(Incoming::InSlot { actor: 0, note: &SlotNote { generation: 1, ..bad } }).unwrap_err();
    assert!(matches!(e, ReplayError::Slot(SlotError::Generation { got: 1, .. })), "{e}");
    // A slot never granted to this actor (here: the one already refused and freed).
    let e = r.insert(Incoming::InSlot { actor: 0, note: &write_in_slot_at(&short, bad.slot, &t1) }).unwrap_err();
    assert_eq!(e, ReplayError::Slot(SlotError::NotGranted { actor: 0, slot: bad.slot }));
    // Refused notes stored nothing: the episode goes on with the step sent again.
    r.insert(Incoming::InSlot { actor: 0, note: &write_in_slot(&short, 0, &t1) }).unwrap();
    assert_eq!(r.num_steps(), 2);
    // A replay with its pixels in its own memory takes no notes.
    let mut heap = Replay::new(10);
    let e = heap.insert(Incoming::InSlot { actor: 0, note: &note }).unwrap_err();
    assert_eq!(e, ReplayError::Slot(SlotError::NoSharedSlots));
}

fn write_in_slot_at(pool: &SlotPool, slot: u32, t: &ShortTuple) -> SlotNote {
    // SAFETY: test only: nobody else writes this slot now.
    let dst = unsafe { std::slice::from_raw_parts_mut(pool.slot_ptr(slot), common::service::SLOT_BYTES) };
    dst[..t.obs.len()].copy_from_slice(&t.obs);
    dst[t.obs.len()..].copy_from_slice(&t.affordance);
    SlotNote::of(t, pool.generation(), slot, common::tuple::checksum(dst))
}

#[test]
fn shared_slots_are_reused_after_eviction_and_never_run_out() {
    // Room for 3 episodes of 50; 200 episodes pass through 400 slots.
    let (mut r, short, _) = shared(150, 400, 1);
    for e in 0..200u64 {
        for s in 0..50 {
            let t = step(0, e, s, 50);
            r.insert(Incoming::InSlot { actor: 0, note: &write_in_slot(&short, 0, &t) }).unwrap();
            r.grant();
        }
    }
    assert_eq!(r.num_steps(), 150);
    let mut want = Replay::new(150);
    (197..200).for_each(|e| fill(&mut want, 0, e, 50, 0..50));
    assert_eq!(r.digest(), want.digest());
}

#[test]
fn freed_shared_slots_go_back_to_their_writer_and_are_lent_when_it_stops() {
    // Two actors, room for 6 episodes of 50; the pool holds the grants and 100 more.
    let slots = 300 + 2 * RING + 100;
    let (mut r, short, _) = shared(300, slots, 2);
    let write = |r: &mut Replay, actor: u32, e: u64, s: u32| {
        let slot = short.take(actor as usize).expect("a grant");
        let last = r.short.writer(slot);
        let t = step(actor, e, s, 50);
        r.insert(Incoming::InSlot { actor, note: &write_in_slot_at(&short, slot, &t) }).unwrap();
        r.grant();
        last
    };
    // Both send: every slot an actor gets was last written by itself or by nobody, so it
    // touches only its own share of the pool's pages.
    for e in 0..40u64 {
        for s in 0..50 {
            for actor in 0..2 {
                let last = write(&mut r, actor, 2 * e + actor as u64, s);
                assert!(last.is_none() || last == Some(actor), "actor {actor} got a slot of {last:?}");
            }
        }
    }
    // Actor 1 stops: actor 0 goes on with slots actor 1 wrote once its own and the unwritten run out.
    let mut lent = 0;
    for e in 0..40u64 {
        for s in 0..50 {
            lent += (write(&mut r, 0, 1000 + e, s) == Some(1)) as usize;
        }
    }
    assert!(lent > 0, "actor 1's freed slots were never lent");
    assert_eq!(r.num_steps(), 300);
    let mut want = Replay::new(300);
    (1034..1040).for_each(|e| fill(&mut want, 0, e, 50, 0..50));
    assert_eq!(r.digest(), want.digest());
}
