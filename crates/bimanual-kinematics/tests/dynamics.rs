//! Inverse dynamics against physics computed independently: potential and kinetic energy by
//! finite differences of link poses, the Euler–Lagrange form of the velocity terms, and the
//! virtual-work form of a tool wrench.

mod common;

use bimanual_kinematics::dynamics::DynamicsWork;
use bimanual_kinematics::rng::SplitMix64;
use bimanual_kinematics::se3::so3_log;
use bimanual_kinematics::{Chain, JacobianFrame, Pose};
use common::*;
use nalgebra::{DMatrix, Vector3, Vector6};

const G: Vector3<f64> = Vector3::new(0.0, 0.0, -9.81);

/// World centres of mass of every link.
fn coms(arm: &Chain, q: &[f64]) -> Vec<Vector3<f64>> {
    let mut frames = vec![Pose::identity(); arm.dof()];
    arm.frames_into(q, &mut frames).unwrap();
    frames
        .iter()
        .zip(arm.inertials())
        .map(|(f, i)| (f * nalgebra::Point3::from(i.com_m)).coords)
        .collect()
}

fn potential(arm: &Chain, q: &[f64]) -> f64 {
    coms(arm, q)
        .iter()
        .zip(arm.inertials())
        .map(|(c, i)| -i.mass_kg * G.dot(c))
        .sum()
}

/// Asserts at `samples` random postures that the gravity torques are the gradient of the
/// potential energy of the links (central differences of `potential`).
fn assert_gravity_is_the_potential_gradient(arm: &Chain, rng: &mut SplitMix64, samples: usize) {
    let mut work = DynamicsWork::new(7);
    for _ in 0..samples {
        let q = random_q(arm, rng);
        let mut tau = [0.0; 7];
        arm.gravity_torques(&q, &G, &mut work, &mut tau).unwrap();
        for i in 0..7 {
            let h = 1e-6;
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[i] += h;
            qm[i] -= h;
            let dv = (potential(arm, &qp) - potential(arm, &qm)) / (2.0 * h);
            assert!((tau[i] - dv).abs() < 1e-6, "joint {i}: {} vs {dv}", tau[i]);
        }
    }
}

#[test]
fn gravity_torques_are_the_gradient_of_potential_energy() {
    assert_gravity_is_the_potential_gradient(&humanoid_arm("left"), &mut SplitMix64::new(51), 100);
}

/// `Chain::set_inertials` replaces what the dynamics uses, not only what `inertials()` returns:
/// the gravity torques of an arm given other masses, centres of mass and inertias are the
/// gradient of the potential energy those link-frame properties give.
#[test]
fn replaced_inertials_are_the_ones_the_dynamics_uses() {
    let mut arm = humanoid_arm("left");
    let heavier: Vec<_> = arm
        .inertials()
        .iter()
        .enumerate()
        .map(|(i, inertial)| bimanual_kinematics::Inertial {
            mass_kg: 2.0 * inertial.mass_kg + 0.1 * i as f64,
            com_m: inertial.com_m + Vector3::new(0.01, -0.02, 0.03 * i as f64),
            inertia_kg_m2: inertial.inertia_kg_m2 * 1.5,
        })
        .collect();
    arm.set_inertials(heavier).unwrap();
    let mut rng = SplitMix64::new(52);
    assert_gravity_is_the_potential_gradient(&arm, &mut rng, 20);
    // The mass matrix too: the links' kinetic energy with the new inertias.
    for _ in 0..10 {
        let q = random_q(&arm, &mut rng);
        let qd = random_vec(7, 1.0, &mut rng);
        let qdv = nalgebra::DVector::from_vec(qd.clone());
        let t_model = 0.5 * (qdv.transpose() * mass_matrix(&arm, &q) * &qdv)[0];
        let t_fd = kinetic_energy_by_differences(&arm, &q, &qd);
        assert!((t_model - t_fd).abs() < 1e-7 * (1.0 + t_fd), "{t_model} vs {t_fd}");
    }
}

