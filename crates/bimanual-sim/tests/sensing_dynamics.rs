//! The wrist sensors during a motion, by Newton's second law of the payload and both hands:
//! Σ (arm-on-hand force) = m_p (a_p − g) + Σ m_h (a_h − g), with every acceleration taken from
//! second differences of positions the test computes itself (the payload body's pose; the
//! hands' centres of mass by forward kinematics of the recorded joint angles), and with every
//! momentum from the recorded joint rates (J(q)·q̇ by this crate's kinematics), not from the
//! engine's own sensor model. And by Euler's law of the same bodies while the hands roll fast.

use bimanual_humanoid as humanoid;
use bimanual_kinematics::control::Level;
use bimanual_sim::record::pose_at;
use bimanual_sim::{EngineKind, PhysicsSettings, RunConfig, RunOptions, Scenario, build};
use nalgebra::Vector3;

/// A finished Rapier run of a scenario, with what the checks below read from it.
struct RapierRun {
    setup: bimanual_sim::Setup,
    r: bimanual_sim::record::Record,
    /// Each hand's mass properties (the URDF's fixed subtree beyond its sensor), sensor frame.
    hands: [bimanual_kinematics::Inertial; 2],
}

const ARMS: [&str; 2] = ["left", "right"];

impl RapierRun {
    fn new(text: &str, config: &RunConfig) -> RapierRun {
        let robot = humanoid::robot().unwrap();
        let scenario = Scenario::parse(text, "dynamics").unwrap();
        let mut built = build(&robot, &scenario, config).unwrap();
        built.runner.advance(usize::MAX).unwrap();
        let setup = built.runner.setup().clone();
        let urdf = bimanual_kinematics::urdf::parse(robot.urdf().unwrap()).unwrap();
        let hands =
            ARMS.map(|n| bimanual_kinematics::urdf::fixed_subtree_inertial(&urdf, &format!("{n}_ft_sensor")).unwrap());
        RapierRun {
            setup,
            r: built.runner.into_record(),
            hands,
        }
    }

    /// Arm `a`'s sensor frame at sample `k`, by forward kinematics of the recorded angles.
    fn sensor(&self, k: usize, a: usize) -> bimanual_kinematics::Pose {
        let n = self.setup.chains[0].dof();
        let q = &self.r.q[(2 * k + a) * n..(2 * k + a + 1) * n];
        self.setup.chains[a]
            .fixed_frame_pose(&format!("{}_ft_sensor", ARMS[a]), q)
            .unwrap()
            .unwrap()
    }

    /// Arm `a`'s sensor-frame twist at sample `k`: (velocity of the sensor origin, angular
    /// velocity), torso axes, as J(q)·q̇ of the recorded (end-of-period) joint angles and rates.
    fn sensor_twist(&self, k: usize, a: usize) -> (Vector3<f64>, Vector3<f64>) {
        let n = self.setup.chains[0].dof();
        let at = (2 * k + a) * n..(2 * k + a + 1) * n;
        let (q, qd) = (&self.r.q[at.clone()], &self.r.qd[at]);
        let mut j = nalgebra::Matrix6xX::<f64>::zeros(n);
        self.setup.chains[a]
            .frame_jacobian_into(&format!("{}_ft_sensor", ARMS[a]), q, &mut j)
            .unwrap()
            .unwrap();
        let twist = j * nalgebra::DVector::from_column_slice(qd);
        (
            twist.fixed_rows::<3>(0).into_owned(),
            twist.fixed_rows::<3>(3).into_owned(),
        )
    }

    /// Arm `a`'s wrist wrench at sample `k` (torso axes, moment about the sensor origin).
    fn wrist(&self, k: usize, a: usize) -> (Vector3<f64>, Vector3<f64>) {
        let w = &self.r.wrench_torso[(2 * k + a) * 6..(2 * k + a) * 6 + 6];
        (Vector3::new(w[0], w[1], w[2]), Vector3::new(w[3], w[4], w[5]))
    }
}

/// Largest |Σ F_wrist − Newton| (N) over a paper-rmac run with `substeps` Rapier substeps per
/// physics step, m g for scale, and the static moment balance's residual at t = 0 (N·m).
///
/// Sample k's wrenches are the averages over the control period (t_{k−1}, t_k], so they balance
/// the momentum gained in it: m (v_k − v_{k−1}) / Δt with v_k = (x_k − x_{k−1}) / Δt, the second
/// difference centred on k − 1.
fn newton_residual(substeps: usize, physics_rate_hz: Option<f64>, duration_s: f64) -> (f64, f64, f64, f64) {
    let text = Scenario::load("paper-rmac")
        .unwrap()
        .source_text
        .replace("duration_s = 10.0", &format!("duration_s = {duration_s}"));
    let mut config = RunConfig::new(RunOptions::new(Level::Acceleration), EngineKind::Rapier);
    config.physics.substeps = Some(substeps);
    config.physics.physics_rate_hz = physics_rate_hz;
    let run = RapierRun::new(&text, &config);
    let (worst, mg, static_moment) = force_residual(&run);
    (worst, momentum_residual(&run), mg, static_moment)
}

