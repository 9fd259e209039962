//! A recycling global allocator, so that a policy step makes no call into the system
//! allocator after warm-up.
//!
//! tract allocates every operator's output tensor on each run and has no API for
//! caller-provided buffers, so a step makes the same allocations, of the same layouts, every
//! time. [`RecyclingAllocator`] wraps the real allocator (the *inner* one) and is a plain
//! pass-through except on a thread inside a [`recycling`] scope: there a freed block is kept
//! in a per-thread free list keyed by its exact `(size, align)`, and an allocation of that
//! layout is served from the list in O(1) (a bounded probe of a fixed table) without calling
//! the inner allocator. After a few
//! steps the lists hold what a step needs at its peak, and the step stops reaching `malloc`
//! (the deterministic-pool idea rclcpp gets from TLSF, without a second heap).
//!
//! The binary must install it: `#[global_allocator] static GLOBAL: RecyclingAllocator =
//! unsafe { RecyclingAllocator::new(System) };`. Without that, [`recycling`] only flips a
//! thread-local flag nobody reads: a harmless no-op wrapper.
//!
//! # Why it is sound
//!
//! Every request of layout `L` is served by a block of the inner allocator's layout
//! `inner_layout(L)`: `L` itself, except that a size below a pointer's is rounded up to one,
//! on every path, in a scope or not (so the free list can be intrusive for the small tensors
//! tract also allocates each step). That mapping is a pure function of `L`, so every free of
//! `L` is an inner free of `inner_layout(L)`. A pooled block is such an inner block, kept
//! under exactly its inner layout; serving it again for a request of the same inner layout
//! hands the caller what `inner.alloc` could have returned. Whoever frees it later, in a
//! scope or not, on this thread or another, gives it either to some thread's pool (again a
//! live inner block under its own layout) or to `inner.dealloc(ptr, inner_layout(L))`, which
//! is what the inner allocator expects for it. A block is on at most one list at a time: it
//! is pushed only when its owner frees it and popped before it is handed out again. The
//! lists live in a `const`-initialised `thread_local!` of `Cell`s with no destructor, so
//! touching them never allocates, never registers a TLS destructor, and is valid for the
//! whole life of the thread. The price: blocks a thread holds when it ends are leaked (at
//! most [`POOL_MAX_BYTES`]) unless it calls [`release_pool`] first.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::ptr;

/// Distinct layouts one thread's pool can hold (power of two: the hash takes the top bits).
pub const POOL_CLASSES: usize = 64;
/// Most bytes one thread's pool holds; a free beyond it goes to the inner allocator.
pub const POOL_MAX_BYTES: usize = 64 << 20;

const CLASS_BITS: u32 = POOL_CLASSES.trailing_zeros();
/// The smallest block: it has to hold the intrusive next pointer.
const MIN_BLOCK: usize = size_of::<*mut u8>();

/// The layout a request of `l` takes from the inner allocator: `l`, with a size below a
/// pointer's rounded up to one (where that is a valid layout), so any block can hold the
/// free list's link. Costs nothing with malloc, whose smallest chunk is larger anyway.
fn inner_layout(l: Layout) -> Layout {
    if l.size() >= MIN_BLOCK {
        l
    } else {
        Layout::from_size_align(MIN_BLOCK, l.align()).unwrap_or(l)
    }
}

/// Frees one block through the inner allocator of the `RecyclingAllocator<A>` at `owner`.
type FreeFn = unsafe fn(*const (), *mut u8, Layout);

/// One size class: a layout and the intrusive singly linked list of its free blocks.
struct Class {
    /// Block size; 0 marks a slot never assigned since the last release (pooled sizes are
    /// at least `MIN_BLOCK`), which ends a probe chain.
    size: Cell<usize>,
    align: Cell<usize>,
    /// First free block; each block's first word is the next one (null ends the list).
    head: Cell<*mut u8>,
}

impl Class {
    const fn new() -> Class {
        Class {
            size: Cell::new(0),
            align: Cell::new(0),
            head: Cell::new(ptr::null_mut()),
        }
    }

    fn is(&self, l: Layout) -> bool {
        self.size.get() == l.size() && self.align.get() == l.align()
    }
}

