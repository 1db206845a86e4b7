//! The test binary's one global allocator. It forwards to [`AllocDisabler`], which counts the
//! (de)allocations a thread makes inside `assert_no_alloc` (the violation count is per
//! thread), and it also counts every (de)allocation of the threads marked with
//! [`mark_loop_thread`] while [`COUNTING`] is raised: the whole real-time loop's thread,
//! which runs outside any closure.

use assert_no_alloc::AllocDisabler;
use std::alloc::{GlobalAlloc, Layout};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// The allocator: [`AllocDisabler`] plus the count of the marked threads.
pub struct Counting;

/// While raised, the (de)allocations of marked threads are added to [`ALLOCATIONS`].
pub static COUNTING: AtomicBool = AtomicBool::new(false);
/// The (de)allocations of marked threads counted so far.
pub static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    static LOOP_THREAD: Cell<bool> = const { Cell::new(false) };
}

/// Marks the calling thread: its (de)allocations count while [`COUNTING`] is raised.
pub fn mark_loop_thread() {
    LOOP_THREAD.with(|m| m.set(true));
}

fn count() {
    if COUNTING.load(Ordering::Relaxed) && LOOP_THREAD.with(Cell::get) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: forwards to AllocDisabler (itself the system allocator with a thread-local check);
// counting touches only atomics and a const thread-local `Cell<bool>` (no allocation, no
// destructor).
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { AllocDisabler.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { AllocDisabler.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        count();
        unsafe { AllocDisabler.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { AllocDisabler.realloc(ptr, layout, new_size) }
    }
}
