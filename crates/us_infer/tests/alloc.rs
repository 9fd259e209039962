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

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Relaxed);
        BYTES.fetch_add(l.size(), Relaxed);
        LIVE.fetch_add(l.size(), Relaxed);
        LARGEST.fetch_max(l.size(), Relaxed);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        LIVE.fetch_sub(l.size(), Relaxed);
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Relaxed);
        BYTES.fetch_add(new, Relaxed);
        LIVE.fetch_add(new, Relaxed);
        LIVE.fetch_sub(l.size(), Relaxed);
        LARGEST.fetch_max(new, Relaxed);
        unsafe { System.realloc(p, l, new) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn step_allocations_are_steady_and_inputs_are_reused() {
    let mut p = PolicyNetwork::from_dir(common::data_dir()).unwrap();
    let obs = common::observations();
    for o in &obs {
        p.act(o).unwrap();
    }
    let mut per_step = Vec::new();
    let live0 = LIVE.load(Relaxed);
    for i in 0..8 {
        let (a0, b0) = (ALLOCS.load(Relaxed), BYTES.load(Relaxed));
        LARGEST.store(0, Relaxed);
        let a = p.act(&obs[i % obs.len()]).unwrap();
        std::hint::black_box(a);
        per_step.push((ALLOCS.load(Relaxed) - a0, BYTES.load(Relaxed) - b0, LARGEST.load(Relaxed)));
    }
    let live1 = LIVE.load(Relaxed);
    let (n, bytes, largest) = per_step[0];
    eprintln!("policy step after warm-up: {n} allocations, {bytes} bytes, largest {largest} bytes");
    assert!(per_step.iter().all(|s| s.0 == n && s.1 == bytes), "{per_step:?}");
    assert_eq!(live1, live0, "a step leaked {} bytes", live1.wrapping_sub(live0));
    // The f32 image input is 224*224*4 bytes: had it been re-allocated each step, an
    // allocation at least that large would show. (The largest intermediate of the tiny
    // network is its 56x56x8 or 28x28x8 f32 feature map, well below it.)
    assert!(largest < IMAGE_SIZE * IMAGE_SIZE * 4, "largest allocation {largest} bytes");
}