/// One thread's free lists, scope depth and counters.
struct Pool {
    /// Open addressing with linear probing. An assigned slot never becomes unassigned until a
    /// release (so chains stay contiguous without tombstones); one whose list is empty may be
    /// re-keyed, and a layout is on at most one slot, so lookups stay exact.
    classes: [Class; POOL_CLASSES],
    held_bytes: Cell<usize>,
    held_blocks: Cell<usize>,
    hits: Cell<u64>,
    misses: Cell<u64>,
    /// Open `recycling` scopes.
    depth: Cell<u32>,
    /// Open `without_recycling` scopes (they win over `depth`).
    suspended: Cell<u32>,
    /// The allocator whose inner blocks the lists hold, and how to free through it.
    owner: Cell<*const ()>,
    free: Cell<Option<FreeFn>>,
}

impl Pool {
    const fn new() -> Pool {
        Pool {
            classes: [const { Class::new() }; POOL_CLASSES],
            held_bytes: Cell::new(0),
            held_blocks: Cell::new(0),
            hits: Cell::new(0),
            misses: Cell::new(0),
            depth: Cell::new(0),
            suspended: Cell::new(0),
            owner: Cell::new(ptr::null()),
            free: Cell::new(None),
        }
    }

    fn active(&self) -> bool {
        self.depth.get() > 0 && self.suspended.get() == 0
    }

    /// Whether blocks of `owner` may go on (or come off) these lists: a second allocator
    /// instance passes through rather than mixing its blocks with the first one's.
    fn serves(&self, owner: *const ()) -> bool {
        let o = self.owner.get();
        o.is_null() || o == owner
    }

    /// Where `l`'s probe chain starts (Fibonacci hashing of the layout).
    fn start(l: Layout) -> usize {
        let h = (l.size() ^ l.align().rotate_left(usize::BITS / 2))
            .wrapping_mul(0x9e37_79b9_7f4a_7c15_u64 as usize);
        h >> (usize::BITS - CLASS_BITS)
    }

    /// A free block of exactly `l`, or null.
    fn pop(&self, l: Layout) -> *mut u8 {
        if l.size() < MIN_BLOCK {
            return ptr::null_mut();
        }
        let s = Self::start(l);
        for i in 0..POOL_CLASSES {
            let c = &self.classes[(s + i) % POOL_CLASSES];
            if c.size.get() == 0 {
                break;
            }
            if c.is(l) {
                let b = c.head.get();
                if !b.is_null() {
                    // SAFETY: `b` is a free block of at least MIN_BLOCK bytes that `push`
                    // wrote the next pointer into; nobody else can reach it.
                    c.head.set(unsafe { b.cast::<*mut u8>().read_unaligned() });
                    self.held_bytes.set(self.held_bytes.get() - l.size());
                    self.held_blocks.set(self.held_blocks.get() - 1);
                }
                return b;
            }
        }
        ptr::null_mut()
    }

    /// Keeps `b` (a freed block of layout `l`); false if it must go to the inner allocator
    /// instead (too small, over the byte bound, or no slot for a new layout).
    ///
    /// # Safety
    /// `b` is a live block of `l` that the caller gives up.
    unsafe fn push(&self, b: *mut u8, l: Layout) -> bool {
        if l.size() < MIN_BLOCK || self.held_bytes.get() + l.size() > POOL_MAX_BYTES {
            return false;
        }
        let s = Self::start(l);
        let (mut same, mut unassigned, mut reusable) = (None, None, None);
        for i in 0..POOL_CLASSES {
            let c = &self.classes[(s + i) % POOL_CLASSES];
            if c.size.get() == 0 {
                unassigned = Some(c);
                break;
            }
            if c.is(l) {
                same = Some(c);
                break;
            }
            if reusable.is_none() && c.head.get().is_null() {
                reusable = Some(c);
            }
        }
        // A new layout prefers the chain's end, so an empty but hot class is only re-keyed
        // when the table is full.
        let Some(c) = same.or(unassigned).or(reusable) else {
            return false;
        };
        c.size.set(l.size());
        c.align.set(l.align());
        // SAFETY: the caller gave up `b`, which holds at least MIN_BLOCK bytes; unaligned
        // because `l.align()` may be below a pointer's.
        unsafe { b.cast::<*mut u8>().write_unaligned(c.head.get()) };
        c.head.set(b);
        self.held_bytes.set(self.held_bytes.get() + l.size());
        self.held_blocks.set(self.held_blocks.get() + 1);
        true
    }

