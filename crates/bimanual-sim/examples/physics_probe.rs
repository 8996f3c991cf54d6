//! Runs a paper scenario on the Rapier engine and prints the summary and timing:
//! `cargo run --release -p bimanual-sim --example physics_probe -- paper-rmrc velocity [substeps] [noff]`

use bimanual_kinematics::control::Level;
use bimanual_sim::{PhysicsSettings, RapierEngine, RunOptions, Runner, Scenario, Setup, Summary};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map(String::as_str).unwrap_or("paper-rmrc");
    let level = args.get(2).and_then(|s| Level::parse(s)).unwrap_or(Level::Velocity);
    let substeps: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(1);
    let pgs: usize = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(12);
    let feedforward = !args.iter().any(|a| a == "noff");
    let measured = args.iter().any(|a| a == "measured");
    let robot = bimanual_kinematics::humanoid::robot().unwrap();
    let scenario = Scenario::load(name).unwrap();
    let settings = PhysicsSettings {
        substeps,
        pgs_iterations: pgs,
        feedforward,
        ..Default::default()
    };
    // Best of 3 runs: wall time on a shared VM is noisy.
    let mut best = f64::INFINITY;
    let mut last = None;
    for _ in 0..3 {
        let setup = Setup::new(
            &robot,
            &scenario,
            &RunOptions {
                level,
                control_rate_hz: None,
                open_loop: false,
                feedback: measured.then_some(bimanual_kinematics::control::Feedback::Measured),
            },
        )
        .unwrap();
        let t0 = std::time::Instant::now();
        let engine = Box::new(RapierEngine::from_robot(&setup, &robot, settings.clone()).unwrap());
        let mut runner = Runner::new(setup, engine).unwrap();
        if let Err(e) = runner.advance(usize::MAX) {
            println!("ERROR {e}");
        }
        best = best.min(t0.elapsed().as_secs_f64());
        last = Some(runner);
    }
    let runner = last.unwrap();
    let wall = best;
    let rec = runner.record();
    println!(
        "{name} {level:?} substeps={substeps} pgs={pgs} ff={feedforward}: {:.3} s wall for {} samples",
        wall,
        rec.len()
    );
    println!("{}", Summary::of(rec).table());
    let k = rec.len() - 1;
    println!("last wrench_torso L {:?}", &rec.wrench_torso[12 * k..12 * k + 6]);
    println!("last wrench_torso R {:?}", &rec.wrench_torso[12 * k + 6..12 * k + 12]);
}
