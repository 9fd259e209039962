//! Latency of one policy step (batch 1, one thread) in tract, and what the step costs the
//! system allocator.
//!
//! `cargo run --release -p us_infer --example bench_infer -- [--json] [--runs N]
//! [--input FILE] MODEL_DIR` loads `MODEL_DIR/policy.onnx` + `policy.json` and times
//! `PolicyNetwork::act`. `--input` is a raw little-endian file: 224*224 u8 pixels, then 4 f32
//! orientation `[w, x, y, z]`, then 6 f32 wrench (what python/train/scripts/bench_infer.py
//! writes, so every runtime sees the same input). The last stdout line is JSON: the result
//! object (what bench_infer.py reads and turns into bench/collect.py figures).
//!
//! The global allocator is the runtime's `RecyclingAllocator` over a counting `System`, so
//! the run also reports System allocations per step after warm-up (`act` recycles: expected
//! 0) and, interleaved step by step, the same step with recycling suspended.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::time::Instant;

use us_core::{Observation, IMAGE_SIZE};
use us_infer::{without_recycling, PolicyNetwork, RecyclingAllocator};

/// System, counting the allocations that reach it.
struct Counting;

static SYSTEM_ALLOCS: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        SYSTEM_ALLOCS.fetch_add(1, Relaxed);
        unsafe { System.alloc(l) }
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        SYSTEM_ALLOCS.fetch_add(1, Relaxed);
        unsafe { System.alloc_zeroed(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        SYSTEM_ALLOCS.fetch_add(1, Relaxed);
        unsafe { System.realloc(p, l, new) }
    }
}

// SAFETY: a static, and this program's only RecyclingAllocator.
#[global_allocator]
static GLOBAL: RecyclingAllocator<Counting> = unsafe { RecyclingAllocator::new(Counting) };

/// Median, p99 and min of sorted step times.
fn stats(t: &mut [f64]) -> (f64, f64, f64) {
    t.sort_by(f64::total_cmp);
    let q = |f: f64| t[((t.len() - 1) as f64 * f).round() as usize];
    (q(0.5), q(0.99), t[0])
}

fn usage() -> ! {
    eprintln!("usage: bench_infer [--json] [--runs N] [--input FILE] MODEL_DIR");
    std::process::exit(2)
}

fn read_input(path: &str) -> Observation {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("--input {path}: {e}"));
    let px = IMAGE_SIZE * IMAGE_SIZE;
    assert_eq!(
        b.len(),
        px + 40,
        "--input {path}: expected {} bytes (image u8, 4+6 f32)",
        px + 40
    );
    let f = |i: usize| {
        let o = px + 4 * i;
        f64::from(f32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]))
    };
    Observation {
        time_ns: 0,
        image: b[..px].to_vec(),
        orientation: std::array::from_fn(f),
        wrench: std::array::from_fn(|i| f(4 + i)),
        position: [0.0; 3],
    }
}

fn synthetic() -> Observation {
    // A speckle-like deterministic frame (xorshift), probe pointing down, 8 N along the beam.
    let mut s = 0x9e37_79b9_u32;
    let image = (0..IMAGE_SIZE * IMAGE_SIZE)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            (s >> 24) as u8
        })
        .collect();
    Observation {
        time_ns: 0,
        image,
        orientation: [0.0, 1.0, 0.0, 0.0],
        wrench: [0.0, 0.0, -8.0, 0.0, 0.0, 0.0],
        position: [0.0; 3],
    }
}

fn main() {
    let mut json = false;
    let mut runs = 1000usize;
    let mut input = None;
    let mut dir = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--json" => json = true,
            "--runs" => {
                runs = args
                    .next()
                    .and_then(|v| v.parse().ok())
                    .unwrap_or_else(|| usage())
            }
            "--input" => input = Some(args.next().unwrap_or_else(|| usage())),
            _ if a.starts_with("--") => usage(),
            _ => dir = Some(a),
        }
    }
    let dir = dir.unwrap_or_else(|| usage());
    let obs = input.as_deref().map_or_else(synthetic, read_input);
    let t0 = Instant::now();
    let mut p = PolicyNetwork::from_dir(&dir).unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(1)
    });
    let load_s = t0.elapsed().as_secs_f64();
    let mut action = p.act(&obs).expect("policy step");
    for _ in 0..runs / 10 {
        action = p.act(&obs).expect("policy step");
    }
    // Each iteration times one step as the runtime runs it (recycling) and one with
    // recycling suspended, so both see the same machine state; allocations are counted
    // around each step (the counter is a relaxed atomic add, in both).
    let mut t = Vec::with_capacity(runs);
    let mut t_plain = Vec::with_capacity(runs);
    let (mut allocs, mut allocs_plain) = (0u64, 0u64);
    for _ in 0..runs {
        let a0 = SYSTEM_ALLOCS.load(Relaxed);
        let s = Instant::now();
        action = std::hint::black_box(p.act(std::hint::black_box(&obs)).expect("policy step"));
        t.push(s.elapsed().as_secs_f64());
        let a1 = SYSTEM_ALLOCS.load(Relaxed);
        let s = Instant::now();
        let plain = without_recycling(|| p.act(std::hint::black_box(&obs)));
        std::hint::black_box(plain.expect("policy step"));
        t_plain.push(s.elapsed().as_secs_f64());
        allocs = allocs.max(a1 - a0);
        allocs_plain = allocs_plain.max(SYSTEM_ALLOCS.load(Relaxed) - a1);
    }
    let mean = t.iter().sum::<f64>() / t.len() as f64;
    let (median, p99, min) = stats(&mut t);
    let (median_plain, p99_plain, min_plain) = stats(&mut t_plain);
    let out = serde_json::json!({
        "runtime": "tract",
        "runs": runs,
        "median_s": median,
        "p99_s": p99,
        "min_s": min,
        "mean_s": mean,
        "load_s": load_s,
        "action": action.to_array(),
        "system_allocations_per_step": allocs,
        "without_recycling": {
            "median_s": median_plain,
            "p99_s": p99_plain,
            "min_s": min_plain,
            "system_allocations_per_step": allocs_plain,
        },
    });
    if !json {
        eprintln!(
            "tract policy step: median {:.1} us, p99 {:.1} us over {runs} runs (load {:.0} ms), \
             {allocs} System allocations; without recycling median {:.1} us, p99 {:.1} us, \
             {allocs_plain} allocations",
            median * 1e6,
            p99 * 1e6,
            load_s * 1e3,
            median_plain * 1e6,
            p99_plain * 1e6,
        );
    }
    println!("{out}");
}
