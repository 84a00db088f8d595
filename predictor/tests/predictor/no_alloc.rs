//! No allocation on the step path after construction: observe, forecast, the guard's observe and
//! check, and `model_into` on a model already sized, for rlsP, arP and mrP. A counting global
//! allocator counts the allocations this test's own thread makes while it is armed.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use predictor::{ForecastGuard, GuardParams, LinearModel, PredictorSpec};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
}

// SAFETY: forwards to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if ARMED.with(Cell::get) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: the caller's contract is passed on.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's contract is passed on.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if ARMED.with(Cell::get) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: the caller's contract is passed on.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn the_step_path_does_not_allocate() {
    // The counter counts.
    ARMED.with(|a| a.set(true));
    let probe = std::hint::black_box(vec![1u8; 16]);
    ARMED.with(|a| a.set(false));
    drop(probe);
    assert_eq!(
        ALLOCATIONS.swap(0, Ordering::Relaxed),
        1,
        "the probe is counted"
    );

    let ch = 6;
    let sample = |k: usize| -> [f64; 6] {
        let t = k as f64 * 0.05;
        std::array::from_fn(|c| {
            (t / (2.5 + 0.3 * c as f64)).sin() + 0.01 * ((k * 31 + c) % 7) as f64
        })
    };
    for spec in ["rls16", "rls2", "ar3", "mr6"] {
        let spec: PredictorSpec = spec.parse().expect("valid");
        let mut pred = spec.build(ch, 12).expect("valid");
        let mut guard = ForecastGuard::new(ch, GuardParams::default()).expect("valid");
        let mut out = vec![0.0; 20 * ch];
        let mut model = LinearModel::default();
        let mut k = 0;
        // Before, across and after the start-up (last value, then fitted), and a full guard ring.
        let mut step = |k: usize, armed: bool| {
            ARMED.with(|a| a.set(armed));
            let x = sample(k);
            pred.observe(k as f64 * 0.05, &x).expect("valid");
            pred.forecast(20, &mut out).expect("sized");
            guard.observe(k as f64 * 0.05, &x).expect("valid");
            let _ = guard.check(20, &mut out).expect("sized");
            let _ = pred.model_into(&mut model);
            ARMED.with(|a| a.set(false));
        };
        // model_into's buffer is sized once the model first exists.
        while k < 300 {
            step(k, false);
            k += 1;
        }
        // A fresh predictor through its start-up, armed from its first sample.
        let mut fresh = spec.build(ch, 12).expect("valid");
        let mut fresh_out = vec![0.0; 20 * ch];
        ARMED.with(|a| a.set(true));
        for j in 0..100 {
            fresh.observe(j as f64, &sample(j)).expect("valid");
            fresh.forecast(20, &mut fresh_out).expect("sized");
        }
        ARMED.with(|a| a.set(false));
        while k < 2300 {
            step(k, true);
            k += 1;
        }
        let n = ALLOCATIONS.swap(0, Ordering::Relaxed);
        assert_eq!(n, 0, "{spec}: {n} allocations on the step path");
    }
}