    /// Empties every list into `f` and forgets every layout.
    fn drain(&self, mut f: impl FnMut(*mut u8, Layout)) {
        for c in &self.classes {
            let mut b = c.head.replace(ptr::null_mut());
            if !b.is_null() {
                // SAFETY: the slot was keyed with a valid layout when `b` was pushed.
                let l = unsafe { Layout::from_size_align_unchecked(c.size.get(), c.align.get()) };
                while !b.is_null() {
                    // SAFETY: as in `pop`: each listed block holds the next one's address.
                    let next = unsafe { b.cast::<*mut u8>().read_unaligned() };
                    f(b, l);
                    b = next;
                }
            }
            c.size.set(0);
            c.align.set(0);
        }
        self.held_bytes.set(0);
        self.held_blocks.set(0);
    }
}

thread_local! {
    // `const` and free of `Drop`: no lazy initialisation (which could allocate) and no
    // destructor registration, both forbidden inside a global allocator.
    static POOL: Pool = const { Pool::new() };
}

/// Runs `f` on this thread's pool, or returns `None` if it cannot be reached.
fn with_pool<R>(f: impl FnOnce(&Pool) -> R) -> Option<R> {
    POOL.try_with(f).ok()
}

/// A `GlobalAlloc` that recycles freed blocks by exact layout inside [`recycling`] scopes and
/// passes everything else through to `A`.
#[derive(Debug)]
pub struct RecyclingAllocator<A: GlobalAlloc = System> {
    inner: A,
}

impl<A: GlobalAlloc> RecyclingAllocator<A> {
    /// Wraps `inner`.
    ///
    /// # Safety
    /// The value must be a `static` and the only `RecyclingAllocator` the program allocates
    /// through (a `#[global_allocator] static` is both): the per-thread pools are shared by
    /// every instance and keep blocks on the owner's behalf (and [`release_pool`] frees them
    /// through it) for as long as the thread lives, so the owner must never move or drop.
    pub const unsafe fn new(inner: A) -> Self {
        RecyclingAllocator { inner }
    }

    /// The wrapped allocator.
    pub fn inner(&self) -> &A {
        &self.inner
    }

    fn id(&self) -> *const () {
        (self as *const Self).cast()
    }

    /// Frees through the inner allocator of the instance at `owner` (what `release_pool` calls).
    unsafe fn free_via(owner: *const (), b: *mut u8, l: Layout) {
        // SAFETY: `owner` was recorded by this type's `dealloc` for a `static` (see `new`),
        // and `b` is one of its inner blocks of layout `l`.
        unsafe { (*owner.cast::<Self>()).inner.dealloc(b, l) }
    }

    /// In a scope: a pooled inner block of `l` (counted as a hit) or null (a miss); outside
    /// one: `None`.
    fn take(&self, l: Layout) -> Option<*mut u8> {
        with_pool(|p| {
            if !p.active() {
                return None;
            }
            let b = if p.serves(self.id()) {
                p.pop(l)
            } else {
                ptr::null_mut()
            };
            let n = if b.is_null() { &p.misses } else { &p.hits };
            n.set(n.get() + 1);
            Some(b)
        })
        .flatten()
    }

    /// In a scope, keeps `b` (an inner block of `l`) in the pool; false if it must go to the
    /// inner allocator.
    unsafe fn keep(&self, b: *mut u8, l: Layout) -> bool {
        with_pool(|p| {
            // SAFETY: the caller (`dealloc`) gives up the live block `b` of layout `l`.
            let kept = p.active() && p.serves(self.id()) && unsafe { p.push(b, l) };
            if kept {
                p.owner.set(self.id());
                p.free.set(Some(Self::free_via as FreeFn));
            }
            kept
        })
        .unwrap_or(false)
    }
}

