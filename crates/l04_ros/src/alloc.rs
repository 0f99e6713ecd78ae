//! Heap allocations of the calling thread, counted: a 1 kHz loop should not allocate, and
//! this is how it shows whether it does. A binary opts in with
//! `#[global_allocator] static ALLOC: l04_ros::alloc::Counting = l04_ros::alloc::Counting;`
//! (the composed chain does); without it [`thread_allocations`] stays 0.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    // Const-initialised: touching it never allocates (it is read inside the allocator).
    static COUNT: Cell<u64> = const { Cell::new(0) };
}

/// The system allocator, counting each thread's allocations (alloc, zeroed, realloc).
pub struct Counting;

fn bump() {
    // `try_with`: a thread being torn down has no counter any more, and must still allocate.
    let _ = COUNT.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: every call is forwarded unchanged to `System`; the counter has no effect on memory.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        bump();
        // SAFETY: the caller's contract is System's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        bump();
        // SAFETY: as above.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        bump();
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Allocations made by this thread so far (0 unless [`Counting`] is the global allocator).
pub fn thread_allocations() -> u64 {
    COUNT.try_with(Cell::get).unwrap_or(0)
}

#[cfg(test)]
mod tests {
    #[global_allocator]
    static ALLOC: super::Counting = super::Counting;

    #[test]
    fn counts_this_thread_s_allocations_only() {
        let before = super::thread_allocations();
        let v: Vec<u64> = Vec::with_capacity(16);
        std::hint::black_box(&v);
        assert_eq!(super::thread_allocations() - before, 1);
        // Another thread's allocations are its own.
        let before = super::thread_allocations();
        std::thread::spawn(|| std::hint::black_box(vec![1u8; 64])).join().unwrap();
        let here = super::thread_allocations() - before;
        assert!(here < 10, "spawning counts here, the vector does not: {here}");
        let mut s = String::new();
        let before = super::thread_allocations();
        s.push_str("no allocation beyond the first");
        s.clear();
        s.push_str("same capacity");
        assert_eq!(super::thread_allocations() - before, 1);
    }
}
