//! Heap traffic of one policy step after warm-up, counted by a global allocator.
//!
//! tract 0.23 allocates every intermediate tensor of a run (each op returns fresh outputs),
//! so a step is not allocation-free; what this test pins is that the inputs are reused
//! (no input-sized allocation), the count is the same every step, and nothing leaks.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};

use us_core::IMAGE_SIZE;
use us_infer::PolicyNetwork;

struct Counting;

static ALLOCS: AtomicUsize = AtomicUsize::new(0);
static BYTES: AtomicUsize = AtomicUsize::new(0);
static LIVE: AtomicUsize = AtomicUsize::new(0);
static LARGEST: AtomicUsize = AtomicUsize::new(0);
/// Allocations of at least one f32 image (224*224*4 bytes).
static IMAGE_SIZED: AtomicUsize = AtomicUsize::new(0);
const IMAGE_F32_BYTES: usize = IMAGE_SIZE * IMAGE_SIZE * 4;

fn note(size: usize) {
    ALLOCS.fetch_add(1, Relaxed);
    BYTES.fetch_add(size, Relaxed);
    LIVE.fetch_add(size, Relaxed);
    LARGEST.fetch_max(size, Relaxed);
    if size >= IMAGE_F32_BYTES {
        IMAGE_SIZED.fetch_add(1, Relaxed);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        note(l.size());
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        LIVE.fetch_sub(l.size(), Relaxed);
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        note(new);
        LIVE.fetch_sub(l.size(), Relaxed);
        unsafe { System.realloc(p, l, new) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn step_allocations_are_steady_and_inputs_are_reused() {
    let mut p = PolicyNetwork::from_dir(common::data_dir()).unwrap();
    let obs = common::observations();
    for i in 0..16 {
        p.act(&obs[i % obs.len()]).unwrap();
    }
    let mut per_step = Vec::with_capacity(16);
    let live0 = LIVE.load(Relaxed);
    for i in 0..16 {
        let (a0, b0, i0) = (
            ALLOCS.load(Relaxed),
            BYTES.load(Relaxed),
            IMAGE_SIZED.load(Relaxed),
        );
        LARGEST.store(0, Relaxed);
        let a = p.act(&obs[i % obs.len()]).unwrap();
        std::hint::black_box(a);
        per_step.push((
            ALLOCS.load(Relaxed) - a0,
            BYTES.load(Relaxed) - b0,
            LARGEST.load(Relaxed),
            IMAGE_SIZED.load(Relaxed) - i0,
        ));
    }
    let live1 = LIVE.load(Relaxed);
    let (n, bytes, largest, image_sized) = per_step[0];
    eprintln!(
        "policy step after warm-up: {n} allocations, {bytes} bytes, largest {largest} bytes, \
         {image_sized} of f32-image size; live heap drift over 16 steps {} bytes",
        live1 as isize - live0 as isize
    );
    assert!(
        per_step.iter().all(|s| s.0 == n && s.1 == bytes),
        "{per_step:?}"
    );
    assert_eq!(
        live1,
        live0,
        "16 steps leaked {} bytes",
        live1.wrapping_sub(live0)
    );
    // Exactly one image-sized allocation: the graph's own `image * scale - offset` output
    // (tract allocates every op output). Re-allocating the input tensor would add a second.
    assert!(per_step.iter().all(|s| s.3 == 1), "{per_step:?}");
}