/// [`newton_residual`] of a finished run.
fn force_residual(run: &RapierRun) -> (f64, f64, f64) {
    let (setup, r, hands) = (&run.setup, &run.r, &run.hands);
    let dt = setup.control_period_s;
    let g = PhysicsSettings::default().gravity;
    let hand_com =
        |k: usize, a: usize| -> Vector3<f64> { (run.sensor(k, a) * nalgebra::Point3::from(hands[a].com_m)).coords };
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
        let (f, tau) = run.wrist(0, a);
        moment += tau + (run.sensor(0, a).translation.vector - c).cross(&f);
        weights += (hand_com(0, a) - c).cross(&(g * -hand.mass_kg));
    }
    let static_moment = (moment - weights).norm();
    let mut worst = 0.0f64;
    for k in 3..r.len() - 1 {
        let mut newton = (second(&payload, k - 1) - g) * m;
        let mut measured = Vector3::zeros();
        for (a, hand) in hands.iter().enumerate() {
            newton += (second(&|k| hand_com(k, a), k - 1) - g) * hand.mass_kg;
            measured += run.wrist(k, a).0;
        }
        worst = worst.max((measured - newton).norm());
    }
    (worst, m * g.norm(), static_moment)
}

/// Largest |Σ F_wrist − Newton| (N) of a finished run with every body's momentum from the
/// recorded end-of-period joint rates (J(q)·q̇ of each arm's sensor frame; the payload rides on
/// the left-side hand, a link of that arm's multibody): sample k's wrenches, the averages over
/// the period ending at t_k, balance m (v_k − v_{k−1}) / Δt − m g summed over payload and hands.
/// The momenta at the period's ends make this exact at any substep count, where velocities from
/// positions (`force_residual`) are each physics step's mean over its substeps.
fn momentum_residual(run: &RapierRun) -> f64 {
    let (setup, r, hands) = (&run.setup, &run.r, &run.hands);
    let dt = setup.control_period_s;
    let g = PhysicsSettings::default().gravity;
    let m = setup.scenario.payload.mass_kg;
    let at = |k: usize, a: usize, point: Vector3<f64>| {
        let (v, w) = run.sensor_twist(k, a);
        v + w.cross(&(point - run.sensor(k, a).translation.vector))
    };
    let hand_com =
        |k: usize, a: usize| -> Vector3<f64> { (run.sensor(k, a) * nalgebra::Point3::from(hands[a].com_m)).coords };
    let payload_velocity = |k: usize| at(k, 0, pose_at(&r.payload_actual, k).translation.vector);
    let mut worst = 0.0f64;
    for k in 2..r.len() {
        let mut newton = ((payload_velocity(k) - payload_velocity(k - 1)) / dt - g) * m;
        let mut measured = Vector3::zeros();
        for (a, hand) in hands.iter().enumerate() {
            let v = |k| at(k, a, hand_com(k, a));
            newton += ((v(k) - v(k - 1)) / dt - g) * hand.mass_kg;
            measured += run.wrist(k, a).0;
        }
        worst = worst.max((measured - newton).norm());
    }
    worst
}

/// Asserts the balance for one physics setting: by momenta (`momentum_residual`) within
/// `bound_n`, and by positions (`force_residual`) within `position_bound_n`.
///
/// Measured on paper-rmac, against m g = 98 N, by momenta: at most 1.2e-12 N over 10 s at 1, 2
/// and 4 substeps and with two physics steps of two substeps per control period, 7.0e-12 N over
/// 1.5 s at 1 and 4 substeps (rounding: the sum balances exactly). By positions over 10 s: 9.3e-6,
/// 2.1e-4, 2.8e-4 and 7.9e-5 N; over 1.5 s 2.8e-3 and 2.2e-2 N: velocities from positions are
/// the mean over a physics step's substeps, (n − 1)/(2n) of a step behind its end, so they
/// miss by m·jerk·h·(n − 1)/(2n). Until Rapier patch 15 the carrying hand's reading lagged
/// instead (its link's velocities were the last substep's start's): 2.0e-4 N over 10 s and
/// 0.060 N over 1.5 s at 1 substep, by positions. Before the sensing summed the substeps'
/// impulses and expressed them where the weld frame was, 3.6e-3 N, 0.32 N and 1.5 N.
fn assert_newton(substeps: usize, physics_rate_hz: Option<f64>, duration_s: f64, bound_n: f64, position_bound_n: f64) {
    let (by_positions, by_momenta, mg, static_moment) = newton_residual(substeps, physics_rate_hz, duration_s);
    let what = format!("{duration_s} s, {substeps} substep(s), physics at {physics_rate_hz:?} Hz (m g = {mg:.1} N)");
    assert!(
        by_momenta < bound_n,
        "{what}: Σ wrist force misses Newton by {by_momenta:.3e} N (momenta)"
    );
    assert!(
        by_positions < position_bound_n,
        "{what}: Σ wrist force misses Newton by {by_positions:.3e} N (positions)"
    );
    // Measured ≤ 1.4e-11 N·m (1.7e-8 N·m with the weld by 8 Gauss–Seidel iterations).
    assert!(
        static_moment < 1e-9,
        "wrist moments miss the static balance by {static_moment:.3e} N·m"
    );
}

