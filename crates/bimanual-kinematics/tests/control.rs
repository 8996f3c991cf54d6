//! Resolved-motion controllers of one arm: the manipulability gradient, singular and limited
//! motions, and the velocity-level null space.

mod common;

use bimanual_kinematics::closed_chain::HandTarget;
use bimanual_kinematics::control::{
    ArmController, ControlSettings, Discretization, Gains, HandTargets, Level, NullSpace, log_manipulability_gradient,
};
use bimanual_kinematics::rng::SplitMix64;
use bimanual_kinematics::trajectory::{OrientationPath, QuinticPose};
use bimanual_kinematics::{JacobianFrame, Pose, pose_error};
use common::*;
use nalgebra::{SMatrix, SVector, Vector6};

#[test]
fn log_manipulability_gradient_matches_differences() {
    let arm = humanoid_arm("left");
    let mut rng = SplitMix64::new(41);
    for _ in 0..100 {
        let q = random_q(&arm, &mut rng);
        let mut j = SMatrix::<f64, 6, 7>::zeros();
        arm.jacobian_into(&q, JacobianFrame::Base, &mut j).unwrap();
        let g = log_manipulability_gradient(&j);
        let w0 = arm.manipulability(&q).unwrap();
        if w0 < 1e-3 {
            continue;
        }
        for i in 0..7 {
            let h = 1e-6;
            let mut qp = q.clone();
            qp[i] += h;
            let mut qm = q.clone();
            qm[i] -= h;
            let fd = (arm.manipulability(&qp).unwrap().ln() - arm.manipulability(&qm).unwrap().ln()) / (2.0 * h);
            assert!(
                (fd - g[i]).abs() < 1e-6 * (1.0 + fd.abs()),
                "joint {i}: {} vs {fd}",
                g[i]
            );
        }
    }
}

/// A hand target moving like `s`: its pose, twist `[v; ω]` and acceleration `[a; α]`.
fn hand_target(s: bimanual_kinematics::trajectory::MotionState) -> HandTarget {
    let six = |a: nalgebra::Vector3<f64>, b: nalgebra::Vector3<f64>| Vector6::new(a.x, a.y, a.z, b.x, b.y, b.z);
    HandTarget {
        pose: s.pose,
        twist: six(s.linear_velocity, s.angular_velocity),
        acceleration: six(s.linear_acceleration, s.angular_acceleration),
    }
}

fn rest(pose: Pose) -> HandTarget {
    HandTarget {
        pose,
        twist: Vector6::zeros(),
        acceleration: Vector6::zeros(),
    }
}

/// Drives one arm's controller through `traj` on an ideal plant; returns the final joint angles,
/// the steps with damping active and the steps with limits active.
fn drive(
    level: Level,
    null: NullSpace,
    q0: [f64; 7],
    traj: &QuinticPose,
    steps: usize,
) -> (SVector<f64, 7>, usize, usize, f64) {
    let arm = humanoid_arm("left");
    let mut settings = ControlSettings::new(level);
    settings.null_space = null;
    let mut c = ArmController::<7>::new(&arm, &SVector::from(q0)).unwrap();
    let dt = traj.duration_s() / steps as f64;
    let (mut q, mut qd) = (SVector::from(q0), SVector::zeros());
    let (mut damped, mut limited, mut min_sigma) = (0, 0, f64::INFINITY);
    let hand = hand_target;
    for k in 0..steps {
        let t = k as f64 * dt;
        let targets = HandTargets {
            start: hand(traj.sample(t)),
            mid: hand(traj.sample(t + dt / 2.0)),
            end: hand(traj.sample(t + dt)),
        };
        let info = c.step(&settings, &targets, &q, &qd, dt).unwrap();
        damped += (info.damping > 0.0) as usize;
        limited += (info.velocity_saturated || info.position_saturated) as usize;
        min_sigma = min_sigma.min(info.sigma_min);
        q = c.command().q;
        qd = c.command().qd;
    }
    (q, damped, limited, min_sigma)
}

#[test]
fn motion_into_the_stretched_singularity_is_damped_and_stays_finite() {
    // Pull the hand straight out to (and beyond) full reach: the elbow straightens, σ_min → 0.
    let arm = humanoid_arm("left");
    let q0 = [0.0, 0.0, 0.0, 1.2, 0.0, 0.3, 0.0];
    let start = arm.fk(&q0).unwrap();
    let shoulder = nalgebra::Vector3::new(0.0, 0.3, 0.25);
    let dir = (start.translation.vector - shoulder).normalize();
    let mut end = start;
    end.translation.vector = shoulder + dir * 1.3; // beyond the 1.15 m reach
    let traj = QuinticPose::new(start, end, 2.0, OrientationPath::Geodesic, None).unwrap();
    for level in [Level::Velocity, Level::Acceleration] {
        let (q, damped, _, min_sigma) = drive(level, NullSpace::None, q0, &traj, 2000);
        assert!(q.iter().all(|v| v.is_finite()));
        assert!(damped > 0, "{level:?}: damping never engaged (σ_min {min_sigma})");
        assert!(min_sigma < 0.04, "{level:?}: σ_min {min_sigma}");
        // The arm ends (nearly) stretched: the wrist centre, 0.15 m behind the tool along its z
        // axis, as far from the shoulder as the 0.5 + 0.5 m links allow.
        let tool = arm.fk(q.as_slice()).unwrap();
        let wrist = tool.translation.vector - tool.rotation * nalgebra::Vector3::z() * 0.15;
        let reach = (wrist - shoulder).norm();
        assert!(reach > 0.99 && reach <= 1.0 + 1e-12, "{level:?}: wrist reach {reach}");
    }
}

#[test]
fn joint_limits_are_respected_and_counted() {
    // Ask the wrist to roll 2 rad about the tool axis from q7 = 2.5: joint 7's +π limit stops it.
    let arm = humanoid_arm("left");
    let q0 = [0.2, 0.1, -0.3, 1.2, 0.2, 0.3, 2.5];
    let start = arm.fk(&q0).unwrap();
    let roll = bimanual_kinematics::se3::so3_exp(&(start.rotation * nalgebra::Vector3::z() * 2.0));
    let end = bimanual_kinematics::se3::pose(roll * start.rotation, start.translation.vector);
    let traj = QuinticPose::new(start, end, 2.0, OrientationPath::Geodesic, None).unwrap();
    for level in [Level::Velocity, Level::Acceleration] {
        let (q, _, limited, _) = drive(level, NullSpace::None, q0, &traj, 2000);
        arm.check_within_limits("final q", q.as_slice(), 1e-12).unwrap();
        assert!(limited > 0, "{level:?}: no saturation reported");
    }
}

