//! The wrist sensor model against Newton–Euler computed independently: one arm waving its hand
//! along a smooth joint trajectory, no payload. The model gets the hand's motion from the
//! Jacobian and its bias acceleration; the reference differentiates the hand's pose from FK.

mod common;

use bimanual_humanoid as humanoid;
use bimanual_kinematics::mechanics::{BodyMotion, wrist_wrench};
use bimanual_kinematics::se3::so3_log;
use bimanual_kinematics::{Chain, Inertial, JacobianFrame, Pose};
use common::*;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3, Vector6};

const G: Vector3<f64> = Vector3::new(0.0, 0.0, -9.81);
const SENSOR: &str = "left_ft_sensor";

/// A smooth wave of all seven joints about the middle of their range: q, q̇, q̈ at time t.
fn wave(arm: &Chain, t: f64) -> [SVector<f64, 7>; 3] {
    let centre = arm.limit_centre();
    let (mut q, mut qd, mut qdd) = (SVector::zeros(), SVector::zeros(), SVector::zeros());
    for j in 0..7 {
        let (amp, w, phase) = (0.4 - 0.03 * j as f64, 2.0 + 0.7 * j as f64, 0.5 * j as f64);
        let s = (w * t + phase).sin();
        let c = (w * t + phase).cos();
        q[j] = centre[j] + amp * s;
        qd[j] = amp * w * c;
        qdd[j] = -amp * w * w * s;
    }
    [q, qd, qdd]
}

fn sensor_pose(arm: &Chain, t: f64) -> Pose {
    arm.fixed_frame_pose(SENSOR, wave(arm, t)[0].as_slice())
        .unwrap()
        .unwrap()
}

/// Reference, from poses only: the hand's centre of mass and its angular momentum about it.
fn com(arm: &Chain, hand: &Inertial, t: f64) -> Vector3<f64> {
    (sensor_pose(arm, t) * nalgebra::Point3::from(hand.com_m)).coords
}

fn angular_momentum(arm: &Chain, hand: &Inertial, t: f64, h: f64) -> Vector3<f64> {
    let (before, after) = (sensor_pose(arm, t - h), sensor_pose(arm, t + h));
    let w = so3_log(&(after.rotation * before.rotation.inverse())) / (2.0 * h);
    let r: Matrix3<f64> = *sensor_pose(arm, t).rotation.matrix();
    r * hand.inertia_kg_m2 * r.transpose() * w
}

/// The wrench the arm exerts on the hand at the sensor, by finite differences of FK.
fn reference(arm: &Chain, hand: &Inertial, t: f64) -> Vector6<f64> {
    let h = 1e-3;
    let a = (com(arm, hand, t + h) - 2.0 * com(arm, hand, t) + com(arm, hand, t - h)) / (h * h);
    let f = hand.mass_kg * (a - G);
    let l_dot = (angular_momentum(arm, hand, t + h, 1e-4) - angular_momentum(arm, hand, t - h, 1e-4)) / (2.0 * h);
    let m = l_dot + (com(arm, hand, t) - sensor_pose(arm, t).translation.vector).cross(&f);
    Vector6::new(f.x, f.y, f.z, m.x, m.y, m.z)
}

/// The model's input: the hand's motion from J q̇ and J q̈ + J̇ q̇ at the tool, carried to the
/// hand's centre of mass.
fn modelled(arm: &Chain, hand: &Inertial, t: f64) -> Vector6<f64> {
    let [q, qd, qdd] = wave(arm, t);
    let mut j = SMatrix::<f64, 6, 7>::zeros();
    let tool = arm.jacobian_into(q.as_slice(), JacobianFrame::Base, &mut j).unwrap();
    let (bias, _) = arm.bias_acceleration(q.as_slice(), qd.as_slice()).unwrap();
    let (twist, acc) = (j * qd, j * qdd + bias);
    let sensor = arm.fixed_frame_pose(SENSOR, q.as_slice()).unwrap().unwrap();
    let r = (sensor * nalgebra::Point3::from(hand.com_m)).coords - tool.translation.vector;
    let w = twist.fixed_rows::<3>(3).into_owned();
    let alpha = acc.fixed_rows::<3>(3).into_owned();
    let a = acc.fixed_rows::<3>(0) + alpha.cross(&r) + w.cross(&w.cross(&r));
    let motion = BodyMotion { a, w, alpha };
    wrist_wrench(hand, &sensor, &motion, &Vector6::zeros(), &tool.translation.vector, &G)
}

