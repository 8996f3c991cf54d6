//! The grasp and the coordinator against closed-form expectations (no shared code with the
//! runner): composing poses by hand, and one coordinated step on an ideal plant.

use bimanual_humanoid as humanoid;
use bimanual_kinematics::closed_chain::Grasp;
use bimanual_kinematics::control::{ControlSettings, Level};
use bimanual_kinematics::coordination::{Coordinator, JointState};
use bimanual_kinematics::se3::{from_euler_xyz, pose, pose_error};
use bimanual_kinematics::trajectory::{MotionState, OrientationPath, QuinticPose};
use bimanual_kinematics::{IkOptions, IkSolver, Pose};
use nalgebra::{Const, SVector, Vector3};

fn tilted(x: f64, y: f64, z: f64, a: f64, b: f64, c: f64) -> Pose {
    pose(from_euler_xyz(a, b, c), Vector3::new(x, y, z))
}

#[test]
fn the_grasp_closes_the_chain_exactly_and_the_payload_is_seen_back_through_both_hands() {
    let payload = tilted(0.6, 0.05, 0.3, 0.2, -0.3, 0.5);
    let hands = [
        tilted(0.6, 0.25, 0.3, 1.2, 0.1, -0.4),
        tilted(0.55, -0.2, 0.35, -0.7, 0.4, 2.0),
    ];
    let g = Grasp::from_poses(&payload, &hands);
    for (i, hand) in hands.iter().enumerate() {
        // payload · payload_from_hand = hand, by definition of the grasp.
        let back = payload * g.payload_from_hand[i];
        assert!(pose_error(hand, &back).norm() < 1e-15, "hand {i}");
        let seen = g.ref_from_payload_via_hand(i, hand);
        assert!(pose_error(&payload, &seen).norm() < 1e-15, "hand {i}");
    }
    assert!(pose_error(&payload, &g.payload_pose(&hands)).norm() < 1e-15);
    assert!(g.residual(&hands).norm() < 1e-15);

    // Hands that moved apart: the payload estimate is the midpoint of the two, and the
    // residual is the relative motion (1 cm along the left hand's own axes, here x).
    let shift = tilted(0.01, 0.0, 0.0, 0.0, 0.0, 0.0);
    let moved = [hands[0] * shift, hands[1]];
    let a = g.ref_from_payload_via_hand(0, &moved[0]);
    let mid = g.payload_pose(&moved);
    let half = 0.5 * (a.translation.vector + payload.translation.vector);
    assert!((mid.translation.vector - half).norm() < 1e-15);
    let r = g.residual(&moved);
    assert!((r.fixed_rows::<3>(0).norm() - 0.01).abs() < 1e-12, "{r}");

    // A hand that turned by 0.2 rad: the estimate's attitude is half-way (0.1 rad from each).
    let turned = [hands[0] * tilted(0.0, 0.0, 0.0, 0.2, 0.0, 0.0), hands[1]];
    let from_left = g.ref_from_payload_via_hand(0, &turned[0]);
    let mid = g.payload_pose(&turned);
    let angle = |x: &Pose, y: &Pose| (x.rotation.inverse() * y.rotation).angle();
    assert!((angle(&mid, &from_left) - 0.1).abs() < 1e-12);
    assert!((angle(&mid, &payload) - 0.1).abs() < 1e-12);
    assert!((angle(&from_left, &payload) - 0.2).abs() < 1e-12);
}