#[test]
fn the_null_space_centres_the_joints_and_raises_manipulability_without_moving_the_hand() {
    let arm = humanoid_arm("left");
    let q0 = [1.5, 0.3, -1.2, 1.0, 0.8, -0.5, 1.0];
    let hold = arm.fk(&q0).unwrap();
    let traj = QuinticPose::new(hold, hold, 5.0, OrientationPath::Geodesic, None).unwrap();
    let dist = |q: &SVector<f64, 7>| {
        q.iter()
            .zip(arm.limit_centre())
            .map(|(a, m)| (a - m).powi(2))
            .sum::<f64>()
    };
    // Gradient descent restricted to the one-dimensional self-motion, 5 s at the default gains.
    // Measured offsets 6.67 → 6.26 rad² (RMRC) and → 6.615 rad² (RMAC, −0.8 %); RMAC's
    // manipulability 0.1361 → 0.1535 (+12.8 %); the hand stays within 2e-13.
    for (level, shrink, raise) in [(Level::Velocity, 0.97, 1.05), (Level::Acceleration, 0.995, 1.06)] {
        let (q, _, _, _) = drive(level, NullSpace::JointCentring, q0, &traj, 5000);
        assert!(
            dist(&q) < shrink * dist(&SVector::from(q0)),
            "{level:?}: centring did not reduce the joint offsets"
        );
        let e = pose_error(&hold, &arm.fk(q.as_slice()).unwrap());
        assert!(e.amax() < 1e-9, "{level:?}: hand moved by {e}");
        let (q, _, _, _) = drive(level, NullSpace::Manipulability, q0, &traj, 5000);
        assert!(arm.manipulability(q.as_slice()).unwrap() > raise * arm.manipulability(&q0).unwrap());
        assert!(pose_error(&hold, &arm.fk(q.as_slice()).unwrap()).amax() < 1e-9);
    }
}

#[test]
fn rmpc_commands_the_nearest_answer_to_an_unreachable_target() {
    // 2 m beyond the hand: the IK does not converge. The step commands the best answer found,
    // shortened to the speed limits, and says so; the run's health checks judge the miss (a
    // review: a 7.7e-10 m miss near a singularity stopped runs even with strict=False).
    let arm = humanoid_arm("left");
    let q0 = [0.2, 0.1, -0.3, 1.2, 0.2, 0.3, 0.5];
    let mut c = ArmController::<7>::new(&arm, &SVector::from(q0)).unwrap();
    let mut far = arm.fk(&q0).unwrap();
    far.translation.x += 2.0;
    let t = HandTargets {
        start: rest(far),
        mid: rest(far),
        end: rest(far),
    };
    let s = ControlSettings::new(Level::Position);
    let dt = 1e-3;
    let info = c.step(&s, &t, &SVector::from(q0), &SVector::zeros(), dt).unwrap();
    assert_eq!(info.ik_iterations, s.ik.max_iterations);
    assert!(info.velocity_saturated && info.slowdown > 1.0, "{info:?}");
    let q = c.command().q;
    arm.check_within_limits("q", q.as_slice(), 0.0).unwrap();
    for (i, j) in arm.joints().iter().enumerate() {
        assert!(
            (q[i] - q0[i]).abs() <= j.velocity_limit_rad_s * dt * (1.0 + 1e-12),
            "joint {i}"
        );
    }
}

#[test]
fn settings_enums_parse_their_names_and_aliases_and_say_what_they_expect() {
    use bimanual_kinematics::control::{Discretization, Feedback};
    for (level, names) in [
        (Level::Position, ["position", "RMPC", "rmpc"]),
        (Level::Velocity, ["velocity", "RMRC", "Rmrc"]),
        (Level::Acceleration, ["acceleration", "RMAC", "rmac"]),
    ] {
        for n in names {
            assert_eq!(n.parse::<Level>(), Ok(level), "{n}");
        }
        assert_eq!(level.to_string().parse::<Level>(), Ok(level));
    }
    assert_eq!(
        [Level::Position, Level::Velocity, Level::Acceleration].map(|l| (l.name(), l.acronym())),
        [("position", "RMPC"), ("velocity", "RMRC"), ("acceleration", "RMAC")]
    );
    for n in [NullSpace::None, NullSpace::JointCentring, NullSpace::Manipulability] {
        assert_eq!(n.to_string().parse::<NullSpace>(), Ok(n));
    }
    assert_eq!("joint-centering".parse::<NullSpace>(), Ok(NullSpace::JointCentring));
    for d in [Discretization::Midpoint, Discretization::Euler] {
        assert_eq!(d.to_string().parse::<Discretization>(), Ok(d));
    }
    for f in [Feedback::Commanded, Feedback::Measured] {
        assert_eq!(f.to_string().parse::<Feedback>(), Ok(f));
    }
    assert_eq!(
        "torque".parse::<Level>().unwrap_err(),
        "expected \"position\", \"velocity\" or \"acceleration\" (or RMPC, RMRC, RMAC), got \"torque\""
    );
    assert!("".parse::<Feedback>().is_err() && "elbow".parse::<NullSpace>().is_err());
}

/// The humanoid's left arm (D-H) with joint 1 limited to ±`half` rad about `centre`.
fn arm_with_tight_joint_1(centre: f64, half: f64) -> bimanual_kinematics::Chain {
    arm_with_joint_1(|j| {
        j.lower_rad = centre - half;
        j.upper_rad = centre + half;
    })
}

/// The humanoid's left arm (D-H) with joint 1's limits changed by `edit`.
fn arm_with_joint_1(edit: impl FnOnce(&mut bimanual_kinematics::chain::JointSpec)) -> bimanual_kinematics::Chain {
    use bimanual_humanoid::{self as humanoid, Side};
    let mut specs: Vec<_> = humanoid::dh_arm(Side::Left).unwrap().joints().to_vec();
    edit(&mut specs[0]);
    bimanual_kinematics::Chain::from_dh(
        &humanoid::DH_TABLE,
        bimanual_kinematics::DhConvention::Standard,
        humanoid::torso_from_arm_base(Side::Left),
        Pose::identity(),
        Some(specs),
    )
    .unwrap()
}

/// Tracks `traj` with `chain` on an ideal plant: the largest hand position error (m) and the
/// steps with a limit active.
fn track(
    chain: &bimanual_kinematics::Chain,
    settings: &ControlSettings,
    q0: [f64; 7],
    traj: &QuinticPose,
) -> (f64, usize) {
    track_with(chain, settings, q0, traj, |_| {})
}

