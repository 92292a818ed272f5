//! `Tracker::advance` allocates nothing per step in steady state (one of the performance targets, BENCHMARKS.md).
//!
//! A counting global allocator wraps [`System`]. Only allocations made by a thread while it
//! is *armed* (between [`count_allocations`]'s start and end) are counted, and one test at a
//! time arms (a mutex), so libtest's own threads and the other test do not disturb the
//! count. With `HANDFIT_ALLOC_BACKTRACE=1` every counted allocation prints its size and a
//! backtrace to stderr (disarmed while doing so), which locates the offending line:
//!
//! ```text
//! HANDFIT_ALLOC_BACKTRACE=1 cargo test --test alloc -- --nocapture --test-threads 1 2>&1 | less
//! ```
// The global allocator is the one place that needs `unsafe`: `GlobalAlloc` is an unsafe
// trait. The impl only forwards to `System` and bumps a counter; nothing else here is unsafe.
#![allow(unsafe_code)]

#[path = "../benches/setup.rs"]
#[allow(dead_code)] // the benchmarks use more of the shared setup than this test
mod setup;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

use handfit::core::sim::MotionConfig;
use handfit::core::tracker::{CurvatureInflation, TrackerConfig, UpdateMethod};
use setup::{scenario_with, tracker_config, Hand};

/// Allocations (alloc, alloc_zeroed, realloc) made by armed threads.
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);
/// Print a backtrace for every counted allocation (`HANDFIT_ALLOC_BACKTRACE`, read before arming).
static BACKTRACE: AtomicBool = AtomicBool::new(false);
/// One armed thread at a time.
static ARMED_LOCK: Mutex<()> = Mutex::new(());

thread_local! {
    /// Whether this thread's allocations are counted. Const-initialised and without a
    /// destructor, so reading it never allocates.
    static ARMED: Cell<bool> = const { Cell::new(false) };
}

struct CountingAllocator;

impl CountingAllocator {
    #[inline]
    fn record(&self, size: usize) {
        if !ARMED.with(Cell::get) {
            return;
        }
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        if BACKTRACE.load(Ordering::Relaxed) {
            // Capturing and printing allocate: disarm meanwhile (no recursion).
            ARMED.with(|a| a.set(false));
            eprintln!("allocation of {size} bytes:\n{}", std::backtrace::Backtrace::force_capture());
            ARMED.with(|a| a.set(true));
        }
    }
}

// SAFETY: every method forwards its arguments unchanged to `System`, which upholds the
// `GlobalAlloc` contract; `record` neither allocates (while armed) nor unwinds.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        self.record(layout.size());
        // SAFETY: forwarded unchanged (same contract).
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        self.record(layout.size());
        // SAFETY: forwarded unchanged (same contract).
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        self.record(new_size);
        // SAFETY: forwarded unchanged (same contract).
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged (same contract).
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// Runs `f` with this thread armed and returns the number of allocations it made.
fn count_allocations(f: impl FnOnce()) -> usize {
    let _guard = ARMED_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    BACKTRACE.store(std::env::var_os("HANDFIT_ALLOC_BACKTRACE").is_some_and(|v| v != "0"), Ordering::Relaxed);
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    ARMED.with(|a| a.set(true));
    f();
    ARMED.with(|a| a.set(false));
    ALLOCATIONS.load(Ordering::Relaxed) - before
}

/// Frames streamed while counting (after the shared setup's warm-up).
const COUNTED_FRAMES: usize = 200;

/// Streams `COUNTED_FRAMES` frames through a warmed-up single-hypothesis tracker (default
/// update, with the curvature inflation `curvature` and the fold correction if `fold`) and
/// asserts that no step allocated.
fn assert_steady_state_allocation_free(hand: Hand, curvature: CurvatureInflation, fold: bool) {
    let config = TrackerConfig {
        curvature_inflation: curvature,
        fold_correction: fold,
        ..tracker_config(UpdateMethod::default(), 1)
    };
    let s = scenario_with(hand, MotionConfig::default(), config);
    assert!(s.frames.len() >= COUNTED_FRAMES);
    let mut tracker = s.tracker.clone();
    let mut per_frame = [0usize; COUNTED_FRAMES];
    let mut failure = None;
    for (k, obs) in s.frames[..COUNTED_FRAMES].iter().enumerate() {
        let mut result = Ok(());
        per_frame[k] = count_allocations(|| result = tracker.advance(obs));
        if let Err(e) = result {
            failure = Some(format!("frame {k}: {e}"));
            break;
        }
    }
    assert_eq!(failure, None, "{}: a step failed", hand.id());
    let total: usize = per_frame.iter().sum();
    let first = per_frame.iter().position(|&n| n > 0);
    assert_eq!(
        total,
        0,
        "{}: Tracker::advance allocated {total} times over {COUNTED_FRAMES} steady-state frames \
         (first in frame {first:?}: {} allocations; per frame: {:?}); rerun with \
         HANDFIT_ALLOC_BACKTRACE=1 -- --nocapture --test-threads 1 to see where",
        hand.id(),
        first.map_or(0, |k| per_frame[k]),
        &per_frame[..per_frame.len().min(10)],
    );
}

#[test]
fn the_counter_sees_allocations() {
    let n = count_allocations(|| {
        let v: Vec<u64> = std::hint::black_box(Vec::with_capacity(16));
        drop(v);
    });
    assert_eq!(n, 1);
}

#[test]
fn advance_two_finger_allocates_nothing_in_steady_state() {
    assert_steady_state_allocation_free(Hand::Two, CurvatureInflation::Off, false);
}

#[test]
fn advance_five_finger_allocates_nothing_in_steady_state() {
    assert_steady_state_allocation_free(Hand::Five, CurvatureInflation::Off, false);
}

#[test]
fn advance_with_the_finger_blocks_curvature_allocates_nothing_in_steady_state() {
    assert_steady_state_allocation_free(Hand::Two, CurvatureInflation::Fingers, false);
}

#[test]
fn advance_with_the_damped_finger_blocks_curvature_allocates_nothing_in_steady_state() {
    assert_steady_state_allocation_free(Hand::Two, CurvatureInflation::FingersDamped, false);
}

#[test]
fn advance_with_the_fold_correction_allocates_nothing_in_steady_state() {
    assert_steady_state_allocation_free(Hand::Two, CurvatureInflation::Off, true);
}