#[test]
fn one_coordinated_step_moves_both_hands_along_the_payload_motion() {
    let robot = humanoid::robot().unwrap();
    let chains = [robot.arm("left").unwrap(), robot.arm("right").unwrap()];
    let start = tilted(0.6, 0.0, 0.272, 0.0, 0.0, 0.0);
    let end = tilted(0.7, 0.0, 0.372, 0.0, 0.0, 0.3);
    let traj = QuinticPose::new(start, end, 1.0, OrientationPath::Geodesic, None).unwrap();
    // Hands on the ±y faces of a 0.4 m box, found by IK from the humanoid's natural posture.
    let grasp_frames = [
        pose(
            nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[
                Vector3::x(),
                Vector3::z(),
                -Vector3::y(),
            ])),
            Vector3::new(0.0, 0.2, 0.0),
        ),
        pose(
            nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[
                Vector3::x(),
                -Vector3::z(),
                Vector3::y(),
            ])),
            Vector3::new(0.0, -0.2, 0.0),
        ),
    ];
    let mut q0 = [SVector::<f64, 7>::zeros(); 2];
    let mut solver = IkSolver::new(Const::<7>);
    for i in 0..2 {
        let opts = IkOptions {
            restarts: 0,
            max_iterations: 200,
            ..IkOptions::default()
        };
        solver
            .solve(
                chains[i],
                &(start * grasp_frames[i]),
                &humanoid::natural_seed(i),
                &opts,
                q0[i].as_mut_slice(),
            )
            .unwrap();
    }
    let hands = [
        chains[0].fk(q0[0].as_slice()).unwrap(),
        chains[1].fk(q0[1].as_slice()).unwrap(),
    ];
    let grasp = Grasp::from_poses(&start, &hands);
    let mut c = Coordinator::new(
        chains,
        grasp,
        [q0[0].as_slice(), q0[1].as_slice()],
        ControlSettings::new(Level::Velocity),
    )
    .unwrap();
    let dt = 0.01;
    let mut state = q0.map(|q| JointState::at_rest(q.as_slice()));
    let sample = |t: f64| -> MotionState { traj.sample(t) };
    let mut t = 0.0;
    for _ in 0..50 {
        let info = c
            .step(
                &sample(t),
                &sample(t + 0.5 * dt),
                &sample(t + dt),
                [&state[0], &state[1]],
                dt,
            )
            .unwrap();
        for i in 0..2 {
            // A real step reports the arm's conditioning (a default StepInfo has σ_min = 0).
            assert!(info[i].sigma_min > 0.05, "arm {i}: σ_min {}", info[i].sigma_min);
            state[i].q.copy_from_slice(c.command(i).q);
            state[i].qd.copy_from_slice(c.command(i).qd);
        }
        t += dt;
    }
    // Half-way through the motion both hands carry the payload where it should be, to the
    // accuracy of the midpoint rule at 100 Hz (measured 3.5e-7 m and 8.4e-7 rad).
    let now = [
        chains[0].fk(state[0].q.as_slice()).unwrap(),
        chains[1].fk(state[1].q.as_slice()).unwrap(),
    ];
    let want = traj.sample(t).pose;
    for (i, hand) in now.iter().enumerate() {
        let e = pose_error(&want, &grasp.ref_from_payload_via_hand(i, hand));
        assert!(e.fixed_rows::<3>(0).norm() < 1.5e-6, "arm {i}: {e}");
        assert!(e.fixed_rows::<3>(3).norm() < 3e-6, "arm {i}: {e}");
    }
    // And they moved: the payload went 4 cm up and forward by now.
    assert!((want.translation.vector - start.translation.vector).norm() > 0.05);

    // A step refused for one arm leaves both as they were (a review: the first arm had moved,
    // and an overflowing target left NaN commands behind), and the next step goes on from there.
    let before = [0, 1].map(|i| c.command(i).q.to_vec());
    c.settings.feedback = bimanual_kinematics::control::Feedback::Measured;
    let mut bad = state.clone();
    bad[1].q[3] = f64::NAN;
    let (arm, e) = c
        .step(
            &sample(t),
            &sample(t + 0.5 * dt),
            &sample(t + dt),
            [&bad[0], &bad[1]],
            dt,
        )
        .unwrap_err();
    assert_eq!(arm, 1, "{e}");
    c.settings.feedback = bimanual_kinematics::control::Feedback::Commanded;
    let mut huge = sample(t);
    huge.linear_velocity.fill(1e308);
    huge.angular_velocity.fill(1e308);
    let (arm, e) = c.step(&huge, &huge, &huge, [&state[0], &state[1]], dt).unwrap_err();
    assert_eq!(
        (arm, &e),
        (0, &bimanual_kinematics::KinematicsError::CommandNotFinite { joint: 0 })
    );
    for (i, q) in before.iter().enumerate() {
        assert_eq!(c.command(i).q, q.as_slice(), "arm {i}");
        assert!(c.command(i).qd.iter().chain(c.command(i).qdd).all(|v| v.is_finite()));
    }
    c.step(
        &sample(t),
        &sample(t + 0.5 * dt),
        &sample(t + dt),
        [&state[0], &state[1]],
        dt,
    )
    .unwrap();
    let after = chains[0].fk(c.command(0).q).unwrap();
    let e = pose_error(&traj.sample(t + dt).pose, &grasp.ref_from_payload_via_hand(0, &after));
    assert!(e.norm() < 1e-5, "{e}");
    // An undo after a step that succeeded takes both arms back to before it, once.
    c.undo_step();
    c.undo_step();
    for (i, q) in before.iter().enumerate() {
        assert_eq!(c.command(i).q, q.as_slice(), "arm {i}");
    }
    // An undo after a failed step changes nothing (a review: arm 1, which had not stepped when
    // arm 0 failed, would have gone back to before its last step).
    let step = |c: &mut Coordinator| {
        c.step(
            &sample(t),
            &sample(t + 0.5 * dt),
            &sample(t + dt),
            [&state[0], &state[1]],
            dt,
        )
    };
    step(&mut c).unwrap();
    let stepped = [0, 1].map(|i| c.command(i).q.to_vec());
    let (arm, _) = c.step(&huge, &huge, &huge, [&state[0], &state[1]], dt).unwrap_err();
    assert_eq!(arm, 0);
    c.undo_step();
    for (i, q) in stepped.iter().enumerate() {
        assert_eq!(c.command(i).q, q.as_slice(), "arm {i}");
    }
}