/// [`track`], calling `each` with the controller after every step.
fn track_with(
    chain: &bimanual_kinematics::Chain,
    settings: &ControlSettings,
    q0: [f64; 7],
    traj: &QuinticPose,
    mut each: impl FnMut(&ArmController<7>),
) -> (f64, usize) {
    let mut c = ArmController::<7>::new(chain, &SVector::from(q0)).unwrap();
    let steps = 2000;
    let dt = traj.duration_s() / steps as f64;
    let hand = |t: f64| hand_target(traj.sample(t));
    let (mut worst, mut limited) = (0.0f64, 0);
    for k in 0..steps {
        let t = k as f64 * dt;
        let targets = HandTargets {
            start: hand(t),
            mid: hand(t + dt / 2.0),
            end: hand(t + dt),
        };
        let (q, qd) = (c.command().q, c.command().qd);
        let info = c.step(settings, &targets, &q, &qd, dt).unwrap();
        limited += (info.velocity_saturated || info.position_saturated) as usize;
        chain.check_within_limits("q", c.command().q.as_slice(), 1e-12).unwrap();
        each(&c);
        let e = pose_error(&traj.sample(t + dt).pose, &chain.fk(c.command().q.as_slice()).unwrap());
        worst = worst.max(e.fixed_rows::<3>(0).norm());
    }
    (worst, limited)
}

#[test]
fn a_joint_at_its_limit_leaves_the_task_to_the_others() {
    // Joint 1 may move only ±0.02 rad; a 10 cm sideways hand motion, either way, needs more of
    // it, and the other six joints can do the motion alone.
    let q0 = [0.2, 0.1, -0.3, 1.2, 0.2, 0.3, 0.5];
    let chain = arm_with_tight_joint_1(q0[0], 0.02);
    let start = chain.fk(&q0).unwrap();
    for (level, dy) in [Level::Velocity, Level::Acceleration]
        .into_iter()
        .flat_map(|l| [(l, 0.1), (l, -0.1)])
    {
        let mut end = start;
        end.translation.vector.y += dy;
        let traj = QuinticPose::new(start, end, 2.0, OrientationPath::Geodesic, None).unwrap();
        let mut s = ControlSettings::new(level);
        s.null_space = NullSpace::None;
        let (sns, limited) = track(&chain, &s, q0, &traj);
        // The same motion with the arm's own limits engages none and reports none.
        let (_, free) = track(&humanoid_arm("left"), &s, q0, &traj);
        assert_eq!(free, 0, "{level:?}: saturation reported with no limit in reach");
        s.saturate_in_null_space = false;
        let (clipped, _) = track(&chain, &s, q0, &traj);
        assert!(limited > 0, "{level:?}: the limit never engaged");
        // Measured (+y / −y, towards either limit): RMRC 1.9e-9 / 1.2e-9 m against 1.1e-3 m
        // clipped, RMAC 2.9e-8 / 1.3e-8 m against 1.4e-3 / 1.2e-3 m.
        assert!(sns < 2e-7, "{level:?}: {sns:.3e} m with joint 1 taken out of the solve");
        assert!(clipped > 1e-4, "{level:?}: clipping alone should lag ({clipped:.3e} m)");
    }
}

#[test]
fn a_joint_at_its_speed_limit_leaves_the_task_to_the_others() {
    // Joint 1 may turn at only SPEED rad/s; the 10 cm sideways reach asks more of it, and the
    // other six joints can do the motion alone, through its acceleration and deceleration.
    const SPEED: f64 = 0.02;
    let q0 = [0.2, 0.1, -0.3, 1.2, 0.2, 0.3, 0.5];
    let chain = arm_with_joint_1(|j| j.velocity_limit_rad_s = SPEED);
    let start = chain.fk(&q0).unwrap();
    let mut end = start;
    end.translation.vector.y += 0.1;
    let traj = QuinticPose::new(start, end, 2.0, OrientationPath::Geodesic, None).unwrap();
    for level in [Level::Velocity, Level::Acceleration] {
        let mut s = ControlSettings::new(level);
        s.null_space = NullSpace::None;
        let (sns, limited, fastest, at_end) = track_speed(&chain, &s, q0, &traj);
        s.saturate_in_null_space = false;
        let (clipped, _, _, _) = track_speed(&chain, &s, q0, &traj);
        assert!(limited > 0, "{level:?}: the limit never engaged");
        assert!(
            fastest <= SPEED * (1.0 + 1e-12),
            "{level:?}: joint 1 at {fastest} rad/s"
        );
        // Measured: RMRC 5.9e-10 m against 3.1e-2 m clipped, RMAC 4.7e-9 m against 2.7e-2 m.
        assert!(sns < 5e-8, "{level:?}: {sns:.3e} m with joint 1 taken out of the solve");
        assert!(clipped > 1e-2, "{level:?}: clipping alone should lag ({clipped:.3e} m)");
        // The arm comes to rest with the hand: measured 1.9e-7 (RMRC), 9.5e-5 rad/s (RMAC).
        assert!(at_end < 1e-3, "{level:?}: still moving at {at_end} rad/s");
    }
}

/// [`track`], also returning joint 1's fastest commanded speed and the fastest joint's speed
/// at the end (rad/s).
fn track_speed(
    chain: &bimanual_kinematics::Chain,
    settings: &ControlSettings,
    q0: [f64; 7],
    traj: &QuinticPose,
) -> (f64, usize, f64, f64) {
    let (mut fastest, mut last) = (0.0f64, 0.0);
    let (worst, limited) = track_with(chain, settings, q0, traj, |c| {
        last = c.command().qd.amax();
        fastest = fastest.max(c.command().qd[0].abs())
    });
    (worst, limited, fastest, last)
}

