//! A counting global allocator: wraps the system allocator and counts every allocation, so the
//! controller process can report `allocations_after_init` and tests can prove a loop
//! allocation-free. Install it with `#[global_allocator]` in a binary or a test file.
//!
//! Two counts: [`allocations`] counts every thread of the process (the controller's report);
//! [`counted`] counts only the calling thread while its closure runs, for tests whose harness
//! threads allocate on their own schedule.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

/// The counting allocator.
pub struct CountingAlloc;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
static BYTES: AtomicU64 = AtomicU64::new(0);

thread_local! {
    /// Allocations of this thread while [`counted`] runs (`None` outside it).
    static THIS_THREAD: Cell<Option<u64>> = const { Cell::new(None) };
}

fn count(bytes: usize) {
    ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    BYTES.fetch_add(bytes as u64, Ordering::Relaxed);
    // `try_with`: a thread being torn down has no local any more; it is not counted then.
    let _ = THIS_THREAD.try_with(|c| {
        if let Some(n) = c.get() {
            c.set(Some(n + 1));
        }
    });
}

// SAFETY: every call is forwarded unchanged to `System`; only counters are added.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count(layout.size());
        // SAFETY: forwarded contract.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count(layout.size());
        // SAFETY: forwarded contract.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded contract.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count(new_size);
        // SAFETY: forwarded contract.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Allocations (alloc, alloc_zeroed, realloc) since the process started, by every thread. Zero
/// forever unless [`CountingAlloc`] is the global allocator.
pub fn allocations() -> u64 {
    ALLOCATIONS.load(Ordering::Relaxed)
}

/// Bytes requested since the process started.
pub fn allocated_bytes() -> u64 {
    BYTES.load(Ordering::Relaxed)
}

/// Runs `f` and returns how many allocations the calling thread made meanwhile (other threads
/// do not count). Not reentrant: a nested call restarts the outer count.
pub fn counted(f: impl FnOnce()) -> u64 {
    THIS_THREAD.with(|c| c.set(Some(0)));
    f();
    THIS_THREAD.with(|c| c.replace(None)).unwrap_or(0)
}

/// Runs `f` without counting its allocations towards an enclosing [`counted`] of this thread.
pub fn uncounted<R>(f: impl FnOnce() -> R) -> R {
    let saved = THIS_THREAD.with(|c| c.replace(None));
    let r = f();
    THIS_THREAD.with(|c| c.set(saved));
    r
}
