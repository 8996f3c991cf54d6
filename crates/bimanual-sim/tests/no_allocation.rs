//! The per-step path allocates nothing: a counting global allocator around the steps of whole
//! runs after the first few (warm-up), on both engines, at all three levels, with and without a
//! log. Only the run's own thread is counted (the log writer's thread is not in the per-step
//! path).
//!
//! The whole-run check runs on release builds, the code users get: with debug assertions on,
//! Rapier validates its contact graph every step in a copy (`debug_validate_body_qualify_info`).
//! The README's test command runs it with `cargo test --release -p bimanual-sim --test
//! no_allocation`. The step-API check (`Controller::step` in a user's loop) runs in both.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use bimanual_kinematics::control::Level;
use bimanual_sim::log::LogOptions;
use bimanual_sim::{EngineKind, RunConfig, RunOptions, Scenario, build};

struct Counting;

thread_local! {
    /// Whether this thread's allocations are being counted, and how many there were (per
    /// thread, so tests running at once never count each other's).
    static COUNTED: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn note() {
    if COUNTED.with(|c| c.get()) {
        ALLOCATIONS.with(|n| n.set(n.get() + 1));
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations on this thread while `f` runs.
fn allocations_in(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.with(|n| n.get());
    COUNTED.with(|c| c.set(true));
    f();
    COUNTED.with(|c| c.set(false));
    ALLOCATIONS.with(|n| n.get()) - before
}

/// Allocations in the steps of a paper-rmrc run of `duration_s` after the first 100, with a
/// full-rate log when `log`.
fn steps_allocations(level: Level, engine: EngineKind, log: bool, duration_s: f64) -> usize {
    let robot = bimanual_humanoid::robot().unwrap();
    let text = Scenario::load("paper-rmrc")
        .unwrap()
        .source_text
        .replace("duration_s = 10.0", &format!("duration_s = {duration_s:?}"));
    let scenario = Scenario::parse(&text, "paper-rmrc").unwrap();
    let mut config = RunConfig::new(RunOptions::new(level), engine);
    // One directory per run: tests running at once each remove only their own.
    let dir = std::env::temp_dir().join(format!(
        "bimanual-no-alloc-{}-{level:?}-{engine}-{duration_s}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("run.mcap");
    if log {
        let mut options = LogOptions::new(&path);
        options.overwrite = true;
        config.log = Some(options);
    }
    let mut built = build(&robot, &scenario, &config).unwrap();
    built.runner.advance(100).unwrap();
    let n = allocations_in(|| {
        built.runner.advance(usize::MAX).unwrap();
    });
    built.runner.finish_log("complete").unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    n
}

#[test]
#[cfg_attr(debug_assertions, ignore = "Rapier's debug checks allocate; run with --release")]
fn steps_allocate_nothing() {
    let mut found = Vec::new();
    for engine in [EngineKind::Kinematic, EngineKind::Rapier] {
        for level in [Level::Position, Level::Velocity, Level::Acceleration] {
            for log in [false, true] {
                let n = steps_allocations(level, engine, log, 10.0);
                if n != 0 {
                    found.push(format!("{engine} {level:?} log={log}: {n} allocations"));
                }
            }
        }
    }
    assert!(found.is_empty(), "per-step allocations:\n{}", found.join("\n"));
}

/// The paper's motion in 0.6 s, where joints pass 1 rad/s: Rapier's energy check after an
/// implicit free-motion solve allocates above `dt·max|q̇| = 1e-3`, and must not run (with
/// `implicit_velocity_terms: true` it does: 6039 allocations per run; over 1.5 s the joints stay
/// below 1 rad/s).
#[test]
#[cfg_attr(debug_assertions, ignore = "Rapier's debug checks allocate; run with --release")]
fn fast_steps_allocate_nothing() {
    let mut found = Vec::new();
    for level in [Level::Position, Level::Velocity, Level::Acceleration] {
        let n = steps_allocations(level, EngineKind::Rapier, true, 0.6);
        if n != 0 {
            found.push(format!("{level:?}: {n} allocations"));
        }
    }
    assert!(found.is_empty(), "per-step allocations:\n{}", found.join("\n"));
}

/// The step API in a user's loop: `Controller::step` with measured joints, after a few periods.
#[test]
fn controller_steps_allocate_nothing() {
    use bimanual_kinematics::control::Feedback;
    use bimanual_kinematics::coordination::JointState;
    use bimanual_sim::{Controller, Setup};
    let robot = bimanual_humanoid::robot().unwrap();
    let scenario = Scenario::load("paper-rmrc").unwrap();
    for level in [Level::Position, Level::Velocity, Level::Acceleration] {
        let mut options = RunOptions::new(level);
        options.feedback = Some(Feedback::Measured);
        let setup = Setup::new(&robot, &scenario, &options).unwrap();
        let mut controller = Controller::new(setup).unwrap();
        let q0 = controller.setup().q0.clone();
        let mut measured = [JointState::at_rest(&q0[0]), JointState::at_rest(&q0[1])];
        let rest = q0.each_ref().map(|q| vec![0.0; q.len()]);
        controller
            .reset([&q0[0], &q0[1]], [&rest[0], &rest[1]], 0.0, false, None)
            .unwrap();
        let dt = controller.period_s();
        let step = |k: usize, controller: &mut Controller, measured: &mut [JointState; 2]| {
            controller
                .step(k as f64 * dt, Some([&measured[0], &measured[1]]))
                .unwrap();
            for (i, state) in measured.iter_mut().enumerate() {
                let command = controller.command(i);
                state.q.as_mut_slice().copy_from_slice(command.q);
                state.qd.as_mut_slice().copy_from_slice(command.qd);
            }
        };
        for k in 0..10 {
            step(k, &mut controller, &mut measured);
        }
        let n = allocations_in(|| {
            for k in 10..2000 {
                step(k, &mut controller, &mut measured);
            }
        });
        assert_eq!(n, 0, "{level:?}: {n} allocations in 1990 control periods");
    }
}