#[test]
fn a_waving_hand_reads_its_own_newton_euler_at_the_wrist() {
    let robot = humanoid::robot().unwrap();
    let arm = humanoid_arm("left");
    let urdf = bimanual_kinematics::urdf::parse(robot.urdf().unwrap()).unwrap();
    let hand = bimanual_kinematics::urdf::fixed_subtree_inertial(&urdf, SENSOR).unwrap();
    assert!(hand.mass_kg > 0.5, "the hand has mass: {}", hand.mass_kg);
    let (mut worst_f, mut worst_m, mut peak_a) = (0.0f64, 0.0f64, 0.0f64);
    for k in 0..100 {
        let t = 0.02 * k as f64;
        let (model, reference) = (modelled(&arm, &hand, t), reference(&arm, &hand, t));
        worst_f = worst_f.max((model.fixed_rows::<3>(0) - reference.fixed_rows::<3>(0)).norm());
        worst_m = worst_m.max((model.fixed_rows::<3>(3) - reference.fixed_rows::<3>(3)).norm());
        peak_a = peak_a.max((reference.fixed_rows::<3>(0) / hand.mass_kg + G).norm());
    }
    // The wave is vigorous (the hand accelerates at up to 6 m/s²), so a wrong momentum term
    // is far outside the tolerance.
    assert!(peak_a > 4.0, "peak hand acceleration {peak_a} m/s²");
    // Measured: 1.9e-5 N and 1.1e-6 N·m (finite-difference truncation of the reference).
    // With the hand's momentum term tripled the force is off by 12 N; with only its rotational
    // part tripled, the moment by 0.037 N·m.
    assert!(worst_f < 6e-5, "force off by {worst_f} N");
    assert!(worst_m < 4e-6, "moment off by {worst_m} N·m");
}

#[test]
fn at_rest_the_feedforward_carries_the_arms_and_half_the_payload_each() {
    use bimanual_kinematics::control::ArmCommand;
    use bimanual_kinematics::dynamics::DynamicsWork;
    use bimanual_kinematics::mechanics::feedforward_torques;
    use bimanual_kinematics::wrench::GraspGeometry;

    let arms = [humanoid_arm("left"), humanoid_arm("right")];
    let q: [SVector<f64, 7>; 2] = [0, 1].map(|i| SVector::from_column_slice(&arms[i].limit_centre()));
    let hands = [0, 1].map(|i| arms[i].fk(q[i].as_slice()).unwrap());
    let centre = 0.5 * (hands[0].translation.vector + hands[1].translation.vector);
    let payload = bimanual_kinematics::se3::translation(centre.x, centre.y, centre.z);
    let payload_from_hand = hands.map(|h| payload.inverse() * h);
    let geometry = GraspGeometry::new(&payload_from_hand);
    let still = q.map(|q| ArmCommand {
        q,
        qd: SVector::zeros(),
        qdd: SVector::zeros(),
    });
    let (mass, inertia) = (4.0, Matrix3::from_diagonal(&Vector3::new(0.02, 0.03, 0.04)));
    let [mut w0, mut w1] = [DynamicsWork::new(7), DynamicsWork::new(7)];
    let mut tau = [SVector::<f64, 7>::zeros(); 2];
    feedforward_torques(
        [(&arms[0], &mut w0), (&arms[1], &mut w1)],
        &payload_from_hand,
        &geometry,
        mass,
        &inertia,
        [still[0].view(), still[1].view()],
        &G,
        {
            let [a, b] = &mut tau;
            [a.as_mut_slice(), b.as_mut_slice()]
        },
    )
    .unwrap();
    // Independently: what is left after each arm's own gravity torques is Jᵀ s_i for the wrench
    // s_i its hand applies; the two together hold the payload's weight about its centre.
    let total = hands_wrench_about(&arms, &still, &tau, &hands, &centre);
    let weight = Vector6::new(0.0, 0.0, mass * 9.81, 0.0, 0.0, 0.0);
    assert!((total - weight).amax() < 1e-9, "{total} vs {weight}");
}