// SAFETY: see the module documentation: every path hands out, pools or frees inner blocks
// under `inner_layout` of the caller's layout.
unsafe impl<A: GlobalAlloc> GlobalAlloc for RecyclingAllocator<A> {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let l = inner_layout(layout);
        match self.take(l) {
            Some(b) if !b.is_null() => b,
            _ => unsafe { self.inner.alloc(l) },
        }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        let l = inner_layout(layout);
        match self.take(l) {
            Some(b) if !b.is_null() => {
                // SAFETY: `b` is a block of at least `layout.size()` bytes now the caller's.
                unsafe { b.write_bytes(0, layout.size()) };
                b
            }
            _ => unsafe { self.inner.alloc_zeroed(l) },
        }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        let l = inner_layout(layout);
        if !unsafe { self.keep(ptr, l) } {
            unsafe { self.inner.dealloc(ptr, l) }
        }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: the caller guarantees `new_size` with `layout.align()` is a valid layout.
        let new = unsafe { Layout::from_size_align_unchecked(new_size, layout.align()) };
        let (old_l, new_l) = (inner_layout(layout), inner_layout(new));
        if new_l == old_l {
            // The block already is what a fresh request of `new` would get.
            return ptr;
        }
        match self.take(new_l) {
            // A pooled block of the new size: move into it and pool (or free) the old block.
            Some(b) if !b.is_null() => unsafe {
                ptr::copy_nonoverlapping(ptr, b, layout.size().min(new_size));
                self.dealloc(ptr, layout);
                b
            },
            // Otherwise the inner allocator, which may grow in place (a miss inside a scope).
            _ => unsafe { self.inner.realloc(ptr, old_l, new_l.size()) },
        }
    }
}

/// Restores a scope counter when the scope ends, unwinding included.
struct ScopeGuard(fn(&Pool) -> &Cell<u32>, bool);

impl ScopeGuard {
    fn enter(counter: fn(&Pool) -> &Cell<u32>) -> ScopeGuard {
        let entered = with_pool(|p| counter(p).set(counter(p).get() + 1)).is_some();
        ScopeGuard(counter, entered)
    }
}

impl Drop for ScopeGuard {
    fn drop(&mut self) {
        if self.1 {
            with_pool(|p| (self.0)(p).set((self.0)(p).get() - 1));
        }
    }
}

/// Runs `f` with recycling on for this thread (nestable; ends on return or panic). A no-op
/// wrapper unless [`RecyclingAllocator`] is the program's `#[global_allocator]`.
pub fn recycling<R>(f: impl FnOnce() -> R) -> R {
    let _scope = ScopeGuard::enter(|p| &p.depth);
    f()
}

/// Runs `f` with recycling off for this thread, even inside `recycling` scopes within it.
pub fn without_recycling<R>(f: impl FnOnce() -> R) -> R {
    let _scope = ScopeGuard::enter(|p| &p.suspended);
    f()
}

/// Gives every block this thread's pool holds back to the inner allocator.
///
/// A thread's pool lives as long as the thread; one that ends while holding blocks leaks them
/// (at most [`POOL_MAX_BYTES`]), since the pool registers no destructor: call this first.
pub fn release_pool() {
    with_pool(|p| {
        let (owner, free) = (p.owner.replace(ptr::null()), p.free.replace(None));
        p.drain(|b, l| {
            if let Some(free) = free {
                // SAFETY: `owner` and `free` were recorded together by the owner's `dealloc`
                // when it pooled these blocks.
                unsafe { free(owner, b, l) }
            }
        });
    });
}

/// Counters and holdings of one thread's pool.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PoolStats {
    /// Allocations served from the pool.
    pub hits: u64,
    /// Allocations inside a scope that reached the inner allocator.
    pub misses: u64,
    /// Free blocks held now.
    pub held_blocks: usize,
    /// Bytes of the free blocks held now.
    pub held_bytes: usize,
}

