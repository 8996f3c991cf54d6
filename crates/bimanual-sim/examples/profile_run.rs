//! Runs one scenario repeatedly, for profiling (perf, callgrind) either engine, optionally with
//! a log at the default rates compressed as given (the file goes to the temp directory):
//! `cargo run --release -p bimanual-sim --example profile_run -- [LEVEL] [kinematic|rapier] [RUNS] [zstd|lz4|none]
//! [GROUP=HZ,...]` (the last, log rates as `--log-rate` takes them, e.g. `payload=full,tf=10`)

use bimanual_kinematics::control::Level;
use bimanual_sim::log::LogOptions;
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
    let mut config = RunConfig::new(RunOptions::new(level), engine);
    let log = args.next().map(|c| {
        let path = std::env::temp_dir().join(format!("bimanual-profile-run-{}.mcap", std::process::id()));
        let mut options = LogOptions::new(&path);
        options.overwrite = true;
        options.compression = c.parse().unwrap();
        for pair in args.next().iter().flat_map(|r| r.split(',')) {
            let (group, hz) = pair.split_once('=').expect("GROUP=HZ");
            let hz = (hz != "full").then(|| hz.parse().expect("HZ or full"));
            options.rates.set(group, hz).unwrap();
        }
        config.log = Some(options);
        path
    });
    let t = std::time::Instant::now();
    for _ in 0..runs {
        let mut built = build(&robot, &scenario, &config).unwrap();
        built.runner.advance(usize::MAX).unwrap();
        std::hint::black_box(built.runner.summary().samples);
        built.runner.finish_log("complete").unwrap();
    }
    if let Some(path) = log {
        println!("log: {} kB", std::fs::metadata(&path).unwrap().len() / 1024);
        std::fs::remove_file(path).unwrap();
    }
    println!(
        "paper-rmrc {level:?} on {engine}: {:.2} ms per run",
        t.elapsed().as_secs_f64() * 1e3 / runs as f64
    );
}