/// The payload pose through arm `i`'s hand at time t of the wave, from FK alone.
fn carried(arm: &Chain, payload_from_hand: &Pose, t: f64) -> Pose {
    arm.fk(wave(arm, t)[0].as_slice()).unwrap() * payload_from_hand.inverse()
}

#[test]
fn the_payload_motion_of_two_waving_hands_matches_finite_differences_of_their_fk() {
    use bimanual_kinematics::control::ArmCommand;
    use bimanual_kinematics::mechanics::payload_motion;

    let arms = [humanoid_arm("left"), humanoid_arm("right")];
    // Each hand holds "its" payload 0.1–0.2 m away, turned: lever arms and rotations matter.
    let payload_from_hand = [
        bimanual_kinematics::se3::pose(
            bimanual_kinematics::se3::from_euler_xyz(0.3, -0.2, 0.1),
            Vector3::new(0.05, 0.2, -0.1),
        ),
        bimanual_kinematics::se3::pose(
            bimanual_kinematics::se3::from_euler_xyz(-0.4, 0.1, 0.6),
            Vector3::new(-0.1, -0.15, 0.05),
        ),
    ];
    let (mut worst_a, mut worst_w, mut worst_al) = (0.0f64, 0.0f64, 0.0f64);
    for k in 0..40 {
        let t = 0.05 * k as f64 + 0.01;
        let commands = [0, 1].map(|i| {
            let [q, qd, qdd] = wave(&arms[i], t);
            ArmCommand { q, qd, qdd }
        });
        let (pose, m) = payload_motion(
            [&arms[0], &arms[1]],
            &payload_from_hand,
            [commands[0].view(), commands[1].view()],
        )
        .unwrap();
        assert!(bimanual_kinematics::pose_error(&carried(&arms[0], &payload_from_hand[0], t), &pose).norm() < 1e-15);
        // Reference: central differences of each arm's carried payload, averaged.
        let h = 1e-3;
        let (mut a, mut w, mut al) = (Vector3::zeros(), Vector3::zeros(), Vector3::zeros());
        for i in 0..2 {
            let p = |t: f64| carried(&arms[i], &payload_from_hand[i], t);
            let omega = |t: f64| {
                let e = 1e-5;
                so3_log(&(p(t + e).rotation * p(t - e).rotation.inverse())) / (2.0 * e)
            };
            let x = |t: f64| p(t).translation.vector;
            a += 0.5 * (x(t + h) - 2.0 * x(t) + x(t - h)) / (h * h);
            w += 0.5 * omega(t);
            al += 0.5 * (omega(t + h) - omega(t - h)) / (2.0 * h);
        }
        worst_a = worst_a.max((m.a - a).norm());
        worst_w = worst_w.max((m.w - w).norm());
        worst_al = worst_al.max((m.alpha - al).norm());
    }
    // Measured: 2.5e-5 m/s², 1.5e-9 rad/s, 1.2e-4 rad/s² (the finite differences' truncation
    // error; the accelerations themselves are several m/s² and rad/s²).
    assert!(worst_a < 1e-4, "acceleration off by {worst_a} m/s²");
    assert!(worst_w < 6e-9, "angular velocity off by {worst_w} rad/s");
    assert!(worst_al < 5e-4, "angular acceleration off by {worst_al} rad/s²");
}