#[test]
fn the_null_space_objective_ramps_in_without_a_step() {
    let arm = humanoid_arm("left");
    // Far from the limit centre, so joint centring pulls hard.
    let q0 = [1.5, 0.3, -1.2, 1.0, 0.8, -0.5, 1.0];
    let hold = rest(arm.fk(&q0).unwrap());
    let targets = HandTargets {
        start: hold,
        mid: hold,
        end: hold,
    };
    for level in [Level::Velocity, Level::Acceleration] {
        let first = |ramp: f64| {
            let mut s = ControlSettings::new(level);
            s.null_ramp_s = ramp;
            let mut c = ArmController::<7>::new(&arm, &SVector::from(q0)).unwrap();
            c.step(&s, &targets, &SVector::from(q0), &SVector::zeros(), 1e-3)
                .unwrap();
            (c.command().qd.amax(), c.command().qdd.amax())
        };
        let (qd_ramped, qdd_ramped) = first(1.0);
        let (qd_step, qdd_step) = first(0.0);
        // At t = 0 the weight is 0 and its first two derivatives too.
        assert!(
            qd_ramped < 1e-12 && qdd_ramped < 1e-9,
            "{level:?}: {qd_ramped} {qdd_ramped}"
        );
        assert!(qd_step.max(qdd_step) > 1e-2, "{level:?}: no pull without the ramp");
    }
    let s = ControlSettings::new(Level::Velocity);
    assert_eq!(
        (
            s.null_weight(0.0),
            s.null_weight(0.5),
            s.null_weight(1.0),
            s.null_weight(7.0)
        ),
        (0.0, 0.5, 1.0, 1.0)
    );
    // The ramp's length scales the time: half way along a 2 s ramp is the weight 0.5.
    let mut slow = ControlSettings::new(Level::Velocity);
    slow.null_ramp_s = 2.0;
    assert_eq!((slow.null_weight(1.0), slow.null_weight(0.5)), (0.5, 0.103515625));
}

#[test]
fn open_loop_gains_are_all_zero() {
    let g = bimanual_kinematics::control::Gains::open_loop();
    assert_eq!(
        [
            g.velocity_kp_per_s,
            g.acceleration_kp_per_s2,
            g.acceleration_kd_per_s,
            g.null_gain,
            g.null_damping_per_s
        ],
        [0.0; 5]
    );
}

#[test]
fn sigma_min_now_is_the_smallest_singular_value_of_the_jacobian() {
    // Against nalgebra's SVD of the same Jacobian (sigma_min_now uses an eigen-decomposition).
    let arm = humanoid_arm("left");
    let mut rng = SplitMix64::new(5);
    for _ in 0..20 {
        let q = SVector::<f64, 7>::from_column_slice(&random_q(&arm, &mut rng));
        let c = ArmController::<7>::new(&arm, &q).unwrap();
        let mut j = SMatrix::<f64, 6, 7>::zeros();
        arm.jacobian_into(q.as_slice(), JacobianFrame::Base, &mut j).unwrap();
        let svd = j.svd(false, false).singular_values.min();
        let got = c.sigma_min_now().unwrap();
        assert!((got - svd).abs() < 1e-9 * (1.0 + svd), "{got} vs {svd}");
        // A step from rest reports the σ_min of the Jacobian it solved with, J(q) here.
        let hold = rest(arm.fk(q.as_slice()).unwrap());
        let targets = HandTargets {
            start: hold,
            mid: hold,
            end: hold,
        };
        for level in [Level::Velocity, Level::Acceleration] {
            let mut c = ArmController::<7>::new(&arm, &q).unwrap();
            let info = c
                .step(&ControlSettings::new(level), &targets, &q, &SVector::zeros(), 1e-3)
                .unwrap();
            assert!(
                (info.sigma_min - svd).abs() < 1e-9 * (1.0 + svd),
                "{level:?}: {} vs {svd}",
                info.sigma_min
            );
        }
    }
}

#[test]
fn reset_restarts_from_the_given_state_and_refuses_one_outside_the_limits() {
    let arm = humanoid_arm("left");
    let q0 = SVector::<f64, 7>::from([0.2, 0.3, -0.4, 1.0, 0.5, -0.2, 0.1]);
    let mut c = ArmController::<7>::new(&arm, &q0).unwrap();
    let start = arm.fk(q0.as_slice()).unwrap();
    let mut moved = start;
    moved.translation.vector.x += 0.01;
    let targets = HandTargets {
        start: rest(moved),
        mid: rest(moved),
        end: rest(moved),
    };
    let settings = ControlSettings::new(Level::Velocity);
    c.step(&settings, &targets, &q0, &SVector::zeros(), 1e-2).unwrap();
    assert_ne!(c.command().qd, SVector::<f64, 7>::zeros(), "the step moved the command");
    let q1 = SVector::<f64, 7>::from([0.1, 0.2, -0.3, 0.9, 0.4, -0.1, 0.0]);
    let qd1 = SVector::<f64, 7>::from([0.01, -0.02, 0.0, 0.03, 0.0, 0.0, 0.05]);
    c.reset(&q1, &qd1).unwrap();
    assert_eq!(
        (c.command().q, c.command().qd, c.command().qdd),
        (q1, qd1, SVector::zeros())
    );
    let mut outside = q1;
    outside[3] = 100.0;
    assert!(c.reset(&outside, &qd1).is_err());
}

#[test]
fn a_period_that_is_not_positive_and_finite_is_an_error() {
    let arm = humanoid_arm("left");
    let q0 = SVector::<f64, 7>::from([0.2, 0.3, -0.4, 1.0, 0.5, -0.2, 0.1]);
    let hold = rest(arm.fk(q0.as_slice()).unwrap());
    let targets = HandTargets {
        start: hold,
        mid: hold,
        end: hold,
    };
    let settings = ControlSettings::new(Level::Velocity);
    for dt in [0.0, -1e-3, f64::NAN, f64::INFINITY] {
        let mut c = ArmController::<7>::new(&arm, &q0).unwrap();
        assert!(
            c.step(&settings, &targets, &q0, &SVector::zeros(), dt).is_err(),
            "dt = {dt}"
        );
    }
}

/// How many times too fast the step `dq` in `dt` is for the joint speed limits.
fn ratio_before(dq: &SVector<f64, 7>, speeds: &SVector<f64, 7>, dt: f64) -> f64 {
    (dq / dt).abs().component_div(speeds).amax()
}

#[test]
fn rmpc_shortens_a_too_fast_step_to_the_speed_limit_along_the_same_direction() {
    let arm = humanoid_arm("left");
    let q0 = [0.2, 0.1, -0.3, 1.2, 0.2, 0.3, 0.5];
    let mut q1 = q0;
    q1[0] += 0.05; // 50 rad/s at 1 ms against a 2 rad/s limit
    q1[3] -= 0.02;
    let target = rest(arm.fk(&q1).unwrap());
    let t = HandTargets {
        start: target,
        mid: target,
        end: target,
    };
    let mut s = ControlSettings::new(Level::Position);
    s.ik.restarts = 0;
    let mut c = ArmController::<7>::new(&arm, &SVector::from(q0)).unwrap();
    let dt = 1e-3;
    let info = c.step(&s, &t, &SVector::from(q0), &SVector::zeros(), dt).unwrap();
    assert!(info.velocity_saturated);
    let step = c.command().q - SVector::from(q0);
    let speeds = SVector::<f64, 7>::from_iterator(arm.joints().iter().map(|j| j.velocity_limit_rad_s));
    // The fastest joint moves at exactly its limit; the step points where IK wanted to go.
    let ratio = (step / dt).abs().component_div(&speeds).amax();
    assert!((ratio - 1.0).abs() < 1e-9, "speed ratio {ratio}");
    // Where IK goes from the same warm start (the arm is redundant: not necessarily q1).
    let mut solver = bimanual_kinematics::IkSolver::new(nalgebra::Const::<7>);
    let mut q_ik = [0.0; 7];
    solver.solve(&arm, &target.pose, &q0, &s.ik, &mut q_ik).unwrap();
    let wanted = SVector::from(q_ik) - SVector::from(q0);
    let cos = step.dot(&wanted) / (step.norm() * wanted.norm());
    assert!(cos > 1.0 - 1e-12, "direction changed: cos {cos}");
    assert!((wanted.norm() / step.norm() - ratio_before(&wanted, &speeds, dt)).abs() < 1e-9);
}

