//! Runs one scenario repeatedly, for profiling (perf, callgrind) either engine:
//! `cargo run --release -p bimanual-sim --example profile_run -- [LEVEL] [kinematic|rapier] [RUNS]`

use bimanual_kinematics::control::Level;
use bimanual_sim::{EngineKind, RunConfig, RunOptions, Scenario, build};

fn main() {
    let mut args = std::env::args().skip(1);
    let level: Level = args.next().and_then(|s| s.parse().ok()).unwrap_or(Level::Position);
    let engine: EngineKind = args
        .next()
        .and_then(|s| s.parse().ok())
        .unwrap_or(EngineKind::Kinematic);
    let runs: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(20);
    let robot = bimanual_humanoid::robot().unwrap();
    let scenario = Scenario::load("paper-rmrc").unwrap();
    let config = RunConfig::new(RunOptions::new(level), engine);
    let t = std::time::Instant::now();
    for _ in 0..runs {
        let mut built = build(&robot, &scenario, &config).unwrap();
        built.runner.advance(usize::MAX).unwrap();
        std::hint::black_box(built.runner.summary().samples);
    }
    println!(
        "paper-rmrc {level:?} on {engine}: {:.2} ms per run",
        t.elapsed().as_secs_f64() * 1e3 / runs as f64
    );
}