#[test]
fn momentum_rate_and_the_static_wrist_wrench_in_closed_form() {
    use bimanual_kinematics::mechanics::momentum_rate;
    // I = diag(1, 2, 3), ω = (1, 1, 0): ω × Iω = (1, 1, 0) × (1, 2, 0) = (0, 0, 1).
    let inertia = Matrix3::from_diagonal(&Vector3::new(1.0, 2.0, 3.0));
    let motion = BodyMotion {
        a: Vector3::new(1.0, 2.0, 3.0),
        w: Vector3::new(1.0, 1.0, 0.0),
        alpha: Vector3::new(0.5, 0.0, 0.0),
    };
    let r = momentum_rate(2.0, &inertia, &motion);
    assert_eq!(r, Vector6::new(2.0, 4.0, 6.0, 0.5, 0.0, 1.0));

    // A hand of 2.5 kg at rest, its centre 0.1 m beyond the sensor along x, holding a payload
    // that pulls down on it with 30 N at 0.2 m: the arm carries both.
    let hand = Inertial {
        mass_kg: 2.5,
        com_m: Vector3::new(0.1, 0.0, 0.0),
        inertia_kg_m2: Matrix3::from_diagonal(&Vector3::new(0.01, 0.01, 0.01)),
    };
    let sensor = Pose::identity();
    let on_hand = Vector6::new(0.0, 0.0, -30.0, 0.0, 0.0, 0.0);
    let at = Vector3::new(0.2, 0.0, 0.0);
    let w = wrist_wrench(&hand, &sensor, &BodyMotion::default(), &on_hand, &at, &G);
    let up = 30.0 + 2.5 * 9.81;
    // Force: up; moment about the sensor: r × f of what it carries, +y for loads along +x.
    let want = Vector6::new(0.0, 0.0, up, 0.0, -(0.2 * 30.0 + 0.1 * 2.5 * 9.81), 0.0);
    assert!((w - want).norm() < 1e-12, "{w} vs {want}");
}

/// Both arms waving at time `t`, holding a payload at the hands' midpoint turned well away from
/// the torso axes (a wrong rotation of its inertia into torso axes changes the moment it needs).
struct TurnedGrasp {
    commands: [bimanual_kinematics::control::ArmCommand<7>; 2],
    hands: [Pose; 2],
    centre: Vector3<f64>,
    payload: Pose,
    payload_from_hand: [Pose; 2],
    geometry: bimanual_kinematics::wrench::GraspGeometry,
}

impl TurnedGrasp {
    fn at(arms: &[Chain; 2], t: f64) -> TurnedGrasp {
        let commands = [0, 1].map(|i| {
            let [q, qd, qdd] = wave(&arms[i], t);
            bimanual_kinematics::control::ArmCommand { q, qd, qdd }
        });
        let hands = [0, 1].map(|i| arms[i].fk(commands[i].q.as_slice()).unwrap());
        let centre = 0.5 * (hands[0].translation.vector + hands[1].translation.vector);
        let payload = bimanual_kinematics::se3::pose(bimanual_kinematics::se3::from_euler_xyz(0.7, -0.4, 1.1), centre);
        let payload_from_hand = hands.map(|h| payload.inverse() * h);
        let geometry = bimanual_kinematics::wrench::GraspGeometry::new(&payload_from_hand);
        TurnedGrasp {
            commands,
            hands,
            centre,
            payload,
            payload_from_hand,
            geometry,
        }
    }

    fn views(&self) -> [bimanual_kinematics::arm_control::CommandView<'_>; 2] {
        [self.commands[0].view(), self.commands[1].view()]
    }

    /// `feedforward_torques` for a payload of `mass` (kg) and `inertia` (payload axes).
    fn feedforward(&self, arms: &[Chain; 2], mass: f64, inertia: &Matrix3<f64>) -> [SVector<f64, 7>; 2] {
        use bimanual_kinematics::dynamics::DynamicsWork;
        let [mut w0, mut w1] = [DynamicsWork::new(7), DynamicsWork::new(7)];
        let mut tau = [SVector::<f64, 7>::zeros(); 2];
        let [a, b] = &mut tau;
        bimanual_kinematics::mechanics::feedforward_torques(
            [(&arms[0], &mut w0), (&arms[1], &mut w1)],
            &self.payload_from_hand,
            &self.geometry,
            mass,
            inertia,
            self.views(),
            &G,
            [a.as_mut_slice(), b.as_mut_slice()],
        )
        .unwrap();
        tau
    }
}