/// RMPC on the left arm from a fixed posture along a 1 s straight move of the hand by
/// `offset_m`, 1 ms steps, the command fed back as the state: calls `each(k, hand target,
/// step info, controller)` after each of `steps` steps.
fn rmpc_along(
    offset_m: nalgebra::Vector3<f64>,
    steps: usize,
    mut each: impl FnMut(usize, &HandTarget, &bimanual_kinematics::control::StepInfo, &ArmController<7>),
) {
    let arm = humanoid_arm("left");
    let q0 = [0.2, 0.1, -0.3, 1.2, 0.2, 0.3, 0.5];
    let start = arm.fk(&q0).unwrap();
    let mut end = start;
    end.translation.vector += offset_m;
    let traj = QuinticPose::new(start, end, 1.0, OrientationPath::Geodesic, None).unwrap();
    let mut c = ArmController::<7>::new(&arm, &SVector::from(q0)).unwrap();
    let s = ControlSettings::new(Level::Position);
    let dt = 1e-3;
    for k in 0..steps {
        let hand = hand_target(traj.sample((k + 1) as f64 * dt));
        let t = HandTargets {
            start: hand,
            mid: hand,
            end: hand,
        };
        let (q, qd) = (c.command().q, c.command().qd);
        let info = c.step(&s, &t, &q, &qd, dt).unwrap();
        each(k, &hand, &info, &c);
    }
}

#[test]
fn rmpc_feeds_forward_the_joint_rates_and_accelerations_of_the_hand_motion() {
    // Mid-motion the command's q̇ and q̈ must realise the target twist and acceleration:
    // J q̇ = v_d and J q̈ + J̇ q̇ = a_d (undamped, away from singularities).
    let arm = humanoid_arm("left");
    rmpc_along(nalgebra::Vector3::new(0.05, 0.04, -0.03), 400, |k, hand, _, c| {
        if k == 399 {
            let cmd = c.command();
            let mut j = SMatrix::<f64, 6, 7>::zeros();
            arm.jacobian_into(cmd.q.as_slice(), JacobianFrame::Base, &mut j)
                .unwrap();
            let (bias, _) = arm.bias_acceleration(cmd.q.as_slice(), cmd.qd.as_slice()).unwrap();
            assert!((j * cmd.qd - hand.twist).amax() < 1e-9, "J q̇ ≠ v_d");
            assert!((j * cmd.qdd + bias - hand.acceleration).amax() < 1e-8, "J q̈ + J̇q̇ ≠ a_d");
            assert!(hand.acceleration.amax() > 0.01, "the test point should be accelerating");
        }
    });
}

#[test]
fn rmpc_warm_starts_along_the_last_velocity_so_one_step_lands() {
    // On a smooth motion the previous command extrapolated by q̇·dt is within the solver's
    // tolerance of the answer or one Gauss–Newton step from it.
    let mut iterations = 0;
    rmpc_along(nalgebra::Vector3::new(0.1, 0.08, -0.06), 1000, |_, _, info, _| {
        iterations += info.ik_iterations
    });
    // Measured: 1000, one per step; extrapolating the wrong way (a mutation) took 1934. The
    // count is reported, not left at zero.
    assert!(
        (900..=1200).contains(&iterations),
        "{iterations} IK iterations over 1000 steps"
    );
}

/// Open-loop tracking of a 0.5 s reach at `level` with `steps` periods on an ideal plant: the
/// worst hand position error (m). With `check_qdd`, every command's q̈ must be its rate change
/// over the period.
fn open_loop_error(level: Level, rule: Discretization, steps: usize, check_qdd: bool) -> f64 {
    let arm = humanoid_arm("left");
    let q0 = [0.2, 0.1, -0.3, 1.2, 0.2, 0.3, 0.5];
    let start = arm.fk(&q0).unwrap();
    let mut end = start;
    end.translation.vector += nalgebra::Vector3::new(0.1, 0.08, -0.06);
    let traj = QuinticPose::new(start, end, 0.5, OrientationPath::Geodesic, None).unwrap();
    let mut s = ControlSettings::new(level);
    s.gains = Gains::open_loop();
    s.discretization = rule;
    let mut c = ArmController::<7>::new(&arm, &SVector::from(q0)).unwrap();
    let dt = 0.5 / steps as f64;
    let mut worst = 0.0f64;
    for k in 0..steps {
        let t = k as f64 * dt;
        let targets = HandTargets {
            start: hand_target(traj.sample(t)),
            mid: hand_target(traj.sample(t + dt / 2.0)),
            end: hand_target(traj.sample(t + dt)),
        };
        let (q, qd) = (c.command().q, c.command().qd);
        c.step(&s, &targets, &q, &qd, dt).unwrap();
        let cmd = c.command();
        if check_qdd {
            assert!(((cmd.qd - qd) / dt - cmd.qdd).amax() < 1e-9, "step {k}");
        }
        let reached = arm.fk(cmd.q.as_slice()).unwrap();
        worst = worst.max((reached.translation.vector - traj.sample(t + dt).pose.translation.vector).norm());
    }
    worst
}

#[test]
fn the_midpoint_rule_is_second_order_at_both_levels_and_rmrc_reports_its_rate_change() {
    // Open-loop position error falls 4x when Δt halves. RMRC's q̈ (the motor feed-forward's
    // inertial term) is also checked to be (q̇_new − q̇_old)/Δt of its own commands; RMAC
    // predicts q and q̇ half a period ahead from the last q̈.
    // Measured: RMRC 4.57e-6 → 1.13e-6 m (ratio 4.06), RMAC 5.29e-5 → 1.33e-5 m (ratio 3.99);
    // the Euler rule gives ratios 2.00 and 2.03.
    for level in [Level::Velocity, Level::Acceleration] {
        let coarse = open_loop_error(level, Discretization::Midpoint, 100, level == Level::Velocity);
        let fine = open_loop_error(level, Discretization::Midpoint, 200, false);
        assert!(
            coarse > 1e-8 && (3.5..4.5).contains(&(coarse / fine)),
            "{level:?}: {coarse:e} {fine:e}"
        );
    }
}