/// This thread's pool counters (cumulative since the thread started).
pub fn pool_stats() -> PoolStats {
    with_pool(|p| PoolStats {
        hits: p.hits.get(),
        misses: p.misses.get(),
        held_blocks: p.held_blocks.get(),
        held_bytes: p.held_bytes.get(),
    })
    .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layout(size: usize, align: usize) -> Layout {
        Layout::from_size_align(size, align).unwrap()
    }

    fn block(l: Layout) -> *mut u8 {
        let b = unsafe { System.alloc(l) };
        assert!(!b.is_null());
        b
    }

    fn free_all(p: &Pool) {
        p.drain(|b, l| unsafe { System.dealloc(b, l) });
    }

    #[test]
    fn pop_returns_pushed_blocks_of_the_exact_layout_last_in_first_out() {
        let p = Pool::new();
        let l = layout(64, 8);
        let (a, b) = (block(l), block(l));
        assert!(unsafe { p.push(a, l) } && unsafe { p.push(b, l) });
        assert_eq!((p.held_blocks.get(), p.held_bytes.get()), (2, 128));
        // Same size, other alignment (and other size, same alignment): a different class.
        assert!(p.pop(layout(64, 16)).is_null());
        assert!(p.pop(layout(72, 8)).is_null());
        assert_eq!(p.pop(l), b);
        assert_eq!(p.pop(l), a);
        assert!(p.pop(l).is_null());
        assert_eq!((p.held_blocks.get(), p.held_bytes.get()), (0, 0));
        unsafe { System.dealloc(a, l) };
        unsafe { System.dealloc(b, l) };
    }

    #[test]
    fn small_blocks_and_blocks_over_the_byte_bound_pass_through() {
        let p = Pool::new();
        let tiny = layout(MIN_BLOCK - 1, 1);
        let t = block(tiny);
        assert!(!unsafe { p.push(t, tiny) });
        unsafe { System.dealloc(t, tiny) };
        // Just over the bound, without allocating 64 MiB: pretend the pool is nearly full.
        let l = layout(4096, 8);
        let b = block(l);
        p.held_bytes.set(POOL_MAX_BYTES - 4095);
        assert!(!unsafe { p.push(b, l) });
        p.held_bytes.set(POOL_MAX_BYTES - 4096);
        assert!(unsafe { p.push(b, l) });
        assert_eq!(p.held_bytes.get(), POOL_MAX_BYTES);
        assert_eq!(p.pop(l), b);
        unsafe { System.dealloc(b, l) };
    }

    #[test]
    fn an_unaligned_small_block_keeps_its_link() {
        // 12 bytes at alignment 4: the next pointer is written unaligned.
        let p = Pool::new();
        let l = layout(12, 4);
        let (a, b) = (block(l), block(l));
        unsafe {
            assert!(p.push(a, l) && p.push(b, l));
        }
        assert_eq!(p.pop(l), b);
        assert_eq!(p.pop(l), a);
        free_all(&p);
        unsafe { System.dealloc(a, l) };
        unsafe { System.dealloc(b, l) };
    }

    #[test]
    fn a_full_table_rekeys_only_empty_classes_and_otherwise_passes_through() {
        let p = Pool::new();
        let ls: Vec<Layout> = (0..POOL_CLASSES).map(|i| layout(16 + 8 * i, 8)).collect();
        let bs: Vec<*mut u8> = ls.iter().map(|&l| block(l)).collect();
        for (&b, &l) in bs.iter().zip(&ls) {
            assert!(unsafe { p.push(b, l) });
        }
        // Every slot holds a block: a new layout has nowhere to go.
        let new = layout(8 * 1024, 8);
        let n = block(new);
        assert!(!unsafe { p.push(n, new) });
        // Empty one class: the new layout may take its slot, and every other stays exact.
        assert_eq!(p.pop(ls[5]), bs[5]);
        assert!(unsafe { p.push(n, new) });
        for (i, (&b, &l)) in bs.iter().zip(&ls).enumerate() {
            assert_eq!(p.pop(l), if i == 5 { ptr::null_mut() } else { b }, "{l:?}");
        }
        assert_eq!(p.pop(new), n);
        for (&b, &l) in bs.iter().zip(&ls) {
            unsafe { System.dealloc(b, l) };
        }
        unsafe { System.dealloc(n, new) };
    }

    #[test]
    fn drain_hands_back_every_block_with_its_layout_and_forgets_the_layouts() {
        let p = Pool::new();
        let mut pushed = Vec::new();
        for (size, align) in [(8, 8), (8, 8), (24, 8), (256, 64), (1000, 4)] {
            let l = layout(size, align);
            let b = block(l);
            assert!(unsafe { p.push(b, l) });
            pushed.push((b as usize, size, align));
        }
        let mut got = Vec::new();
        p.drain(|b, l| {
            got.push((b as usize, l.size(), l.align()));
            unsafe { System.dealloc(b, l) };
        });
        pushed.sort_unstable();
        got.sort_unstable();
        assert_eq!(got, pushed);
        assert_eq!((p.held_blocks.get(), p.held_bytes.get()), (0, 0));
        assert!(p
            .classes
            .iter()
            .all(|c| c.size.get() == 0 && c.head.get().is_null()));
    }

    // The allocator itself, called directly (it is not this test binary's global allocator,
    // so only these calls touch the pool). One `static`, as `new` requires.
    static RECYCLE: RecyclingAllocator = unsafe { RecyclingAllocator::new(System) };

    #[test]
    fn outside_a_scope_it_passes_through_and_inside_it_recycles() {
        let l = layout(48, 8);
        let s0 = pool_stats();
        unsafe {
            let a = RECYCLE.alloc(l);
            RECYCLE.dealloc(a, l);
            assert_eq!(pool_stats(), s0, "no scope: nothing pooled or counted");
            recycling(|| {
                let a = RECYCLE.alloc(l); // miss
                RECYCLE.dealloc(a, l); // pooled
                let b = RECYCLE.alloc(l); // hit: the same block
                assert_eq!(a, b);
                // Suspended: a nested scope does not turn it back on.
                without_recycling(|| {
                    recycling(|| {
                        let c = RECYCLE.alloc(l);
                        assert_ne!(c, b);
                        RECYCLE.dealloc(c, l);
                    })
                });
                RECYCLE.dealloc(b, l);
            });
            let s = pool_stats();
            assert_eq!((s.hits - s0.hits, s.misses - s0.misses), (1, 1));
            assert_eq!((s.held_blocks, s.held_bytes), (1, 48));
            // A pooled block freed outside the scope after being handed out again goes to
            // System (which is where it came from).
            let d = recycling(|| RECYCLE.alloc(l));
            RECYCLE.dealloc(d, l);
            assert_eq!(pool_stats().held_blocks, 0);
        }
        release_pool();
    }

    #[test]
    fn realloc_and_zeroed_allocations_in_a_scope_keep_contents_and_layouts_straight() {
        let small = layout(32, 8);
        unsafe {
            recycling(|| {
                let a = RECYCLE.alloc(small);
                a.write_bytes(0xab, 32);
                // Grows through System (nothing pooled of 64 bytes yet): a miss.
                let g = RECYCLE.realloc(a, small, 64);
                assert!(std::slice::from_raw_parts(g, 32).iter().all(|&v| v == 0xab));
                RECYCLE.dealloc(g, layout(64, 8));
                // Now a 64-byte block is pooled: the next growth moves into it and pools the
                // 32-byte one.
                let a = RECYCLE.alloc(small);
                a.write_bytes(0xcd, 32);
                let h = RECYCLE.realloc(a, small, 64);
                assert_eq!(h, g);
                assert!(std::slice::from_raw_parts(h, 32).iter().all(|&v| v == 0xcd));
                assert_eq!(RECYCLE.alloc_zeroed(small), a);
                assert!(std::slice::from_raw_parts(a, 32).iter().all(|&v| v == 0));
                RECYCLE.dealloc(a, small);
                RECYCLE.dealloc(h, layout(64, 8));
            });
        }
        assert_eq!(pool_stats().held_blocks, 2);
        release_pool();
        assert_eq!(pool_stats().held_blocks, 0);
    }

    #[test]
    fn blocks_smaller_than_a_pointer_are_recycled_as_pointer_sized_ones() {
        assert_eq!(inner_layout(layout(1, 1)), layout(MIN_BLOCK, 1));
        assert_eq!(inner_layout(layout(4, 4)), layout(MIN_BLOCK, 4));
        assert_eq!(inner_layout(layout(24, 8)), layout(24, 8));
        let (one, four) = (layout(1, 1), layout(4, 4));
        unsafe {
            recycling(|| {
                let a = RECYCLE.alloc(four);
                RECYCLE.dealloc(a, four);
                assert_eq!(RECYCLE.alloc(four), a);
                RECYCLE.dealloc(a, four);
                // Other alignment: its own class, even though both round to MIN_BLOCK bytes.
                let b = RECYCLE.alloc(one);
                assert_ne!(b, a);
                // Growing within the rounded size keeps the block.
                assert_eq!(RECYCLE.realloc(b, one, 3), b);
                RECYCLE.dealloc(b, layout(3, 1));
            });
            // Outside the scope the rounded block goes back to System as it came.
            let c = recycling(|| RECYCLE.alloc(layout(2, 1)));
            RECYCLE.dealloc(c, layout(2, 1));
        }
        assert_eq!(pool_stats().held_blocks, 1);
        release_pool();
    }

    #[test]
    fn a_panic_inside_the_scope_closes_it() {
        let r = std::panic::catch_unwind(|| recycling(|| panic!("inside")));
        assert!(r.is_err());
        assert!(!POOL.with(|p| p.active()));
        recycling(|| assert!(POOL.with(|p| p.active())));
        assert!(!POOL.with(|p| p.active()));
    }
}
