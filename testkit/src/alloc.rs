//! A counting global allocator that proves RT paths allocate nothing (architecture rule 10;
//! the pattern of copper's allocation tests).
//!
//! In a test binary:
//! ```text
//! #[global_allocator]
//! static GLOBAL: osif_testkit::alloc::CountingAllocator = osif_testkit::alloc::CountingAllocator;
//! assert_eq!(osif_testkit::alloc::allocations_in(|| { /* RT work */ }), 0);
//! ```
//! Only allocations made by the calling thread inside `allocations_in` count, so the test
//! harness's own threads cannot make the result flaky.
//!
//! It also keeps the process's live heap, every thread's ([`live_heap_bytes`]): a long run
//! whose live heap grows leaks, whatever its resident memory says.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicIsize, Ordering};

/// Bytes allocated and not yet freed, all threads.
static LIVE_BYTES: AtomicIsize = AtomicIsize::new(0);

/// The live heap of the process, bytes (allocated through [`CountingAllocator`] and not freed;
/// all threads). Meaningful only when it is the global allocator.
pub fn live_heap_bytes() -> isize {
    LIVE_BYTES.load(Ordering::Relaxed)
}

/// `size` as a signed byte count (a layout's size never exceeds `isize::MAX`).
fn signed(size: usize) -> isize {
    isize::try_from(size).unwrap_or(isize::MAX)
}

/// The system allocator, counting allocations of threads inside [`allocations_in`].
#[derive(Debug)]
pub struct CountingAllocator;

thread_local! {
    // Const-initialised: touching them never allocates.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    // `try_with`: the thread-locals may already be gone while a thread exits.
    let _ = COUNTING.try_with(|c| {
        if c.get() {
            let _ = ALLOCATIONS.try_with(|a| a.set(a.get() + 1));
        }
    });
}

// SAFETY: every call is forwarded unchanged to the system allocator; counting touches only
// const-initialised thread-locals, which never allocate.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            LIVE_BYTES.fetch_add(signed(layout.size()), Ordering::Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE_BYTES.fetch_sub(signed(layout.size()), Ordering::Relaxed);
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            LIVE_BYTES.fetch_add(signed(new_size) - signed(layout.size()), Ordering::Relaxed);
        }
        p
    }
}

/// Allocations (and reallocations) made by `f` on this thread. Meaningful only when
/// [`CountingAllocator`] is the global allocator.
pub fn allocations_in(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.with(Cell::get);
    COUNTING.with(|c| c.set(true));
    f();
    COUNTING.with(|c| c.set(false));
    ALLOCATIONS.with(Cell::get) - before
}