#[test]
fn near_a_singularity_the_step_is_the_damped_least_squares_solution_with_the_documented_damping() {
    // Against an SVD of J: λ = λ_max √(1 − (σ_min/ε)²) below ε, and q̇ = Σ σᵢ/(σᵢ² + λ²) vᵢ uᵢᵀ ẋ.
    let arm = humanoid_arm("left");
    let d = bimanual_kinematics::control::Damping::default();
    let twist = Vector6::new(1e-3, -2e-3, 1.5e-3, 2e-3, 1e-3, -1e-3);
    let mut checked = 0;
    // Measured σ_min 4.2e-4 (λ = 0.0400), 0.0106 (λ = 0.0386), 0.0317 (λ = 0.0244) and 0.063
    // (λ = 0), at ε = λ_max = 0.04.
    for bend in [0.002, 0.01, 0.02, 0.05, 0.1, 0.15, 0.3] {
        let q = SVector::<f64, 7>::from([0.0, 0.2, 0.0, bend, 0.1, 0.3, 0.0]);
        let mut j = SMatrix::<f64, 6, 7>::zeros();
        arm.jacobian_into(q.as_slice(), JacobianFrame::Base, &mut j).unwrap();
        let svd = j.svd(true, true);
        let sigma = svd.singular_values.min();
        let lambda = if sigma < d.sigma_threshold {
            d.max_damping * (1.0 - (sigma / d.sigma_threshold).powi(2)).sqrt()
        } else {
            0.0
        };
        let (u, v_t) = (svd.u.unwrap(), svd.v_t.unwrap());
        let mut expected = SVector::<f64, 7>::zeros();
        for i in 0..6 {
            let s = svd.singular_values[i];
            expected += v_t.row(i).transpose() * (s / (s * s + lambda * lambda) * u.column(i).dot(&twist));
        }
        let target = HandTarget {
            pose: arm.fk(q.as_slice()).unwrap(),
            twist,
            acceleration: Vector6::zeros(),
        };
        let targets = HandTargets {
            start: target,
            mid: target,
            end: target,
        };
        let mut s = ControlSettings::new(Level::Velocity);
        s.null_space = NullSpace::None;
        s.gains = Gains::open_loop();
        let mut c = ArmController::<7>::new(&arm, &q).unwrap();
        let info = c.step(&s, &targets, &q, &SVector::zeros(), 1e-3).unwrap();
        if info.velocity_saturated {
            continue; // a speed limit reshaped the step; not this test's subject
        }
        checked += 1;
        assert!(
            (info.damping - lambda).abs() < 1e-9,
            "bend {bend}: λ {} vs {lambda}",
            info.damping
        );
        let err = (c.command().qd - expected).amax();
        assert!(err < 1e-9 * (1.0 + expected.amax()), "bend {bend}: q̇ off by {err:e}");
    }
    assert!(checked >= 6, "only {checked} configurations unsaturated");
}

#[test]
fn joint_centring_pulls_towards_the_middle_of_asymmetric_limits() {
    // Joint 1's range is [0.3, 2.7] rad (centre 1.5, not 0): started at 0.5 with the hand held,
    // the self-motion moves it up towards 1.5, at either level.
    let q0 = [0.5, 0.1, -0.3, 1.2, 0.2, 0.3, 0.5];
    let chain = arm_with_joint_1(|j| {
        j.lower_rad = 0.3;
        j.upper_rad = 2.7;
    });
    let hold = chain.fk(&q0).unwrap();
    let traj = QuinticPose::new(hold, hold, 2.0, OrientationPath::Geodesic, None).unwrap();
    for level in [Level::Velocity, Level::Acceleration] {
        let mut s = ControlSettings::new(level);
        s.null_space = NullSpace::JointCentring;
        let mut c = ArmController::<7>::new(&chain, &SVector::from(q0)).unwrap();
        let dt = 1e-3;
        for k in 0..2000 {
            let t = k as f64 * dt;
            let hand = |t: f64| hand_target(traj.sample(t));
            let targets = HandTargets {
                start: hand(t),
                mid: hand(t + dt / 2.0),
                end: hand(t + dt),
            };
            let (q, qd) = (c.command().q, c.command().qd);
            c.step(&s, &targets, &q, &qd, dt).unwrap();
        }
        // Measured: 0.5 → 0.531 rad (RMRC) and → 0.5035 rad (RMAC); centring about 0 instead
        // would take it down (0.389 and 0.492).
        let q1 = c.command().q[0];
        assert!(
            q1 > 0.5 + 1e-3,
            "{level:?}: joint 1 went to {q1} rad, not up towards 1.5"
        );
        let e = pose_error(&hold, &chain.fk(c.command().q.as_slice()).unwrap());
        assert!(e.amax() < 1e-9, "{level:?}: hand moved by {e}");
    }
}

/// The humanoid's left arm with one more joint in front of its shoulder: an 8-joint chain,
/// the extra joint (±π rad) turning about the arm base's z axis, the shoulder 0.1 m along it
/// and turned −90° about x.
fn eight_joint_arm(edit: impl FnOnce(&mut [bimanual_kinematics::chain::JointSpec])) -> bimanual_kinematics::Chain {
    use bimanual_humanoid::{self as humanoid, Side};
    use bimanual_kinematics::{DhConvention, DhRow};
    let extra = DhRow {
        a: 0.0,
        alpha: -std::f64::consts::FRAC_PI_2,
        d: 0.1,
        theta0: 0.0,
    };
    let rows: Vec<DhRow> = std::iter::once(extra).chain(humanoid::DH_TABLE).collect();
    let mut specs = vec![bimanual_kinematics::chain::JointSpec::new(
        "torso_roll",
        -std::f64::consts::PI,
        std::f64::consts::PI,
    )];
    specs[0].velocity_limit_rad_s = 2.0;
    specs.extend(humanoid::dh_arm(Side::Left).unwrap().joints().iter().cloned());
    edit(&mut specs);
    bimanual_kinematics::Chain::from_dh(
        &rows,
        DhConvention::Standard,
        humanoid::torso_from_arm_base(Side::Left),
        Pose::identity(),
        Some(specs),
    )
    .unwrap()
}