#[test]
fn wrist_forces_obey_newton_during_a_motion_at_one_substep() {
    assert_newton(1, None, 10.0, 1e-10, 5e-5);
}

#[test]
fn wrist_forces_obey_newton_during_a_motion_at_two_substeps() {
    assert_newton(2, None, 10.0, 1e-10, 1e-3);
}

#[test]
fn wrist_forces_obey_newton_during_a_motion_at_four_substeps() {
    assert_newton(4, None, 10.0, 1e-10, 1e-3);
}

#[test]
fn wrist_forces_obey_newton_with_physics_faster_than_control() {
    // Two physics steps of two substeps per control period.
    assert_newton(2, Some(2000.0), 10.0, 1e-10, 5e-4);
}

#[test]
fn wrist_forces_obey_newton_on_the_fast_motion() {
    // The paper's motion over 1.5 s instead of 10 s.
    assert_newton(1, None, 1.5, 1e-10, 1e-2);
    assert_newton(4, None, 1.5, 1e-10, 0.1);
}

/// Largest |Σ M_wrist − Euler| (N·m) about the torso origin over a run of `scenario`: the
/// wrists' moments (each about its sensor origin, moved to the origin) against the rate of
/// change of the angular momentum of payload and hands, less their weights' moment. Every
/// body's momentum comes from its own poses (the payload body's; the hands' sensor frames by
/// forward kinematics of the recorded joint angles): H = R I Rᵀ ω + c × m v, with
/// ω = log(R_k R_{k−1}ᵀ)/Δt and v = (c_k − c_{k−1})/Δt, the end-of-period velocities of the
/// engine's symplectic Euler. Also returns the largest |Σ M_wrist| for scale and the largest
/// hand angular acceleration (rad/s²).
fn euler_residual(run: &RapierRun) -> (f64, f64, f64) {
    use bimanual_kinematics::se3::so3_log;
    use nalgebra::{Matrix3, Rotation3};
    let (setup, r, hands) = (&run.setup, &run.r, &run.hands);
    let dt = setup.control_period_s;
    let g = PhysicsSettings::default().gravity;
    // Body b at sample k: centre of mass, rotation, mass and inertia about the centre (body
    // axes). Bodies 0 and 1 are the hands, 2 the payload.
    let payload = &setup.scenario.payload;
    let body = |k: usize, b: usize| -> (Vector3<f64>, Rotation3<f64>, f64, Matrix3<f64>) {
        if b < 2 {
            let s = run.sensor(k, b);
            let com = (s * nalgebra::Point3::from(hands[b].com_m)).coords;
            (com, s.rotation, hands[b].mass_kg, hands[b].inertia_kg_m2)
        } else {
            let p = pose_at(&r.payload_actual, k);
            (p.translation.vector, p.rotation, payload.mass_kg, payload.inertia_kg_m2)
        }
    };
    let omega = |k: usize, b: usize| {
        let (_, r1, _, _) = body(k, b);
        let (_, r0, _, _) = body(k - 1, b);
        so3_log(&(r1 * r0.inverse())) / dt
    };
    let momentum = |k: usize, b: usize| -> Vector3<f64> {
        let (c1, r1, m, inertia) = body(k, b);
        let (c0, _, _, _) = body(k - 1, b);
        let v = (c1 - c0) / dt;
        r1 * inertia * r1.inverse() * omega(k, b) + c1.cross(&(v * m))
    };
    let (mut worst, mut scale, mut fastest) = (0.0f64, 0.0f64, 0.0f64);
    for k in 3..r.len() {
        let mut measured = Vector3::zeros();
        for a in 0..2 {
            let (f, tau) = run.wrist(k, a);
            measured += tau + run.sensor(k, a).translation.vector.cross(&f);
            fastest = fastest.max(((omega(k, a) - omega(k - 1, a)) / dt).norm());
        }
        let mut euler = Vector3::zeros();
        for b in 0..3 {
            let (c, _, m, _) = body(k, b);
            euler += (momentum(k, b) - momentum(k - 1, b)) / dt - c.cross(&(g * m));
        }
        worst = worst.max((measured - euler).norm());
        scale = scale.max(measured.norm());
    }
    (worst, scale, fastest)
}

