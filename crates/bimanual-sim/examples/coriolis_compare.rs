//! Rapier's semi-implicit velocity-product terms (Coriolis, centrifugal, gyroscopic) against
//! the explicit-only form (the default), on the three paper scenarios at all three levels, over
//! 10 s and over 1.5 s: tracking error, peak squeeze, internal force and moment, weld opening,
//! and the largest difference between the two in any joint torque (N·m) or hand wrench (N, N·m).
//! `third_party/PATCHES.md`, patches 9 and 10:
//! `cargo run --release -p bimanual-sim --example coriolis_compare`

use bimanual_kinematics::control::Level;
use bimanual_sim::{PhysicsSettings, RapierEngine, RunOptions, Runner, Scenario, Setup};

fn main() {
    let robot = bimanual_humanoid::robot().unwrap();
    for duration in ["10.0", "1.5"] {
        for name in ["paper-rmpc", "paper-rmrc", "paper-rmac"] {
            for level in [Level::Position, Level::Velocity, Level::Acceleration] {
                let text = Scenario::load(name)
                    .unwrap()
                    .source_text
                    .replace("duration_s = 10.0", &format!("duration_s = {duration}"));
                let scenario = Scenario::parse(&text, "x").unwrap();
                let mut line = format!("{name} {duration}s {level:?}:");
                let mut implicit_values = Vec::new();
                for implicit in [true, false] {
                    let setup = Setup::new(&robot, &scenario, &RunOptions::new(level)).unwrap();
                    let settings = PhysicsSettings {
                        implicit_velocity_terms: implicit,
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
                        " [{}] e={:.5}mm sq={:.4}N fi={:.4}N mi={:.5}Nm weld={:.2e}m",
                        if implicit { "imp" } else { "exp" },
                        e,
                        i.peak_squeeze_n,
                        i.peak_internal_force_n,
                        i.peak_internal_moment_nm,
                        i.max_weld_error_m
                    );
                    let values = [r.joint_torque.as_slice(), r.wrench_torso.as_slice()].concat();
                    if implicit {
                        implicit_values = values;
                    } else {
                        let other = values;
                        let mut worst: f64 = 0.0;
                        let mut scale: f64 = 0.0;
                        for (a, b) in implicit_values.iter().zip(&other) {
                            worst = worst.max((a - b).abs());
                            scale = scale.max(a.abs());
                        }
                        line += &format!(" |Δ torque/wrench| max {worst:.3e} (of {scale:.1})");
                    }
                }
                println!("{line}");
            }
        }
    }
}