#[test]
fn moving_the_feedforward_gives_a_turned_anisotropic_payload_its_newton_euler_wrench() {
    use bimanual_kinematics::mechanics::payload_motion;

    let arms = [humanoid_arm("left"), humanoid_arm("right")];
    let g = TurnedGrasp::at(&arms, 0.37);
    // Three different moments of inertia.
    let (mass, inertia) = (3.0, Matrix3::from_diagonal(&Vector3::new(0.05, 0.2, 0.4)));
    let tau = g.feedforward(&arms, mass, &inertia);
    // Independently: each arm's torques beyond its own inverse dynamics are Jᵀ s_i for the
    // wrench s_i its hand applies; together they must be the payload's Newton–Euler wrench.
    let total = hands_wrench_about(&arms, &g.commands, &tau, &g.hands, &g.centre);
    let (_, m) = payload_motion([&arms[0], &arms[1]], &g.payload_from_hand, g.views()).unwrap();
    let r = g.payload.rotation.matrix();
    let world_inertia = r * inertia * r.transpose();
    let f = mass * (m.a - G);
    let moment = world_inertia * m.alpha + m.w.cross(&(world_inertia * m.w));
    let want = Vector6::new(f.x, f.y, f.z, moment.x, moment.y, moment.z);
    assert!(moment.norm() > 0.05, "the payload turns noticeably: {moment}");
    assert!((total - want).amax() < 1e-8, "{total} vs {want}");
}

/// The arm's inverse dynamics at `command` (N·m), with `tool_wrench` at the tool if given.
fn inverse_dynamics_of(
    arm: &Chain,
    command: &bimanual_kinematics::control::ArmCommand<7>,
    tool_wrench: Option<&Vector6<f64>>,
) -> SVector<f64, 7> {
    let mut tau = SVector::<f64, 7>::zeros();
    let c = command;
    arm.inverse_dynamics(
        c.q.as_slice(),
        c.qd.as_slice(),
        c.qdd.as_slice(),
        &G,
        tool_wrench,
        &mut bimanual_kinematics::dynamics::DynamicsWork::new(7),
        tau.as_mut_slice(),
    )
    .unwrap();
    tau
}

/// The wrench both hands apply, about `centre`, recovered from the arms' torques `tau`: what is
/// left after each arm's own inverse dynamics (no tool wrench) is Jᵀ s_i, solved for s_i.
fn hands_wrench_about(
    arms: &[Chain; 2],
    commands: &[bimanual_kinematics::control::ArmCommand<7>; 2],
    tau: &[SVector<f64, 7>; 2],
    hands: &[Pose; 2],
    centre: &Vector3<f64>,
) -> Vector6<f64> {
    let mut total = Vector6::zeros();
    for i in 0..2 {
        let c = &commands[i];
        let extra = tau[i] - inverse_dynamics_of(&arms[i], c, None);
        let jt = arms[i]
            .jacobian(c.q.as_slice(), JacobianFrame::Base)
            .unwrap()
            .transpose();
        let s = jt
            .svd(true, true)
            .solve(&nalgebra::DVector::from_column_slice(extra.as_slice()), 1e-12)
            .unwrap();
        total += bimanual_kinematics::wrench::transport(
            &Vector6::from_column_slice(s.as_slice()),
            &hands[i].translation.vector,
            centre,
        );
    }
    total
}

#[test]
fn the_feedforward_equals_inverse_dynamics_with_the_shares_of_payload_motion() {
    // The feed-forward takes the hands' motion from its own inverse-dynamics pass; composed the
    // long way (payload_motion through J and J̇q̇, the shares, then inverse dynamics per arm) it
    // must give the same torques to rounding.
    use bimanual_kinematics::mechanics::payload_motion;
    use bimanual_kinematics::wrench::required_payload_wrench;

    let arms = [humanoid_arm("left"), humanoid_arm("right")];
    let (mass, inertia) = (3.0, Matrix3::from_diagonal(&Vector3::new(0.05, 0.2, 0.4)));
    let mut worst = 0.0f64;
    for t in [0.0, 0.37, 1.3, 2.9] {
        let g = TurnedGrasp::at(&arms, t);
        let tau = g.feedforward(&arms, mass, &inertia);
        let (pose, m) = payload_motion([&arms[0], &arms[1]], &g.payload_from_hand, g.views()).unwrap();
        let r = pose.rotation.matrix();
        let required = required_payload_wrench(mass, &(r * inertia * r.transpose()), &m.a, &m.w, &m.alpha, &G);
        let shares = g.geometry.share(&pose, &required);
        for i in 0..2 {
            let want = inverse_dynamics_of(&arms[i], &g.commands[i], Some(&shares[i]));
            worst = worst.max((tau[i] - want).amax() / want.amax());
        }
    }
    // Measured: 1.5e-16 (rounding). With the sign of g in the hand's acceleration flipped: 0.52.
    assert!(worst < 1e-13, "relative difference {worst:e}");
}
