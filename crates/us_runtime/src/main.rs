//! `us-runtime`: runs, records, renders and inspects ultrasound scanning sessions.

/// tract allocates every operator's output on each policy step; inside the step's
/// `us_infer::recycling` scope this allocator serves those from a per-thread pool, so a step
/// after warm-up makes no call into the system allocator. Everywhere else it is `System`.
// SAFETY: a static, and the program's only RecyclingAllocator (what `new` requires).
#[global_allocator]
static GLOBAL: us_infer::RecyclingAllocator =
    unsafe { us_infer::RecyclingAllocator::new(std::alloc::System) };

fn main() -> std::process::ExitCode {
    us_runtime::cli::main()
}
