//! The changes to Rapier that only make it faster (third_party/PATCHES.md) must not change its
//! results: a 1.5 s paper-rmac run on the Rapier engine, recorded before them
//! (`tests/data/rapier_reference_*.txt`, every 50th sample), is reproduced to 1e-12 (relative to
//! magnitudes above 1) in every joint angle, rate and torque, payload pose entry and hand wrench.
//!
//! Regenerate the reference only on purpose, for a change that is meant to alter the physics:
//! `BIMANUAL_WRITE_RAPIER_REFERENCE=1 cargo test -p bimanual-sim --test rapier_patches`.

use bimanual_humanoid as humanoid;
use bimanual_kinematics::control::Level;
use bimanual_sim::{PhysicsSettings, RapierEngine, RunOptions, Runner, Scenario, Setup};

/// Every recorded number of the run, in a fixed order.
fn run(single_multibody: bool) -> Vec<f64> {
    let robot = humanoid::robot().unwrap();
    let text = Scenario::load("paper-rmac")
        .unwrap()
        .source_text
        .replace("duration_s = 10.0", "duration_s = 1.5");
    let scenario = Scenario::parse(&text, "short").unwrap();
    let setup = Setup::new(&robot, &scenario, &RunOptions::new(Level::Acceleration)).unwrap();
    let settings = PhysicsSettings {
        single_multibody,
        ..PhysicsSettings::for_scenario(&scenario)
    };
    let engine = RapierEngine::from_robot(&setup, &robot, settings).unwrap();
    let mut runner = Runner::new(setup, Box::new(engine)).unwrap();
    runner.advance(usize::MAX).unwrap();
    let r = runner.into_record();
    // Every 50th sample (and the last) of each recorded quantity.
    let n = r.len();
    let mut out = Vec::new();
    for v in [
        &r.q,
        &r.qd,
        &r.payload_actual,
        &r.on_payload,
        &r.wrench_torso,
        &r.joint_torque,
    ] {
        let width = v.len() / n;
        for k in (0..n).filter(|k| k % 50 == 0 || *k == n - 1) {
            out.extend_from_slice(&v[k * width..(k + 1) * width]);
        }
    }
    out
}

fn check(single_multibody: bool, file: &str) {
    let path = format!("{}/tests/data/{file}", env!("CARGO_MANIFEST_DIR"));
    let ours = run(single_multibody);
    if std::env::var_os("BIMANUAL_WRITE_RAPIER_REFERENCE").is_some() {
        let text: Vec<String> = ours.iter().map(|x| format!("{x:e}")).collect();
        std::fs::write(&path, text.join(" ") + "\n").unwrap();
        return;
    }
    let reference: Vec<f64> = std::fs::read_to_string(&path)
        .unwrap()
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    assert_eq!(ours.len(), reference.len());
    let worst = ours
        .iter()
        .zip(&reference)
        .map(|(a, b)| (a - b).abs() / b.abs().max(1.0))
        .fold(0.0f64, f64::max);
    assert!(worst <= 1e-12, "the run moved from its reference by {worst:.3e}");
}

#[test]
fn two_multibodies_reproduce_the_reference() {
    check(false, "rapier_reference_two_multibodies.txt");
}

#[test]
fn one_multibody_reproduces_the_reference() {
    check(true, "rapier_reference_one_multibody.txt");
}
