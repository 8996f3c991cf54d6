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

/// Largest |Σ F_wrist − Newton| (N) over a paper-rmac run with `substeps` Rapier substeps per
/// physics step, m g for scale, and the static moment balance's residual at t = 0 (N·m).
///
/// Sample k's wrenches are the averages over the control period (t_{k−1}, t_k], so they balance
/// the momentum gained in it: m (v_k − v_{k−1}) / Δt with v_k = (x_k − x_{k−1}) / Δt, the second
/// difference centred on k − 1.
fn newton_residual(substeps: usize, physics_rate_hz: Option<f64>, duration_s: f64) -> (f64, f64, f64) {
    let robot = humanoid::robot().unwrap();
    let text = Scenario::load("paper-rmac")
        .unwrap()
        .source_text
        .replace("duration_s = 10.0", &format!("duration_s = {duration_s}"));
    let scenario = Scenario::parse(&text, "newton").unwrap();
    let mut config = RunConfig::new(RunOptions::new(Level::Acceleration), EngineKind::Rapier);
    config.physics.substeps = Some(substeps);
    config.physics.physics_rate_hz = physics_rate_hz;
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
    for k in 3..r.len() - 1 {
        let mut newton = (second(&payload, k - 1) - g) * m;
        let mut measured = Vector3::zeros();
        for (a, hand) in hands.iter().enumerate() {
            newton += (second(&|k| hand_com(k, a), k - 1) - g) * hand.mass_kg;
            let w = &r.wrench_torso[(2 * k + a) * 6..(2 * k + a) * 6 + 3];
            measured += Vector3::new(w[0], w[1], w[2]);
        }
        worst = worst.max((measured - newton).norm());
    }
    (worst, m * g.norm(), static_moment)
}

/// Asserts the balance for one physics setting. Measured on paper-rmac over 10 s (1 kHz
/// control), against m g = 98 N: 2.0e-4 N at 1 substep, 2.1e-4 N at 2, 3.4e-5 N at 4, 4.7e-5 N
/// with two physics steps of two substeps per control period; before the sensing summed the
/// substeps' impulses and expressed them where the weld frame was, 3.6e-3 N, 0.32 N and 1.5 N.
/// Over 1.5 s: 0.060 N at 1 substep (6e-4 of m g) and 7.9e-3 N at 4. It falls with the substep
/// length, which points at the integration of the motion rather than at the sensing (not
/// verified further).
fn assert_newton(substeps: usize, physics_rate_hz: Option<f64>, duration_s: f64, bound_n: f64) {
    let (worst, mg, static_moment) = newton_residual(substeps, physics_rate_hz, duration_s);
    assert!(
        worst < bound_n,
        "{duration_s} s, {substeps} substep(s), physics at {physics_rate_hz:?} Hz: Σ wrist force misses Newton by {worst:.3e} N \
         (m g = {mg:.1} N)"
    );
    // Measured ≤ 1.7e-8 N·m.
    assert!(
        static_moment < 1e-7,
        "wrist moments miss the static balance by {static_moment:.3e} N·m"
    );
}

#[test]
fn wrist_forces_obey_newton_during_a_motion_at_one_substep() {
    assert_newton(1, None, 10.0, 1e-3);
}

#[test]
fn wrist_forces_obey_newton_during_a_motion_at_two_substeps() {
    assert_newton(2, None, 10.0, 1e-3);
}

#[test]
fn wrist_forces_obey_newton_during_a_motion_at_four_substeps() {
    assert_newton(4, None, 10.0, 1e-3);
}

#[test]
fn wrist_forces_obey_newton_with_physics_faster_than_control() {
    // Two physics steps of two substeps per control period.
    assert_newton(2, Some(2000.0), 10.0, 1e-3);
}

#[test]
fn wrist_forces_obey_newton_on_the_fast_motion() {
    // The paper's motion over 1.5 s instead of 10 s.
    assert_newton(1, None, 1.5, 0.2);
    assert_newton(4, None, 1.5, 0.2);
}