/// Mass matrix column by column from inverse dynamics without gravity.
fn mass_matrix(arm: &Chain, q: &[f64]) -> DMatrix<f64> {
    let n = arm.dof();
    let mut work = DynamicsWork::new(n);
    let mut m = DMatrix::zeros(n, n);
    for j in 0..n {
        let mut e = vec![0.0; n];
        e[j] = 1.0;
        let mut tau = vec![0.0; n];
        arm.inverse_dynamics(q, &vec![0.0; n], &e, &Vector3::zeros(), None, &mut work, &mut tau)
            .unwrap();
        m.set_column(j, &nalgebra::DVector::from_vec(tau));
    }
    m
}

/// ½ m v_c² + ½ ωᵀ I ω of the links, with velocities from differences of link poses
/// (independent of the dynamics code).
fn kinetic_energy_by_differences(arm: &Chain, q: &[f64], qd: &[f64]) -> f64 {
    let n = arm.dof();
    let h = 1e-6;
    let shifted = |s: f64| -> Vec<f64> { q.iter().zip(qd).map(|(a, b)| a + s * b).collect() };
    let (cp, cm) = (coms(arm, &shifted(h)), coms(arm, &shifted(-h)));
    let mut fp = vec![Pose::identity(); n];
    let mut fm = vec![Pose::identity(); n];
    let mut f0 = vec![Pose::identity(); n];
    arm.frames_into(&shifted(h), &mut fp).unwrap();
    arm.frames_into(&shifted(-h), &mut fm).unwrap();
    arm.frames_into(q, &mut f0).unwrap();
    let mut t = 0.0;
    for i in 0..n {
        let inertial = arm.inertials()[i];
        let v = (cp[i] - cm[i]) / (2.0 * h);
        let w = so3_log(&(fp[i].rotation * fm[i].rotation.inverse())) / (2.0 * h);
        let r = f0[i].rotation.matrix();
        let inertia = r * inertial.inertia_kg_m2 * r.transpose();
        t += 0.5 * inertial.mass_kg * v.norm_squared() + 0.5 * w.dot(&(inertia * w));
    }
    t
}

#[test]
fn mass_matrix_gives_the_kinetic_energy_of_the_links() {
    let arm = humanoid_arm("right");
    let mut rng = SplitMix64::new(52);
    for _ in 0..50 {
        let q = random_q(&arm, &mut rng);
        let qd = random_vec(7, 1.0, &mut rng);
        let m = mass_matrix(&arm, &q);
        assert!((&m - m.transpose()).amax() < 1e-12, "M symmetric");
        let qdv = nalgebra::DVector::from_vec(qd.clone());
        let t_model = 0.5 * (qdv.transpose() * &m * &qdv)[0];
        let t_fd = kinetic_energy_by_differences(&arm, &q, &qd);
        assert!((t_model - t_fd).abs() < 1e-7 * (1.0 + t_fd), "{t_model} vs {t_fd}");
    }
}

#[test]
fn tool_wrench_maps_through_the_jacobian_transpose() {
    let arm = humanoid_arm("left");
    let mut work = DynamicsWork::new(7);
    let mut rng = SplitMix64::new(53);
    for _ in 0..100 {
        let q = random_q(&arm, &mut rng);
        let w = Vector6::from_iterator(random_vec(6, 20.0, &mut rng));
        let mut tau = [0.0; 7];
        arm.inverse_dynamics(
            &q,
            &[0.0; 7],
            &[0.0; 7],
            &Vector3::zeros(),
            Some(&w),
            &mut work,
            &mut tau,
        )
        .unwrap();
        let jt_w = arm.jacobian(&q, JacobianFrame::Base).unwrap().transpose() * w;
        for i in 0..7 {
            assert!((tau[i] - jt_w[i]).abs() < 1e-12, "{} vs {}", tau[i], jt_w[i]);
        }
    }
}

