//! The three paper scenarios at all three levels on the ideal kinematic engine.

use bimanual_humanoid as humanoid;
use bimanual_kinematics::control::Level;
use bimanual_sim::{KinematicEngine, RunOptions, Runner, Scenario, Setup, Summary};

fn run(name: &str, level: Level, open_loop: bool) -> Summary {
    let robot = humanoid::robot().unwrap();
    let scenario = Scenario::load(name).unwrap();
    let setup = Setup::new(
        &robot,
        &scenario,
        &RunOptions {
            open_loop,
            ..RunOptions::new(level)
        },
    )
    .unwrap();
    let engine = Box::new(KinematicEngine::new([&setup.q0[0], &setup.q0[1]]));
    let mut runner = Runner::new(setup, engine).unwrap();
    while !runner.is_done() {
        runner.advance(1000).unwrap();
    }
    let s = Summary::of(runner.record());
    eprintln!("{name} {level:?} open_loop={open_loop}\n{}", s.table());
    s
}

#[test]
fn all_levels_track_all_scenarios() {
    for name in ["paper-rmpc", "paper-rmrc", "paper-rmac"] {
        for level in [Level::Position, Level::Velocity, Level::Acceleration] {
            let s = run(name, level, false);
            let max_mm = s.max_position_error_mm.iter().cloned().fold(0.0, f64::max);
            let max_deg = s.max_euler_xyz_error_deg.iter().cloned().fold(0.0, f64::max);
            // Measured over the nine cases: ≤ 1.3e-7 mm and ≤ 7.1e-9° (docs/results.md). Euler's
            // rule instead of the midpoint rule gives ~1e-4 mm, three orders above the bound.
            let (tol_mm, tol_deg) = (5e-7, 3e-8);
            assert!(max_mm <= tol_mm, "{name} {level:?}: {max_mm} mm");
            assert!(max_deg <= tol_deg, "{name} {level:?}: {max_deg} deg");
            assert!(
                s.max_residual_mm <= 5e-7, // measured ≤ 1.1e-7 mm
                "{name} {level:?}: residual {} mm",
                s.max_residual_mm
            );
            assert_eq!(s.velocity_saturated_steps, [0, 0]);
            assert_eq!(s.position_saturated_steps, [0, 0]);
        }
    }
}

#[test]
fn open_loop_resolution_drifts() {
    // The paper's pure resolution (no feedback, Euler integration) accumulates integration
    // error; feedback removes it. The drift is reported in docs/results.md.
    for (name, level) in [("paper-rmrc", Level::Velocity), ("paper-rmac", Level::Acceleration)] {
        let open = run(name, level, true);
        let closed = run(name, level, false);
        let max = |s: &Summary| s.max_position_error_mm.iter().cloned().fold(0.0, f64::max);
        assert!(
            max(&open) > 100.0 * max(&closed),
            "{name}: open {} vs closed {}",
            max(&open),
            max(&closed)
        );
    }
}