/// The paper-rmac scenario turned into a 1 s motion to `end` (its TOML inline table).
fn fast_turn(end: &str) -> RapierRun {
    let text = Scenario::load("paper-rmac")
        .unwrap()
        .source_text
        .replace("duration_s = 10.0", "duration_s = 1.0")
        .replace(
            "end = { position_mm = [800, 200, 0], euler_xyz_deg = [5, 10, 15] }",
            &format!("end = {end}"),
        );
    let config = RunConfig::new(RunOptions::new(Level::Acceleration), EngineKind::Rapier);
    RapierRun::new(&text, &config)
}

#[test]
fn wrist_moments_obey_euler_while_the_hands_roll_fast() {
    // The payload turns 90° about the axis through both grasps in 1 s, so the hands roll about
    // their own axes at up to ~9 rad/s² and their rotational inertia shows in the wrist torques.
    let run = fast_turn("{ position_mm = [600, 0, 0], euler_xyz_deg = [0, 90, 0] }");
    let (worst, scale, fastest) = euler_residual(&run);
    // Measured: 1.33e-4 N·m of up to 71 N·m, hands at up to 9.07 rad/s² (1.45e-3 N·m before
    // Rapier patch 15 gave the links their end-of-step velocities). Leaving out the
    // hands' angular acceleration gives 1.9e-2 N·m; the lever arm of their centre velocity
    // taken as hand centre + link centre instead of their difference, 13 N·m.
    assert!(fastest > 5.0, "the hands turn at only {fastest} rad/s²");
    assert!(
        worst < 5e-4,
        "Σ wrist moment misses Euler by {worst:.3e} N·m (up to {scale:.3e} N·m)"
    );
}

#[test]
fn wrist_wrenches_obey_newton_and_euler_while_the_hands_swing_fast() {
    // The payload turns 30° about its forward axis in 1 s, like a steering wheel: the hands
    // swing about an axis across their own, so the offset of each hand's centre of mass from
    // its link's shows in its velocity and acceleration.
    let run = fast_turn("{ position_mm = [600, 0, 0], euler_xyz_deg = [30, 0, 0] }");
    let (force, mg, _) = force_residual(&run);
    let (moment, scale, fastest) = euler_residual(&run);
    // Measured: 2.0e-3 N of m g = 98 N (2.97e-3 N with the weld by 8 Gauss–Seidel iterations),
    // 8.9e-4 N·m of up to 71 N·m (4.6e-3 N·m before Rapier patch 15), hands at up to 3.0 rad/s². The lever arm's sign flipped in the
    // hand's centre velocity gives 7.7e-2 N·m (its force errors cancel between the two hands,
    // which swing oppositely).
    assert!(fastest > 2.0, "the hands turn at only {fastest} rad/s²");
    assert!(
        force < 6e-3,
        "Σ wrist force misses Newton by {force:.3e} N (m g = {mg:.1} N)"
    );
    assert!(
        moment < 3e-3,
        "Σ wrist moment misses Euler by {moment:.3e} N·m (up to {scale:.3e} N·m)"
    );
}

#[test]
fn the_recorded_hands_are_the_forward_kinematics_of_the_recorded_joints() {
    // On Rapier the record's hands come from the simulated last links, not from a second FK
    // pass; they must be what FK of the recorded angles gives (rounding only).
    let run = fast_turn("{ position_mm = [600, 0, 0], euler_xyz_deg = [0, 90, 0] }");
    let n = run.setup.chains[0].dof();
    let samples = run.r.time_s.len();
    let mut worst = (0.0f64, 0.0f64);
    for k in 0..samples {
        for a in 0..2 {
            let q = &run.r.q[(2 * k + a) * n..(2 * k + a + 1) * n];
            let hand = run.setup.chains[a].fk(q).unwrap();
            let by_fk = hand * run.setup.grasp.payload_from_hand[a].inverse();
            let recorded = pose_at(&run.r.payload_by_arm, 2 * k + a);
            // Entrywise: the angle of a near-identity rotation (an arccos) resolves only 1e-8.
            let dr = (recorded.rotation.matrix() - by_fk.rotation.matrix()).amax();
            worst.0 = worst
                .0
                .max((recorded.translation.vector - by_fk.translation.vector).norm());
            worst.1 = worst.1.max(dr);
        }
    }
    // Measured: 9.5e-16 m and 1.3e-15 in the rotation entries over the 1 s fast turn.
    assert!(
        worst.0 < 1e-12 && worst.1 < 1e-12,
        "recorded hands differ from FK of the recorded joints by {:.3e} m, {:.3e} (rotation entries) over {samples} samples",
        worst.0,
        worst.1
    );
}