#[test]
fn with_eight_joints_a_joint_at_its_speed_limit_leaves_the_self_motion_to_the_others() {
    // Eight joints hold the hand still while joint centring moves them; joint 1 of the arm may turn at
    // only 1e-3 rad/s, so the saturation re-solve fixes it and the remaining seven keep a
    // one-dimensional self-motion, which must still go down the centring objective's gradient.
    // (With seven joints one fixed joint leaves no self-motion, so this needs eight.)
    const SPEED: f64 = 1e-3;
    let chain = eight_joint_arm(|s| s[1].velocity_limit_rad_s = SPEED);
    let q0 = SVector::<f64, 8>::from([0.4, 1.5, 0.3, -1.2, 1.0, 0.8, -0.5, 1.0]);
    let hold = chain.fk(q0.as_slice()).unwrap();
    let (mid, lower, upper) = (chain.limit_centre(), chain.lower(), chain.upper());
    let cost = |q: &SVector<f64, 8>| -> f64 {
        (0..8)
            .map(|i| ((q[i] - mid[i]) / (0.5 * (upper[i] - lower[i]))).powi(2))
            .sum::<f64>()
            * 0.5
    };
    // Measured decrease of the objective over 2 s: 2.2e-3 (RMRC) and 6.4e-4 (RMAC); the
    // self-motion's sign flipped in the re-solve raises it (by 1.4e-3 at RMRC).
    for (level, decrease) in [(Level::Velocity, 7e-4), (Level::Acceleration, 2e-4)] {
        let mut s = ControlSettings::new(level);
        s.null_space = NullSpace::JointCentring;
        let mut c = ArmController::<8>::new(&chain, &q0).unwrap();
        let dt = 1e-3;
        let (mut saturated, mut fastest) = (0, 0.0f64);
        for _ in 0..2000 {
            let targets = HandTargets {
                start: rest(hold),
                mid: rest(hold),
                end: rest(hold),
            };
            let (q, qd) = (c.command().q, c.command().qd);
            let info = c.step(&s, &targets, &q, &qd, dt).unwrap();
            saturated += info.velocity_saturated as usize;
            fastest = fastest.max(c.command().qd[1].abs());
        }
        let q = c.command().q;
        let (before, after) = (cost(&q0), cost(&q));
        assert!(
            saturated > 1000,
            "{level:?}: the speed limit engaged on {saturated} steps only"
        );
        assert!(
            fastest <= SPEED * (1.0 + 1e-12),
            "{level:?}: arm joint 1 at {fastest} rad/s"
        );
        assert!(
            after < before - decrease,
            "{level:?}: centring objective {before} -> {after}"
        );
        let e = pose_error(&hold, &chain.fk(q.as_slice()).unwrap());
        assert!(e.amax() < 1e-9, "{level:?}: hand moved by {e}");
    }
}

/// The largest eigenvalue modulus of RMAC's error update over one period (the matrix the
/// stability bound of `Gains::unstable_at` is derived from), from nalgebra's eigenvalues.
fn rmac_spectral_radius(kp: f64, kd: f64, h: f64) -> f64 {
    let a = nalgebra::Matrix2::new(1.0 - 0.5 * kp * h * h, h - 0.5 * kd * h * h, -kp * h, 1.0 - kd * h);
    a.complex_eigenvalues().iter().map(|z| z.norm()).fold(0.0, f64::max)
}

#[test]
fn the_gain_bounds_are_where_the_error_update_leaves_the_unit_disc() {
    let h = 0.01;
    let mut rng = SplitMix64::new(7);
    let mut seen = [0usize; 2];
    for _ in 0..20_000 {
        let gains = Gains {
            acceleration_kp_per_s2: rng.range(0.0, 3000.0),
            acceleration_kd_per_s: rng.range(0.0, 300.0),
            null_damping_per_s: 0.0,
            ..Gains::default()
        };
        let rho = rmac_spectral_radius(gains.acceleration_kp_per_s2, gains.acceleration_kd_per_s, h);
        // Clear of the boundary (the radius moves like a square root near a double root).
        if (rho - 1.0).abs() < 1e-6 {
            continue;
        }
        let refused = gains
            .unstable_at(Level::Acceleration, Discretization::Midpoint, h)
            .is_some();
        assert_eq!(refused, rho > 1.0, "{gains:?}: spectral radius {rho}");
        seen[refused as usize] += 1;
    }
    assert!(seen[0] > 1000 && seen[1] > 1000, "{seen:?}");
    // RMRC and the null-space damping: one factor each, 1 − K Δt.
    for (kp, refused) in [(199.0, false), (200.0, false), (201.0, true)] {
        let g = Gains {
            velocity_kp_per_s: kp,
            ..Gains::default()
        };
        for d in [Discretization::Midpoint, Discretization::Euler] {
            assert_eq!(g.unstable_at(Level::Velocity, d, h).is_some(), refused, "K_p {kp}");
            assert_eq!(g.unstable_at(Level::Position, d, h), None);
        }
    }
    // The null-space damping: a ≤ 1 at the midpoint (the last period's acceleration enters),
    // a ≤ 2 with Euler's rule.
    let damping = |k: f64| Gains {
        null_damping_per_s: k,
        ..Gains::default()
    };
    assert_eq!(
        damping(100.0).unstable_at(Level::Acceleration, Discretization::Midpoint, h),
        None
    );
    let u = damping(101.0)
        .unstable_at(Level::Acceleration, Discretization::Midpoint, h)
        .unwrap();
    assert_eq!((u.gain, u.largest_stable), ("null_damping_per_s", 100.0));
    assert_eq!(
        damping(199.0).unstable_at(Level::Acceleration, Discretization::Euler, h),
        None
    );
    let u = damping(201.0)
        .unstable_at(Level::Acceleration, Discretization::Euler, h)
        .unwrap();
    assert_eq!((u.gain, u.largest_stable), ("null_damping_per_s", 200.0));
    // Exactly at a bound (K_d Δt = 2 at 20 Hz with the defaults) is kept; open loop never refused.
    let mid = Discretization::Midpoint;
    assert_eq!(Gains::default().unstable_at(Level::Acceleration, mid, 0.05), None);
    assert_eq!(Gains::open_loop().unstable_at(Level::Acceleration, mid, 10.0), None);
    let u = Gains::default().unstable_at(Level::Velocity, mid, 0.05).unwrap();
    assert_eq!(u.gain, "velocity_kp_per_s");
    assert!((u.largest_stable - 40.0).abs() < 1e-12);
}

