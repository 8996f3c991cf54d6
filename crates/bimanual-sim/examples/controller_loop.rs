//! The coordinated controller in your own loop, from Rust: build a setup from a robot and a
//! scenario, reset from the measured joints, then step once per control period and send the
//! command to the plant. Here the plant is a first-order lag standing in for a robot's joint
//! servos (each joint closes 20 % of its gap to the command per period).
//!
//! `cargo run --release -p bimanual-sim --example controller_loop`

use bimanual_kinematics::control::Level;
use bimanual_kinematics::coordination::JointState;
use bimanual_sim::{Controller, RunOptions, Scenario, Setup, SimError};

fn main() -> Result<(), SimError> {
    let robot = bimanual_humanoid::robot()?;
    let scenario = Scenario::load("paper-rmrc")?;
    let mut options = RunOptions::new(Level::Velocity);
    options.feedback = Some(bimanual_kinematics::control::Feedback::Measured);
    let setup = Setup::new(&robot, &scenario, &options)?;
    let chains = setup.chains.clone();
    let mut controller = Controller::new(setup)?;

    // The "robot": joint states that lag the command.
    let q0 = controller.setup().q0.clone();
    let mut measured = [JointState::at_rest(&q0[0]), JointState::at_rest(&q0[1])];
    let at_rest = q0.each_ref().map(|q| vec![0.0; q.len()]);
    controller.reset([&q0[0], &q0[1]], [&at_rest[0], &at_rest[1]], 0.0, false, None)?;

    let dt = controller.period_s();
    let steps = (scenario.duration_s() / dt).round() as usize;
    let mut worst_mm: f64 = 0.0;
    for k in 0..steps {
        let t = k as f64 * dt;
        controller.step(t, Some([&measured[0], &measured[1]]))?;
        for (i, state) in measured.iter_mut().enumerate() {
            let command = controller.command(i);
            for j in 0..state.q.len() {
                let dq = 0.2 * (command.q[j] - state.q[j]);
                state.q[j] += dq;
                state.qd[j] = dq / dt;
            }
        }
        // How far the measured hands carry the payload from where it should be.
        let desired = scenario.trajectory.sample(t + dt).pose;
        for (i, state) in measured.iter().enumerate() {
            let hand = chains[i].fk(state.q.as_slice())?;
            let via = controller.grasp().ref_from_payload_via_hand(i, &hand);
            let e = bimanual_kinematics::pose_error(&desired, &via);
            worst_mm = worst_mm.max(1e3 * e.fixed_rows::<3>(0).norm());
        }
    }
    println!("{steps} control periods of {dt} s; worst payload error through the lagging hands: {worst_mm:.3} mm");
    Ok(())
}
