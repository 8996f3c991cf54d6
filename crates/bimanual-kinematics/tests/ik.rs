//! Position IK on the humanoid arm: convergence rate and accuracy on random reachable poses,
//! warm starts, limits, and failure on unreachable targets.

mod common;

use bimanual_kinematics::rng::SplitMix64;
use bimanual_kinematics::se3::{pose, pose_error, rot_x};
use bimanual_kinematics::{IkOptions, IkSolver, KinematicsError};
use common::*;
use nalgebra::{Const, Vector3};

#[test]
fn ik_converges_on_random_reachable_poses_from_a_cold_start() {
    let arm = humanoid_arm("left");
    let mut solver = IkSolver::new(Const::<7>);
    let opts = IkOptions::default();
    let mut rng = SplitMix64::new(31);
    let (mut ok, mut iters, mut restarts) = (0, 0, 0);
    let trials = 1000;
    let mut q = [0.0; 7];
    for _ in 0..trials {
        let q_true = random_q(&arm, &mut rng);
        let target = arm.fk(&q_true).unwrap();
        if let Ok(report) = solver.solve(&arm, &target, &[0.0; 7], &opts, &mut q) {
            // The residual is re-measured independently of the solver's own bookkeeping.
            let e = pose_error(&target, &arm.fk(&q).unwrap());
            assert!(
                e.fixed_rows::<3>(0).norm() <= 1e-10 && e.fixed_rows::<3>(3).norm() <= 1e-10,
                "{e}"
            );
            assert!(report.residual_m <= 1e-10 && report.residual_rad <= 1e-10);
            arm.check_within_limits("solution", &q, 0.0).unwrap();
            ok += 1;
            iters += report.iterations;
            restarts += report.restarts;
        }
    }
    let rate = ok as f64 / trials as f64;
    eprintln!(
        "IK: {ok}/{trials} converged, {:.1} iterations and {:.2} restarts on average",
        iters as f64 / ok as f64,
        restarts as f64 / ok as f64
    );
    assert!(rate >= 0.995, "only {ok}/{trials} converged");
}

#[test]
fn warm_start_converges_in_few_iterations_and_stays_close() {
    let arm = humanoid_arm("right");
    let mut solver = IkSolver::new(Const::<7>);
    let mut rng = SplitMix64::new(32);
    let mut q = [0.0; 7];
    for _ in 0..200 {
        let q0 = random_q(&arm, &mut rng).iter().map(|v| v * 0.8).collect::<Vec<_>>();
        // A reachable target a small joint step away, as one control period of RMPC would ask
        // (a Cartesian offset could leave the workspace when the arm is stretched).
        let t0 = arm.fk(&q0).unwrap();
        let q_near: Vec<f64> = q0
            .iter()
            .zip(random_vec(7, 2e-3, &mut rng))
            .map(|(a, d)| a + d)
            .collect();
        let target = arm.fk(&q_near).unwrap();
        let report = solver.solve(&arm, &target, &q0, &IkOptions::default(), &mut q).unwrap();
        assert_eq!(report.restarts, 0);
        assert!(report.iterations <= 5, "{} iterations", report.iterations);
        // The damped minimum-norm steps move about as little as the first-order least-norm
        // answer J⁺e does (computed here by SVD, independently of the solver).
        let dist: f64 = q.iter().zip(&q0).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt();
        let j = arm.jacobian(&q0, bimanual_kinematics::JacobianFrame::Base).unwrap();
        let e = pose_error(&target, &t0);
        let least_norm = j.svd(true, true).pseudo_inverse(1e-12).unwrap() * e;
        let known: f64 = q_near.iter().zip(&q0).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt();
        let sv = arm.singular_values(&q0).unwrap();
        // No farther than the solution we know, and (away from singularities, where second-order
        // terms stay small) within 5 % of the first-order least-norm step.
        assert!(
            dist <= known * (1.0 + 1e-6),
            "moved {dist} rad, a solution {known} rad away exists"
        );
        if sv[5] > 0.01 {
            assert!(
                dist <= 1.05 * least_norm.norm(),
                "moved {dist} rad, J⁺e is {}",
                least_norm.norm()
            );
        }
    }
}

#[test]
fn unreachable_target_is_an_error_with_the_residual() {
    let arm = humanoid_arm("left");
    let mut solver = IkSolver::new(Const::<7>);
    let far = pose(rot_x(0.0), Vector3::new(3.0, 0.0, 0.0));
    let mut q = [0.0; 7];
    let opts = IkOptions {
        restarts: 3,
        ..Default::default()
    };
    let residual = match solver.solve(&arm, &far, &[0.0; 7], &opts, &mut q) {
        Err(KinematicsError::IkNotConverged { residual_m, .. }) => {
            // The arm reaches 1.15 m from the shoulder at (0, 0.3, 0.25): at best 3 - ~1.2 m short.
            assert!(residual_m > 1.6 && residual_m < 2.0, "{residual_m}");
            residual_m
        }
        other => panic!("expected IkNotConverged, got {other:?}"),
    };
    // The output holds the best start's answer, within the limits, and its miss is the one
    // reported (the position-level controller commands it).
    arm.check_within_limits("q", &q, 0.0).unwrap();
    let miss = (arm.fk(&q).unwrap().translation.vector - far.translation.vector).norm();
    assert!((miss - residual).abs() < 1e-12, "{miss} against {residual}");
}

#[test]
fn bad_ik_arguments_are_typed_errors() {
    let arm = humanoid_arm("left");
    let mut solver = IkSolver::new(Const::<7>);
    let target = arm.fk(&[0.1; 7]).unwrap();
    let mut q = [0.0; 7];
    let mut q0 = [0.0; 7];
    q0[3] = 3.0; // limit is ±150° = ±2.618 rad
    let e = solver
        .solve(&arm, &target, &q0, &IkOptions::default(), &mut q)
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "q0: joint 'left_j4' is at 3.000000 rad, outside its limits [-2.617994, 2.617994] rad"
    );
    let e = solver
        .solve(&arm, &target, &[0.0; 6], &IkOptions::default(), &mut q)
        .unwrap_err();
    assert_eq!(
        e,
        KinematicsError::WrongLength {
            what: "q0",
            expected: 7,
            got: 6
        }
    );
    let e = solver
        .solve(&arm, &target, &[f64::NAN; 7], &IkOptions::default(), &mut q)
        .unwrap_err();
    assert!(matches!(
        e,
        KinematicsError::NonFinite {
            what: "q0",
            index: 0,
            ..
        }
    ));
    let mut bad = target;
    bad.translation.x = f64::INFINITY;
    let e = solver
        .solve(&arm, &bad, &[0.0; 7], &IkOptions::default(), &mut q)
        .unwrap_err();
    assert!(matches!(
        e,
        KinematicsError::NonFinite {
            what: "target pose",
            index: 9,
            ..
        }
    ));
}
