//! Rapier's semi-implicit velocity-product terms (Coriolis, centrifugal, gyroscopic) against
//! the explicit-only form (the default), on the three paper scenarios at all three levels, over
//! 10 s and over 1.5 s: tracking error, peak squeeze, internal force and moment, weld opening,
//! and the largest difference between the two in any joint torque (N·m) or hand wrench (N, N·m).
//! `third_party/PATCHES.md`, patches 9 and 10:
//! `cargo run --release -p bimanual-sim --example coriolis_compare`

#[path = "support/paper_runs.rs"]
mod paper_runs;

use bimanual_kinematics::control::Level;
use paper_runs::{largest_difference, paper_scenario, run_rapier, torques_and_wrenches};

fn main() {
    let robot = bimanual_humanoid::robot().unwrap();
    for duration in ["10.0", "1.5"] {
        for name in ["paper-rmpc", "paper-rmrc", "paper-rmac"] {
            for level in [Level::Position, Level::Velocity, Level::Acceleration] {
                let scenario = paper_scenario(name, duration);
                let mut line = format!("{name} {duration}s {level:?}:");
                let mut implicit_values = Vec::new();
                for implicit in [true, false] {
                    let (s, r) = run_rapier(
                        &robot,
                        &scenario,
                        level,
                        |_| {},
                        |p| p.implicit_velocity_terms = implicit,
                    );
                    let i = s.internal.unwrap();
                    let e = s.max_position_error_mm.iter().cloned().fold(0.0, f64::max);
                    line += &format!(
                        " [{}] e={:.5}mm sq={:.4}N fi={:.4}N mi={:.5}Nm weld={:.2e}m",
                        if implicit { "imp" } else { "exp" },
                        e,
                        i.peak_squeeze_n,
                        i.peak_internal_force_n,
                        i.peak_internal_moment_nm,
                        i.max_weld_error_m
                    );
                    let values = torques_and_wrenches(&r);
                    if implicit {
                        implicit_values = values;
                    } else {
                        let (worst, scale) = largest_difference(&implicit_values, &values);
                        line += &format!(" |Δ torque/wrench| max {worst:.3e} (of {scale:.1})");
                    }
                }
                println!("{line}");
            }
        }
    }
}
