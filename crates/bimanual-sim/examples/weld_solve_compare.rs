//! The loop-closing weld solved directly (one exact 6×6 solve per pass, the default) against
//! projected Gauss–Seidel at 8 iterations and 1 stabilization iteration (the default before)
//! and at 256 of each (converged), on the
//! three paper scenarios at all three levels, over 10 s and over 1.5 s: tracking error, internal
//! force and moment, weld opening, and each form's largest difference from the converged
//! Gauss–Seidel in any joint torque (N·m) or hand wrench (N, N·m). With `measured`, RMRC and
//! RMAC close their feedback on the measured joints instead of the commanded ones.
//! `third_party/PATCHES.md`, patch 11:
//! `cargo run --release -p bimanual-sim --example weld_solve_compare [-- measured]`

use bimanual_kinematics::control::{Feedback, Level};
use bimanual_sim::{PhysicsSettings, RapierEngine, RunOptions, Runner, Scenario, Setup};

fn main() {
    let robot = bimanual_humanoid::robot().unwrap();
    let measured = std::env::args().any(|a| a == "measured");
    // (label, direct, PGS and stabilization iterations); the converged Gauss–Seidel first, as
    // the reference.
    let forms = [("gs256", false, 256, 256), ("gs8", false, 8, 1), ("direct", true, 1, 1)];
    for duration in ["10.0", "1.5"] {
        for name in ["paper-rmpc", "paper-rmrc", "paper-rmac"] {
            for level in [Level::Position, Level::Velocity, Level::Acceleration] {
                let text = Scenario::load(name)
                    .unwrap()
                    .source_text
                    .replace("duration_s = 10.0", &format!("duration_s = {duration}"));
                let scenario = Scenario::parse(&text, "x").unwrap();
                let mut line = format!("{name} {duration}s {level:?}:");
                let mut reference = Vec::new();
                for (label, direct, iterations, stabilization) in forms {
                    let mut options = RunOptions::new(level);
                    if measured {
                        options.feedback = Some(Feedback::Measured);
                    }
                    let setup = Setup::new(&robot, &scenario, &options).unwrap();
                    let settings = PhysicsSettings {
                        direct_weld_solve: direct,
                        pgs_iterations: iterations,
                        stabilization_iterations: stabilization,
                        ..PhysicsSettings::for_scenario(&scenario)
                    };
                    let engine = RapierEngine::from_robot(&setup, &robot, settings).unwrap();
                    let mut runner = Runner::new(setup, Box::new(engine)).unwrap();
                    runner.advance(usize::MAX).unwrap();
                    let s = runner.summary().clone();
                    let r = runner.into_record();
                    let i = s.internal.unwrap();
                    let e = s.max_position_error_mm.iter().cloned().fold(0.0, f64::max);
                    line += &format!(
                        "\n  [{label}] e={e:.5}mm fi={:.5}N (rms {:.5}N) mi={:.5}Nm weld={:.2e}m",
                        i.peak_internal_force_n, i.rms_internal_force_n, i.peak_internal_moment_nm, i.max_weld_error_m
                    );
                    let values = [r.joint_torque.as_slice(), r.wrench_torso.as_slice()].concat();
                    if reference.is_empty() {
                        reference = values;
                    } else {
                        let worst = reference
                            .iter()
                            .zip(&values)
                            .map(|(a, b)| (a - b).abs())
                            .fold(0.0, f64::max);
                        line += &format!(" |Δ torque/wrench| from gs256 max {worst:.3e}");
                    }
                }
                println!("{line}");
            }
        }
    }
}
