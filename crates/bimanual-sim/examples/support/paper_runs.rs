//! What the physics comparison examples share: the paper scenarios over a chosen duration, one
//! Rapier run with adjusted physics settings, and the largest difference between two runs.

use bimanual_kinematics::control::Level;
use bimanual_sim::{PhysicsSettings, RapierEngine, Record, RunOptions, Runner, Scenario, Setup, Summary};

/// The built-in paper scenario `name` with its 10 s motion done in `duration_s` (a string
/// such as "1.5", written into the scenario text).
pub fn paper_scenario(name: &str, duration_s: &str) -> Scenario {
    let text = Scenario::load(name)
        .unwrap()
        .source_text
        .replace("duration_s = 10.0", &format!("duration_s = {duration_s}"));
    Scenario::parse(&text, name).unwrap()
}

/// One whole run of `scenario` at `level` on the Rapier engine, with `options` adjusted by
/// `adjust_options` and the scenario's physics settings by `adjust`.
pub fn run_rapier(
    robot: &bimanual_kinematics::Robot,
    scenario: &Scenario,
    level: Level,
    adjust_options: impl Fn(&mut RunOptions),
    adjust: impl Fn(&mut PhysicsSettings),
) -> (Summary, Record) {
    let mut options = RunOptions::new(level);
    adjust_options(&mut options);
    let setup = Setup::new(robot, scenario, &options).unwrap();
    let mut settings = PhysicsSettings::for_scenario(scenario);
    adjust(&mut settings);
    let engine = RapierEngine::from_robot(&setup, robot, settings).unwrap();
    let mut runner = Runner::new(setup, Box::new(engine)).unwrap();
    runner.advance(usize::MAX).unwrap();
    (runner.summary(), runner.into_record())
}

/// Every joint torque (N·m) and hand wrench (N, N·m) of a run, in one vector.
pub fn torques_and_wrenches(record: &Record) -> Vec<f64> {
    [record.joint_torque.as_slice(), record.wrench_torso.as_slice()].concat()
}

/// The largest absolute difference between two equally long vectors, and the largest
/// magnitude in the first.
pub fn largest_difference(a: &[f64], b: &[f64]) -> (f64, f64) {
    a.iter().zip(b).fold((0.0, 0.0), |(d, s): (f64, f64), (x, y)| {
        (d.max((x - y).abs()), s.max(x.abs()))
    })
}