/// C(q, q̇) q̇ (N·m): the inverse dynamics without gravity at q̈ = 0.
fn velocity_torques(arm: &Chain, q: &[f64], qd: &[f64]) -> [f64; 7] {
    let mut c = [0.0; 7];
    arm.inverse_dynamics(
        q,
        qd,
        &[0.0; 7],
        &Vector3::zeros(),
        None,
        &mut DynamicsWork::new(7),
        &mut c,
    )
    .unwrap();
    c
}

/// Ṁ along q̇, by a central difference of M.
fn mass_matrix_rate(arm: &Chain, q: &[f64], qd: &[f64]) -> DMatrix<f64> {
    let h = 1e-6;
    let along = |s: f64| q.iter().zip(qd).map(|(a, b)| a + s * b).collect::<Vec<_>>();
    (mass_matrix(arm, &along(h)) - mass_matrix(arm, &along(-h))) / (2.0 * h)
}

#[test]
fn coriolis_terms_conserve_energy() {
    // With no gravity and no torque the arm coasts: d/dt (½ q̇ᵀ M q̇) = q̇ᵀ τ = 0 when
    // τ = ID(q, q̇, q̈) is zero, i.e. q̈ = −M⁻¹ C q̇. Check q̇ᵀ (Ṁ/2 q̇ − C q̇) = 0 by computing
    // C q̇ = ID(q, q̇, 0) and Ṁ by differences.
    let arm = humanoid_arm("right");
    let mut rng = SplitMix64::new(54);
    for _ in 0..50 {
        let q = random_q(&arm, &mut rng);
        let qd = random_vec(7, 1.5, &mut rng);
        let c = velocity_torques(&arm, &q, &qd);
        let mdot = mass_matrix_rate(&arm, &q, &qd);
        let v = nalgebra::DVector::from_vec(qd.clone());
        let lhs = 0.5 * (v.transpose() * &mdot * &v)[0];
        let rhs: f64 = qd.iter().zip(&c).map(|(a, b)| a * b).sum();
        assert!((lhs - rhs).abs() < 1e-6 * (1.0 + rhs.abs()), "{lhs} vs {rhs}");
    }
}

#[test]
fn coriolis_terms_are_the_euler_lagrange_terms_of_the_kinetic_energy() {
    // Without gravity and at q̈ = 0 the torques are C(q, q̇) q̇ = Ṁ q̇ − ∂T/∂q with
    // T = ½ q̇ᵀ M(q) q̇ (Euler–Lagrange). M at zero velocity involves no velocity term and is
    // checked against the links' kinetic energy above; Ṁ q̇ and ∂T/∂q come from differences of
    // it. Unlike energy conservation this sees every velocity-product term, the links'
    // gyroscopic ω × Iω included (it does no work, so energy alone cannot tell its sign).
    let arm = humanoid_arm("left");
    let mut rng = SplitMix64::new(55);
    let mut worst = 0.0f64;
    for _ in 0..30 {
        let q = random_q(&arm, &mut rng);
        let qd = random_vec(7, 1.5, &mut rng);
        let c = velocity_torques(&arm, &q, &qd);
        let v = nalgebra::DVector::from_vec(qd.clone());
        let h = 1e-6;
        let mdot_qd = mass_matrix_rate(&arm, &q, &qd) * &v;
        for j in 0..7 {
            let kinetic = |s: f64| {
                let mut qs = q.clone();
                qs[j] += s;
                0.5 * (v.transpose() * mass_matrix(&arm, &qs) * &v)[0]
            };
            let dt_dq = (kinetic(h) - kinetic(-h)) / (2.0 * h);
            worst = worst.max((c[j] - (mdot_qd[j] - dt_dq)).abs());
        }
    }
    // Measured: 2.6e-9 N·m (finite differences). With the sign of the links' ω × Iω flipped:
    // 0.23 N·m.
    assert!(worst < 1e-7, "C q̇ off by {worst} N·m");
}
