//! Guards the promise that the pipeline is allocation-free in steady state: decode, the
//! freshness table, the kernel step, the decision and the status encoding of every cycle run
//! under a counting global allocator, which must count zero.

// A global allocator can only be written with `unsafe`; this test binary is the one place.
#![allow(unsafe_code)]

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use common::*;

/// Counts the allocations of this thread only: the test harness's own threads allocate
/// whenever they like.
struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // `try_with`: the slot is gone while the thread is being torn down.
        let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn a_pipeline_cycle_does_not_allocate() {
    // The counter sees this thread's allocations.
    let probe = allocations();
    std::hint::black_box(vec![0u8; 16]);
    assert!(
        allocations() > probe,
        "the counting allocator is not counting"
    );
    let mut pipe = pipeline();
    let mut bus = bus(lateral_ramp(0.5));
    // Pre-generate the frames: the generator allocates, the pipeline must not.
    let frames = bus.frames_until(T0 + 20_000 * MS);
    let mut i = 0;
    let mut run = |pipe: &mut telestab_daemon::Pipeline, from: u64, to: u64| {
        let mut assessed = 0;
        let mut events = 0;
        for k in from..to {
            let t = T0 + k * 10 * MS;
            while i < frames.len() && frames[i].t_ns <= t {
                let _ = pipe.feed(&frames[i]);
                i += 1;
            }
            let out = pipe.tick(t, &mut |_| events += 1);
            assessed += usize::from(out.assessment.is_some());
            for f in out.frames() {
                std::hint::black_box(f);
            }
        }
        (assessed, events)
    };
    // Warm up past the self-test and the first level changes.
    run(&mut pipe, 0, 200);
    let before = allocations();
    let (assessed, events) = run(&mut pipe, 200, 2000);
    let after = allocations();
    assert_eq!(
        after - before,
        0,
        "{} allocations in 1800 cycles",
        after - before
    );
    assert!(assessed > 1700, "only {assessed} cycles assessed");
    assert!(events > 0, "the ramp must change level at least once");
}
