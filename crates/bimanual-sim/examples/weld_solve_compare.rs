//! The loop-closing weld solved directly (one exact 6×6 solve per pass, the default) against
//! projected Gauss–Seidel at 8 iterations and 1 stabilization iteration (the default before)
//! and at 256 of each (converged), on the three paper scenarios at all three levels, over 10 s
//! and over 1.5 s: tracking error, internal force and moment, weld opening, and each form's
//! largest difference from the converged Gauss–Seidel in any joint torque (N·m) or hand wrench
//! (N, N·m). With `measured`, RMRC and RMAC close their feedback on the measured joints instead
//! of the commanded ones.
//! `third_party/PATCHES.md`, patch 11:
//! `cargo run --release -p bimanual-sim --example weld_solve_compare [-- measured]`

#[path = "support/paper_runs.rs"]
mod paper_runs;

use bimanual_kinematics::control::{Feedback, Level};
use paper_runs::{largest_difference, paper_scenario, run_rapier, torques_and_wrenches};

fn main() {
    let robot = bimanual_humanoid::robot().unwrap();
    let measured = std::env::args().any(|a| a == "measured");
    // (label, direct, PGS and stabilization iterations); the converged Gauss–Seidel first, as
    // the reference.
    let forms = [("gs256", false, 256, 256), ("gs8", false, 8, 1), ("direct", true, 1, 1)];
    for duration in ["10.0", "1.5"] {
        for name in ["paper-rmpc", "paper-rmrc", "paper-rmac"] {
            for level in [Level::Position, Level::Velocity, Level::Acceleration] {
                let scenario = paper_scenario(name, duration);
                let mut line = format!("{name} {duration}s {level:?}:");
                let mut reference = Vec::new();
                for (label, direct, iterations, stabilization) in forms {
                    let (s, r) = run_rapier(
                        &robot,
                        &scenario,
                        level,
                        |o| {
                            if measured {
                                o.feedback = Some(Feedback::Measured);
                            }
                        },
                        |p| {
                            p.direct_weld_solve = direct;
                            p.pgs_iterations = iterations;
                            p.stabilization_iterations = stabilization;
                        },
                    );
                    let i = s.internal.unwrap();
                    let e = s.max_position_error_mm.iter().cloned().fold(0.0, f64::max);
                    line += &format!(
                        "\n  [{label}] e={e:.5}mm fi={:.5}N (rms {:.5}N) mi={:.5}Nm weld={:.2e}m",
                        i.peak_internal_force_n, i.rms_internal_force_n, i.peak_internal_moment_nm, i.max_weld_error_m
                    );
                    let values = torques_and_wrenches(&r);
                    if reference.is_empty() {
                        reference = values;
                    } else {
                        let (worst, _) = largest_difference(&reference, &values);
                        line += &format!(" |Δ torque/wrench| from gs256 max {worst:.3e}");
                    }
                }
                println!("{line}");
            }
        }
    }
}
