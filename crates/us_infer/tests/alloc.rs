//! Heap traffic of policy and quality steps under the recycling allocator.
//!
//! tract 0.23 allocates every intermediate tensor of a run (each op returns fresh outputs).
//! This binary's global allocator is `RecyclingAllocator<Counting>`, `Counting` being System
//! with a count of every call that reaches it, so the test sees exactly what a step costs
//! the system allocator: some calls with recycling suspended (which shows the counter
//! works), none after warm-up inside the step's own `recycling` scope.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};

use us_core::{Observation, IMAGE_SIZE};
use us_infer::{pool_stats, without_recycling, PolicyNetwork, QualityNetwork, RecyclingAllocator};

/// System, counting the calls that reach it.
struct Counting;

/// Calls of any kind (alloc, alloc_zeroed, realloc, dealloc).
static CALLS: AtomicUsize = AtomicUsize::new(0);
/// Allocations (alloc, alloc_zeroed, realloc).
static ALLOCS: AtomicUsize = AtomicUsize::new(0);
/// Bytes allocated from System and not yet freed (pooled blocks included).
static LIVE: AtomicUsize = AtomicUsize::new(0);
/// Allocations of at least one f32 image (224*224*4 bytes).
static IMAGE_SIZED: AtomicUsize = AtomicUsize::new(0);
const IMAGE_F32_BYTES: usize = IMAGE_SIZE * IMAGE_SIZE * 4;

fn note_alloc(size: usize) {
    CALLS.fetch_add(1, Relaxed);
    ALLOCS.fetch_add(1, Relaxed);
    LIVE.fetch_add(size, Relaxed);
    if size >= IMAGE_F32_BYTES {
        IMAGE_SIZED.fetch_add(1, Relaxed);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        note_alloc(l.size());
        unsafe { System.alloc(l) }
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        note_alloc(l.size());
        unsafe { System.alloc_zeroed(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        CALLS.fetch_add(1, Relaxed);
        LIVE.fetch_sub(l.size(), Relaxed);
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        note_alloc(new);
        LIVE.fetch_sub(l.size(), Relaxed);
        unsafe { System.realloc(p, l, new) }
    }
}

// SAFETY: a static, and this binary's only RecyclingAllocator.
#[global_allocator]
static GLOBAL: RecyclingAllocator<Counting> = unsafe { RecyclingAllocator::new(Counting) };

const WARM_UP: usize = 4;
const STEPS: usize = 16;

/// What one step cost System: calls, allocations, f32-image-sized allocations.
fn cost<R>(f: impl FnOnce() -> R) -> (R, [usize; 3]) {
    let before = [&CALLS, &ALLOCS, &IMAGE_SIZED].map(|c| c.load(Relaxed));
    let r = std::hint::black_box(f());
    let after = [&CALLS, &ALLOCS, &IMAGE_SIZED].map(|c| c.load(Relaxed));
    (r, std::array::from_fn(|k| after[k] - before[k]))
}

/// Checks one network's steps (`step(i)` runs sample `i`) against `reference`, its outputs
/// from a fresh network run without recycling.
fn check<const W: usize>(
    what: &str,
    obs: &[Observation],
    reference: &[[f64; W]],
    mut step: impl FnMut(&Observation) -> [f64; W],
) {
    let n = obs.len();
    for i in 0..WARM_UP {
        step(&obs[i % n]);
    }

    // Suspended: the same step reaches System, so the counter is live. One image-sized
    // allocation is the graph's own `image * scale - offset` output; re-allocating the input
    // tensor would add a second.
    let (out, [calls, allocs, image_sized]) = cost(|| without_recycling(|| step(&obs[0])));
    eprintln!("{what} step without recycling: {allocs} System allocations ({calls} calls)");
    assert!(allocs > 0, "{what}: the counter saw no allocation");
    assert_eq!(
        image_sized, 1,
        "{what}: the input tensors were re-allocated"
    );
    assert_eq!(
        out, reference[0],
        "{what}: output changed without recycling"
    );

    // Recycling (the step's own scope): nothing reaches System, the output is bit-for-bit
    // the fresh network's, and neither System's nor the pool's holdings move.
    let (live0, held0, s0) = (LIVE.load(Relaxed), pool_stats().held_bytes, pool_stats());
    for i in 0..STEPS {
        let (out, [calls, allocs, _]) = cost(|| step(&obs[i % n]));
        assert_eq!(
            (calls, allocs),
            (0, 0),
            "{what} step {i} after warm-up reached System"
        );
        assert_eq!(out, reference[i % n], "{what} step {i}: output changed");
    }
    // Read before printing: captured test output grows a buffer on the heap.
    let (live1, s1) = (LIVE.load(Relaxed), pool_stats());
    let (hits, misses) = (s1.hits - s0.hits, s1.misses - s0.misses);
    eprintln!(
        "{what} step after warm-up: 0 System calls; {} pool hits, {misses} misses per step, \
         pool holds {} blocks / {} bytes",
        hits / STEPS as u64,
        s1.held_blocks,
        s1.held_bytes
    );
    assert_eq!(misses, 0, "{what}: allocations in the scope reached System");
    assert!(
        hits >= (allocs * STEPS) as u64,
        "{what}: {hits} pool hits over {STEPS} steps, but a step allocates {allocs} times"
    );
    assert_eq!(live1, live0, "{what}: System heap drifted");
    assert_eq!(s1.held_bytes, held0, "{what}: pooled bytes drifted");
}

#[test]
fn steps_after_warm_up_make_no_system_allocation() {
    let obs = common::observations();
    let dir = common::data_dir();
    // Reference outputs from fresh networks that never recycle.
    let (actions, scores) = without_recycling(|| {
        let mut p = PolicyNetwork::from_dir(&dir).unwrap();
        let mut q = QualityNetwork::from_dir(&dir).unwrap();
        let a: Vec<[f64; 7]> = obs.iter().map(|o| p.act(o).unwrap().to_array()).collect();
        let s: Vec<[f64; 1]> = obs.iter().map(|o| [q.score(o).unwrap()]).collect();
        (a, s)
    });
    assert!(pool_stats().held_blocks == 0 && pool_stats().hits == 0);

    let mut p = PolicyNetwork::from_dir(&dir).unwrap();
    let mut q = QualityNetwork::from_dir(&dir).unwrap();
    check("policy", &obs, &actions, |o| p.act(o).unwrap().to_array());
    check("quality", &obs, &scores, |o| [q.score(o).unwrap()]);

    // Dropping a network gives the thread's pool back to System.
    let held = pool_stats().held_bytes;
    assert!(held > 0);
    let live = LIVE.load(Relaxed);
    drop(p);
    assert_eq!(pool_stats().held_bytes, 0);
    assert!(LIVE.load(Relaxed) <= live - held);
}
