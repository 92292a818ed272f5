//! Where a frame's time goes: a sequence of PNG frames tracked by `Pipeline::step_png`, and
//! per stage the median over the tracked frames (frame 0 and restarts left out) of the
//! pipeline's own timers, with the rough stage's renderings, how often it searched and the
//! heap allocations a tracked frame makes (median; a counting global allocator).
//! Criterion (`cargo bench --bench handfit -- pipeline`) times whole frames; this splits them.
//!
//!   cargo run --release --example frame_cost -- fixtures/two_finger
//!   cargo run --release --example frame_cost -- fixtures/foreign/five_00 --five --outline --when-needed
//!   cargo run --release --example frame_cost -- fixtures/two_finger --allocation-sites 10
//!
//! `--allocation-sites K` also prints where frame K allocates: per call site (the first
//! frame of the backtrace in handfit's own code below the allocation), the count.
// The counting global allocator is the one place that needs `unsafe` (`GlobalAlloc` is an
// unsafe trait); it forwards to `System` and bumps a counter, as tests/alloc.rs does.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::{Cell, RefCell};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use clap::Parser;
use handfit::core::model::HandModel;
use handfit::vision::outline::OutlineConfig;
use handfit::vision::pipeline::{Pipeline, PipelineConfig, Timings};
use handfit::vision::rough::RoughEvery;

#[derive(Parser)]
struct Args {
    /// A folder of PNG frames.
    dir: PathBuf,
    /// The five-finger model (default two fingers).
    #[arg(long)]
    five: bool,
    /// With the outline measurement (`observe.outline`, its defaults).
    #[arg(long)]
    outline: bool,
    /// The rough stage only where needed (`observe.rough.every = "when_needed"`).
    #[arg(long)]
    when_needed: bool,
    /// Print the allocation sites of this frame.
    #[arg(long)]
    allocation_sites: Option<usize>,
}

/// Allocations (alloc, alloc_zeroed, realloc) since the start.
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Whether this thread's allocations are recorded by site (const, no destructor: reading
    /// it never allocates).
    static SITES_ARMED: Cell<bool> = const { Cell::new(false) };
    /// Whether the allocator is capturing a backtrace (its own allocations are not counted).
    static CAPTURING: Cell<bool> = const { Cell::new(false) };
    /// Allocation count per call site while armed.
    static SITES: RefCell<BTreeMap<String, usize>> = const { RefCell::new(BTreeMap::new()) };
}

struct CountingAllocator;

impl CountingAllocator {
    #[inline]
    fn record(&self) {
        if CAPTURING.with(Cell::get) {
            return;
        }
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        if SITES_ARMED.with(Cell::get) {
            // Capturing allocates: neither counted nor recorded (no recursion).
            CAPTURING.with(|a| a.set(true));
            let site = allocation_site(&std::backtrace::Backtrace::force_capture().to_string());
            SITES.with(|s| *s.borrow_mut().entry(site).or_default() += 1);
            CAPTURING.with(|a| a.set(false));
        }
    }
}

// SAFETY: every method forwards its arguments unchanged to `System`, which upholds the
// `GlobalAlloc` contract; `record` does not recurse (disarmed while it allocates) nor unwind.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        self.record();
        // SAFETY: forwarded unchanged (same contract).
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        self.record();
        // SAFETY: forwarded unchanged (same contract).
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        self.record();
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

/// The first frame of a printed backtrace in handfit's own code (not this example), with
/// its source line: where the allocation was asked for.
fn allocation_site(backtrace: &str) -> String {
    let lines: Vec<&str> = backtrace.lines().map(str::trim).collect();
    for (k, line) in lines.iter().enumerate() {
        let Some((_, name)) = line.split_once(": ") else { continue };
        if name.starts_with("handfit") && !name.starts_with("handfit::") {
            let at = lines.get(k + 1).and_then(|l| l.strip_prefix("at ")).unwrap_or("");
            let at = at.rsplit_once("/crates/").map_or(at, |(_, p)| p);
            return format!("{name} ({at})");
        }
    }
    "(outside handfit)".into()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let model = if args.five { HandModel::five_finger() } else { HandModel::two_finger() };
    let cons = model.default_constraints()?;
    // One track, the record alone unless --outline: the paper's path, as the ids of benches/vision.rs.
    let mut config = PipelineConfig::record_only();
    if args.outline {
        config.observe.outline = Some(OutlineConfig::default());
    }
    if args.when_needed {
        config.observe.rough.every = RoughEvery::WhenNeeded;
    }
    let mut frames: Vec<PathBuf> = std::fs::read_dir(&args.dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "png") && p.file_stem().is_some_and(|s| s != "background"))
        .collect();
    frames.sort();
    let mut pipeline = Pipeline::new(model, cons, config)?;
    let (mut timings, mut renderings, mut searched, mut restarts) = (Vec::new(), Vec::new(), 0, 0);
    let mut allocations = Vec::new();
    for (k, path) in frames.iter().enumerate() {
        let armed = args.allocation_sites == Some(k);
        SITES_ARMED.with(|a| a.set(armed));
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        let r = pipeline.step_png(path.as_path());
        let allocated = ALLOCATIONS.load(Ordering::Relaxed) - before;
        SITES_ARMED.with(|a| a.set(false));
        let r = r?;
        if armed {
            print_sites(k, allocated);
        }
        restarts += usize::from(r.reinitialised);
        if k == 0 || r.reinitialised {
            continue;
        }
        searched += usize::from(!r.rough.reduced);
        renderings.push(r.rough.evaluations as f64);
        allocations.push(allocated as f64);
        timings.push(r.timings);
    }
    if timings.is_empty() {
        return Err("no tracked frame".into());
    }
    let stages: [(&str, Stage); 8] = [
        ("decode", |t| t.decode),
        ("mask", |t| t.mask),
        ("features", |t| t.features),
        ("predict", |t| t.predict),
        ("rough", |t| t.rough),
        ("assemble", |t| t.assemble),
        ("update", |t| t.update),
        ("total", |t| t.total),
    ];
    let total = median(timings.iter().map(|t| t.total.as_secs_f64()).collect());
    print!("{}: {} tracked frames, {restarts} restarts, searched {searched};", args.dir.display(), timings.len());
    for (name, stage) in stages {
        let m = median(timings.iter().map(|t| stage(t).as_secs_f64()).collect());
        print!(" {name} {:.3} ms ({:.0} %)", m * 1e3, 100.0 * m / total);
    }
    let parts = median(
        timings
            .iter()
            .map(|t| {
                (t.total - t.decode - t.mask - t.features - t.predict - t.rough - t.assemble - t.update).as_secs_f64()
            })
            .collect(),
    );
    println!(
        "; untimed {:.3} ms; renderings {:.0}; allocations {:.0}",
        parts * 1e3,
        median(renderings),
        median(allocations)
    );
    Ok(())
}

/// Prints frame `k`'s allocation sites, most first.
fn print_sites(k: usize, allocated: usize) {
    let mut sites: Vec<(String, usize)> = SITES.with(|s| std::mem::take(&mut *s.borrow_mut())).into_iter().collect();
    sites.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
    println!("frame {k}: {allocated} allocations");
    for (site, n) in sites {
        println!("{n:6} {site}");
    }
}

/// One stage's timer of a frame.
type Stage = fn(&Timings) -> Duration;

/// The median (the upper one of an even count).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}
