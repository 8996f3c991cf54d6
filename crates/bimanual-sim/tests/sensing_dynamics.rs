//! The wrist sensors during a motion, by Newton's second law of the payload and both hands:
//! Σ (arm-on-hand force) = m_p (a_p − g) + Σ m_h (a_h − g), with every acceleration taken from
//! second differences of positions the test computes itself (the payload body's pose; the
//! hands' centres of mass by forward kinematics of the recorded joint angles), not from the
//! engine's own sensor model.

use bimanual_humanoid as humanoid;
use bimanual_kinematics::control::Level;
use bimanual_sim::record::pose_at;
use bimanual_sim::{EngineKind, PhysicsSettings, RunConfig, RunOptions, Scenario, build};
use nalgebra::Vector3;

/// Largest |Σ F_wrist − Newton| (N) over a paper-rmac run with `substeps` Rapier substeps, m g
/// for scale, and the static moment balance's residual at t = 0 (N·m).
fn newton_residual(substeps: usize) -> (f64, f64, f64) {
    let robot = humanoid::robot().unwrap();
    let scenario = Scenario::load("paper-rmac").unwrap();
    let mut config = RunConfig::new(RunOptions::new(Level::Acceleration), EngineKind::Rapier);
    config.physics.substeps = Some(substeps);
    let mut built = build(&robot, &scenario, &config).unwrap();
    built.runner.advance(usize::MAX).unwrap();
    let setup = built.runner.setup().clone();
    let r = built.runner.into_record();
    let dt = setup.control_period_s;
    let g = PhysicsSettings::default().gravity;
    let urdf = bimanual_kinematics::urdf::parse(robot.urdf().unwrap()).unwrap();
    let names = ["left", "right"];
    let hands =
        names.map(|n| bimanual_kinematics::urdf::fixed_subtree_inertial(&urdf, &format!("{n}_ft_sensor")).unwrap());
    let n = setup.chains[0].dof();
    let hand_com = |k: usize, a: usize| -> Vector3<f64> {
        let q = &r.q[(2 * k + a) * n..(2 * k + a + 1) * n];
        let sensor = setup.chains[a]
            .fixed_frame_pose(&format!("{}_ft_sensor", names[a]), q)
            .unwrap()
            .unwrap();
        (sensor * nalgebra::Point3::from(hands[a].com_m)).coords
    };
    let payload = |k: usize| pose_at(&r.payload_actual, k).translation.vector;
    let second = |f: &dyn Fn(usize) -> Vector3<f64>, k: usize| (f(k + 1) - 2.0 * f(k) + f(k - 1)) / (dt * dt);
    let m = setup.scenario.payload.mass_kg;
    // Held still at t = 0 (after the settle): the wrist moments balance the weights about any
    // point, here the payload centre c: Σ [τ_i + (s_i − c) × F_i] = Σ_b (com_b − c) × m_b g,
    // with the sensor origins s_i by forward kinematics.
    let c = payload(0);
    let mut moment = Vector3::zeros();
    let mut weights = Vector3::zeros();
    for (a, hand) in hands.iter().enumerate() {
        let q = &r.q[a * n..(a + 1) * n];
        let s_a = setup.chains[a]
            .fixed_frame_pose(&format!("{}_ft_sensor", names[a]), q)
            .unwrap()
            .unwrap();
        let w = &r.wrench_torso[a * 6..a * 6 + 6];
        let (f, tau) = (Vector3::new(w[0], w[1], w[2]), Vector3::new(w[3], w[4], w[5]));
        moment += tau + (s_a.translation.vector - c).cross(&f);
        weights += (hand_com(0, a) - c).cross(&(g * -hand.mass_kg));
    }
    let static_moment = (moment - weights).norm();
    let mut worst = 0.0f64;
    for k in 2..r.len() - 1 {
        let mut newton = (second(&payload, k) - g) * m;
        let mut measured = Vector3::zeros();
        for (a, hand) in hands.iter().enumerate() {
            newton += (second(&|k| hand_com(k, a), k) - g) * hand.mass_kg;
            let w = &r.wrench_torso[(2 * k + a) * 6..(2 * k + a) * 6 + 3];
            measured += Vector3::new(w[0], w[1], w[2]);
        }
        worst = worst.max((measured - newton).norm());
    }
    (worst, m * g.norm(), static_moment)
}

#[test]
fn wrist_forces_obey_newton_for_payload_and_hands_during_a_motion() {
    let (worst, mg, static_moment) = newton_residual(1);
    // Measured 3.6e-3 N of m g = 98 N: the one-step frame lag of the weld readout (issue 12).
    // (With 2 substeps it is 0.32 N, the known substep error; not asserted here.)
    assert!(
        worst < 1e-2,
        "Σ wrist force misses Newton by {worst:.3e} N (m g = {mg:.1} N)"
    );
    // Measured 7.1e-5 N·m.
    assert!(
        static_moment < 5e-4,
        "wrist moments miss the static balance by {static_moment:.3e} N·m"
    );
}