/// The pose error after `steps` periods of `dt` holding a target 1 mm beside the start, the
/// controller on its own command (an ideal plant), relative to that 1 mm. The arm is the
/// humanoid's without speed or position limits: the growth is the linear loop's, not capped
/// by how the controller saturates.
fn error_growth(level: Level, gains: Gains, dt: f64, steps: usize) -> f64 {
    use bimanual_humanoid::{self as humanoid, Side};
    let mut specs: Vec<_> = humanoid::dh_arm(Side::Left).unwrap().joints().to_vec();
    for j in &mut specs {
        (j.lower_rad, j.upper_rad, j.velocity_limit_rad_s) = (f64::NEG_INFINITY, f64::INFINITY, f64::INFINITY);
    }
    let arm = bimanual_kinematics::Chain::from_dh(
        &humanoid::DH_TABLE,
        bimanual_kinematics::DhConvention::Standard,
        humanoid::torso_from_arm_base(Side::Left),
        Pose::identity(),
        Some(specs),
    )
    .unwrap();
    let q0 = SVector::<f64, 7>::from([0.2, 0.3, -0.4, 1.0, 0.5, -0.2, 0.1]);
    let mut target = arm.fk(q0.as_slice()).unwrap();
    target.translation.vector.x += 1e-3;
    let hold = rest(target);
    let targets = HandTargets {
        start: hold,
        mid: hold,
        end: hold,
    };
    let mut settings = ControlSettings::new(level);
    settings.null_space = NullSpace::None;
    settings.gains = gains;
    let mut c = ArmController::<7>::new(&arm, &q0).unwrap();
    let (mut q, mut qd) = (q0, SVector::zeros());
    for _ in 0..steps {
        c.step(&settings, &targets, &q, &qd, dt).unwrap();
        q = c.command().q;
        qd = c.command().qd;
    }
    pose_error(&target, &arm.fk(q.as_slice()).unwrap()).norm() / 1e-3
}

#[test]
fn the_controller_error_decays_inside_the_gain_bounds_and_grows_outside() {
    let h = 0.01;
    let rmrc = |kp: f64| Gains {
        velocity_kp_per_s: kp,
        ..Gains::default()
    };
    let rmac = |kp: f64, kd: f64| Gains {
        acceleration_kp_per_s2: kp,
        acceleration_kd_per_s: kd,
        null_damping_per_s: 0.0,
        ..Gains::default()
    };
    // (level, gains inside, gains outside, periods): |1 − K_p Δt| = 0.9 against 1.1; K_d Δt =
    // 1.9 against 2.1 (eigenvalues −0.90 against −1.10); K_p Δt = 1.8 K_d against 2.2 K_d
    // (|λ| = 0.9975 against 1.0025). Measured on the arm without limits (error_growth): ×0.015
    // against ×79, ×0.013 against ×64 (80 periods: at 60 the growing mode had reached only
    // ×3.7; with the humanoid's limits the old saturation's solutions had amplified it to
    // ×11.6), ×0.023 against ×37.
    for (level, inside, outside, steps) in [
        (Level::Velocity, rmrc(190.0), rmrc(210.0), 40),
        (Level::Acceleration, rmac(1000.0, 190.0), rmac(1000.0, 210.0), 80),
        (Level::Acceleration, rmac(900.0, 5.0), rmac(1100.0, 5.0), 1500),
    ] {
        assert!(inside.unstable_at(level, Discretization::Midpoint, h).is_none());
        assert!(outside.unstable_at(level, Discretization::Midpoint, h).is_some());
        let (kept, grown) = (
            error_growth(level, inside, h, steps),
            error_growth(level, outside, h, steps),
        );
        assert!(kept < 0.1, "{level:?} {inside:?}: error ×{kept}");
        assert!(grown > 5.0, "{level:?} {outside:?}: error ×{grown}");
    }
}

/// The joint rates' growth over `steps` periods of RMAC holding the hand still, started from a
/// null-space rate of 0.01 rad/s (the task sees no error), with null-space damping `k_n`.
fn null_rate_growth(k_n: f64, discretization: Discretization, dt: f64, steps: usize) -> f64 {
    let arm = humanoid_arm("left");
    let q0 = SVector::<f64, 7>::from([0.2, 0.3, -0.4, 1.0, 0.5, -0.2, 0.1]);
    let mut j = SMatrix::<f64, 6, 7>::zeros();
    arm.jacobian_into(q0.as_slice(), JacobianFrame::Base, &mut j).unwrap();
    let v = SVector::<f64, 7>::from([1.0, -0.5, 0.3, 0.2, -0.7, 0.4, 0.6]);
    let jjt_inv = (j * j.transpose()).try_inverse().unwrap();
    let mut null = v - j.transpose() * (jjt_inv * (j * v));
    null *= 0.01 / null.norm();
    let hold = rest(arm.fk(q0.as_slice()).unwrap());
    let targets = HandTargets {
        start: hold,
        mid: hold,
        end: hold,
    };
    let mut settings = ControlSettings::new(Level::Acceleration);
    settings.null_space = NullSpace::None;
    settings.discretization = discretization;
    settings.gains.null_damping_per_s = k_n;
    let mut c = ArmController::<7>::new(&arm, &q0).unwrap();
    c.reset(&q0, &null).unwrap();
    let (mut q, mut qd) = (q0, null);
    for _ in 0..steps {
        c.step(&settings, &targets, &q, &qd, dt).unwrap();
        q = c.command().q;
        qd = c.command().qd;
    }
    qd.norm() / 0.01
}

#[test]
fn the_null_space_damping_bound_is_where_the_null_rates_stop_decaying() {
    // k_n Δt = 0.9 against 1.1 at the midpoint (roots −0.87 against −1.14), 1.9 against 2.1
    // with Euler's rule (1 − k_n Δt = −0.9 against −1.1).
    let h = 0.01;
    for (d, inside, outside) in [
        (Discretization::Midpoint, 90.0, 110.0),
        (Discretization::Euler, 190.0, 210.0),
    ] {
        let damping = |k: f64| Gains {
            null_damping_per_s: k,
            ..Gains::default()
        };
        assert!(damping(inside).unstable_at(Level::Acceleration, d, h).is_none());
        assert!(damping(outside).unstable_at(Level::Acceleration, d, h).is_some());
        let (kept, grown) = (null_rate_growth(inside, d, h, 30), null_rate_growth(outside, d, h, 30));
        assert!(kept < 0.1, "{d:?} k_n {inside}: rates ×{kept}");
        assert!(grown > 5.0, "{d:?} k_n {outside}: rates ×{grown}");
    }
}
