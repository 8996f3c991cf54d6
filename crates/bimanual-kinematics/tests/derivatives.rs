//! Jacobians and their time derivatives against finite differences of forward kinematics,
//! and against a closed-form planar arm.

mod common;

use bimanual_kinematics::rng::SplitMix64;
use bimanual_kinematics::se3::so3_log;
use bimanual_kinematics::{Chain, DhConvention, DhRow, JacobianFrame, Pose};
use common::*;
use nalgebra::{Dyn, Matrix6xX, OMatrix, SMatrix, U6, Vector6};

/// Central difference of the tool pose along direction `dir` in joint space: (v; ω) in base.
fn fd_twist(chain: &Chain, q: &[f64], dir: &[f64], h: f64) -> Vector6<f64> {
    let shift = |s: f64| -> Pose {
        let qs: Vec<f64> = q.iter().zip(dir).map(|(a, d)| a + s * d).collect();
        chain.fk(&qs).unwrap()
    };
    let (plus, minus) = (shift(h), shift(-h));
    let v = (plus.translation.vector - minus.translation.vector) / (2.0 * h);
    let w = so3_log(&(plus.rotation * minus.rotation.inverse())) / (2.0 * h);
    Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
}

#[test]
fn jacobian_matches_central_differences_of_fk() {
    let chain = humanoid_arm("left");
    let mut rng = SplitMix64::new(11);
    let mut worst: f64 = 0.0;
    for _ in 0..200 {
        let q = random_q(&chain, &mut rng);
        let j = chain.jacobian(&q, JacobianFrame::Base).unwrap();
        for i in 0..7 {
            let mut dir = vec![0.0; 7];
            dir[i] = 1.0;
            let fd = fd_twist(&chain, &q, &dir, 1e-6);
            worst = worst.max((j.column(i) - fd).amax());
        }
    }
    assert!(worst <= 1e-7, "worst |J - FD| = {worst:e}");
}

#[test]
fn body_jacobian_is_base_jacobian_in_tool_axes() {
    let chain = humanoid_arm("right");
    let mut rng = SplitMix64::new(12);
    for _ in 0..100 {
        let q = random_q(&chain, &mut rng);
        let tool = chain.fk(&q).unwrap();
        let jb = chain.jacobian(&q, JacobianFrame::Body).unwrap();
        // Independent route: a small joint step seen in the tool frame, log(T⁻¹ T(q + h eᵢ)).
        for i in 0..7 {
            let h = 1e-6;
            let mut qp = q.clone();
            qp[i] += h;
            let mut qm = q.clone();
            qm[i] -= h;
            let (tp, tm) = (chain.fk(&qp).unwrap(), chain.fk(&qm).unwrap());
            let rt = tool.rotation.inverse();
            let v = rt * (tp.translation.vector - tm.translation.vector) / (2.0 * h);
            let w = so3_log(&(tm.rotation.inverse() * tp.rotation)) / (2.0 * h);
            let col = jb.column(i);
            assert!((col.fixed_rows::<3>(0) - v).amax() < 1e-7);
            assert!((col.fixed_rows::<3>(3) - w).amax() < 1e-7);
        }
    }
}

fn fd_jacobian_dot(chain: &Chain, q: &[f64], qd: &[f64], frame: JacobianFrame) -> Matrix6xX<f64> {
    let h = 1e-6;
    let at = |s: f64| {
        let qs: Vec<f64> = q.iter().zip(qd).map(|(a, d)| a + s * d).collect();
        chain.jacobian(&qs, frame).unwrap()
    };
    (at(h) - at(-h)) / (2.0 * h)
}

#[test]
fn jacobian_dot_matches_differences_of_jacobian_both_frames() {
    let chain = humanoid_arm("left");
    let mut rng = SplitMix64::new(13);
    let mut worst: f64 = 0.0;
    for k in 0..200 {
        let q = random_q(&chain, &mut rng);
        let qd = random_vec(7, 2.0, &mut rng);
        let frame = if k % 2 == 0 {
            JacobianFrame::Base
        } else {
            JacobianFrame::Body
        };
        let mut j = OMatrix::<f64, U6, Dyn>::zeros(7);
        let mut jd = OMatrix::<f64, U6, Dyn>::zeros(7);
        chain.jacobian_dot_into(&q, &qd, frame, &mut j, &mut jd).unwrap();
        assert_eq!(
            j,
            chain.jacobian(&q, frame).unwrap(),
            "J from jacobian_dot_into equals jacobian()"
        );
        worst = worst.max((jd - fd_jacobian_dot(&chain, &q, &qd, frame)).amax());
    }
    assert!(worst <= 1e-6, "worst |J̇ - FD| = {worst:e}");
}

#[test]
fn bias_acceleration_and_twist_agree_with_the_matrices() {
    let chain = humanoid_arm("right");
    let mut rng = SplitMix64::new(14);
    for _ in 0..200 {
        let q = random_q(&chain, &mut rng);
        let qd = random_vec(7, 2.0, &mut rng);
        let mut j = SMatrix::<f64, 6, 7>::zeros();
        let mut jd = SMatrix::<f64, 6, 7>::zeros();
        chain
            .jacobian_dot_into(&q, &qd, JacobianFrame::Base, &mut j, &mut jd)
            .unwrap();
        let qdv = nalgebra::SVector::<f64, 7>::from_column_slice(&qd);
        let (bias, _) = chain.bias_acceleration(&q, &qd).unwrap();
        assert!((bias - jd * qdv).amax() < 1e-12, "{}", (bias - jd * qdv).amax());
        let (twist, _) = chain.tool_twist(&q, &qd).unwrap();
        assert!((twist - j * qdv).amax() < 1e-12);
    }
}

#[test]
fn bias_acceleration_is_the_second_difference_of_the_tool_path() {
    // Along q(t) = q + t q̇ (q̈ = 0) the tool's classical acceleration is J̇q̇.
    let chain = humanoid_arm("left");
    let mut rng = SplitMix64::new(15);
    for _ in 0..100 {
        let q = random_q(&chain, &mut rng);
        let qd = random_vec(7, 1.5, &mut rng);
        let h = 1e-4;
        let p = |s: f64| {
            let qs: Vec<f64> = q.iter().zip(&qd).map(|(a, d)| a + s * d).collect();
            chain.fk(&qs).unwrap().translation.vector
        };
        let acc = (p(h) - 2.0 * p(0.0) + p(-h)) / (h * h);
        let (bias, _) = chain.bias_acceleration(&q, &qd).unwrap();
        assert!(
            (bias.fixed_rows::<3>(0) - acc).amax() < 1e-5,
            "{}",
            (bias.fixed_rows::<3>(0) - acc).amax()
        );
    }
}

#[test]
fn planar_two_link_arm_matches_closed_form() {
    let (a1, a2) = (0.7, 0.4);
    let rows = [
        DhRow {
            a: a1,
            alpha: 0.0,
            d: 0.0,
            theta0: 0.0,
        },
        DhRow {
            a: a2,
            alpha: 0.0,
            d: 0.0,
            theta0: 0.0,
        },
    ];
    let chain = Chain::from_dh(&rows, DhConvention::Standard, Pose::identity(), Pose::identity(), None).unwrap();
    let mut rng = SplitMix64::new(16);
    for _ in 0..100 {
        let (q1, q2) = (rng.range(-3.0, 3.0), rng.range(-3.0, 3.0));
        let (qd1, qd2) = (rng.range(-2.0, 2.0), rng.range(-2.0, 2.0));
        let t = chain.fk(&[q1, q2]).unwrap();
        let (c1, s1, c12, s12) = (q1.cos(), q1.sin(), (q1 + q2).cos(), (q1 + q2).sin());
        assert!((t.translation.x - (a1 * c1 + a2 * c12)).abs() < 1e-15);
        assert!((t.translation.y - (a1 * s1 + a2 * s12)).abs() < 1e-15);
        let j = chain.jacobian(&[q1, q2], JacobianFrame::Base).unwrap();
        let expect = [[-a1 * s1 - a2 * s12, -a2 * s12], [a1 * c1 + a2 * c12, a2 * c12]];
        for r in 0..2 {
            for c in 0..2 {
                assert!((j[(r, c)] - expect[r][c]).abs() < 1e-15);
            }
        }
        assert_eq!(j[(5, 0)], 1.0);
        // ẍ = -(a1 c1 q̇1² + a2 c12 (q̇1+q̇2)²) with q̈ = 0.
        let (bias, _) = chain.bias_acceleration(&[q1, q2], &[qd1, qd2]).unwrap();
        let w12 = qd1 + qd2;
        assert!((bias[0] + a1 * c1 * qd1 * qd1 + a2 * c12 * w12 * w12).abs() < 1e-14);
        assert!((bias[1] + a1 * s1 * qd1 * qd1 + a2 * s12 * w12 * w12).abs() < 1e-14);
        // Singular values from JᵀJ worked out by hand: rows x, y and ωz are the only non-zero ones.
        let (a, b, c, d) = (expect[0][0], expect[1][0], expect[0][1], expect[1][1]);
        let (g11, g12, g22) = (a * a + b * b + 1.0, a * c + b * d + 1.0, c * c + d * d + 1.0);
        let sv = chain.singular_values(&[q1, q2]).unwrap();
        assert!((sv[0] * sv[0] + sv[1] * sv[1] - (g11 + g22)).abs() < 1e-12);
        assert!((sv[0] * sv[1] - (g11 * g22 - g12 * g12).sqrt()).abs() < 1e-12);
        assert_eq!(
            chain.manipulability(&[q1, q2]).unwrap(),
            0.0,
            "a 2-joint arm has rank 2 < 6"
        );
    }
}

#[test]
fn modified_dh_equals_the_equivalent_standard_table() {
    // A standard chain T = Π Rz(θi) Tz(di) Tx(ai) Rx(αi) regrouped as Craig's
    // Π Rx(α_{i-1}) Tx(a_{i-1}) Rz(θi) Tz(di), with the last row's Tx Rx moved to the tool.
    let std_rows = [
        DhRow {
            a: 0.1,
            alpha: 0.5,
            d: 0.2,
            theta0: 0.1,
        },
        DhRow {
            a: 0.3,
            alpha: -1.0,
            d: 0.05,
            theta0: -0.2,
        },
        DhRow {
            a: 0.25,
            alpha: 0.7,
            d: -0.1,
            theta0: 0.3,
        },
    ];
    let mod_rows = [
        DhRow {
            a: 0.0,
            alpha: 0.0,
            d: 0.2,
            theta0: 0.1,
        },
        DhRow {
            a: 0.1,
            alpha: 0.5,
            d: 0.05,
            theta0: -0.2,
        },
        DhRow {
            a: 0.3,
            alpha: -1.0,
            d: -0.1,
            theta0: 0.3,
        },
    ];
    let last = std_rows[2];
    let tool = bimanual_kinematics::se3::translation(last.a, 0.0, 0.0)
        * bimanual_kinematics::se3::rotation(bimanual_kinematics::se3::rot_x(last.alpha));
    let s = Chain::from_dh(
        &std_rows,
        DhConvention::Standard,
        Pose::identity(),
        Pose::identity(),
        None,
    )
    .unwrap();
    let m = Chain::from_dh(&mod_rows, DhConvention::Modified, Pose::identity(), tool, None).unwrap();
    let mut rng = SplitMix64::new(17);
    for _ in 0..100 {
        let q = random_vec(3, 3.0, &mut rng);
        let (a, b) = (s.fk(&q).unwrap(), m.fk(&q).unwrap());
        assert!((a.to_homogeneous() - b.to_homogeneous()).amax() < 1e-14);
        let (ja, jb) = (
            s.jacobian(&q, JacobianFrame::Base).unwrap(),
            m.jacobian(&q, JacobianFrame::Base).unwrap(),
        );
        assert!((ja - jb).amax() < 1e-14);
    }
}

#[test]
fn standard_dh_frames_are_the_dh_products() {
    use bimanual_kinematics::se3::{rot_x, rot_z, rotation, translation};
    let rows = bimanual_humanoid::DH_TABLE;
    let chain = Chain::from_dh(&rows, DhConvention::Standard, Pose::identity(), Pose::identity(), None).unwrap();
    let mut rng = SplitMix64::new(18);
    let q = random_vec(7, 2.0, &mut rng);
    let mut frames = vec![Pose::identity(); 7];
    let tool = chain.frames_into(&q, &mut frames).unwrap();
    let mut t = Pose::identity();
    for (i, r) in rows.iter().enumerate() {
        t = t
            * rotation(rot_z(q[i] + r.theta0))
            * translation(0.0, 0.0, r.d)
            * translation(r.a, 0.0, 0.0)
            * rotation(rot_x(r.alpha));
        assert!((frames[i].to_homogeneous() - t.to_homogeneous()).amax() < 1e-15);
    }
    assert!((tool.to_homogeneous() - t.to_homogeneous()).amax() < 1e-15);
}

/// The fused pass gives, bit for bit, what `jacobian_into` and `bias_acceleration` give, in
/// both frames, on both humanoid arms.
#[test]
fn jacobian_and_bias_in_one_pass_equal_the_two_calls() {
    let mut rng = SplitMix64::new(17);
    for side in ["left", "right"] {
        let chain = humanoid_arm(side);
        for _ in 0..100 {
            let q = random_q(&chain, &mut rng);
            let qd = random_vec(7, 3.0, &mut rng);
            for frame in [JacobianFrame::Base, JacobianFrame::Body] {
                let mut j = SMatrix::<f64, 6, 7>::zeros();
                let tool = chain.jacobian_into(&q, frame, &mut j).unwrap();
                let (bias, tool_b) = chain.bias_acceleration(&q, &qd).unwrap();
                let mut j2 = SMatrix::<f64, 6, 7>::repeat(f64::NAN);
                let (bias2, tool2) = chain.jacobian_and_bias_into(&q, &qd, frame, &mut j2).unwrap();
                let bits = |m: &[f64]| m.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(j2.as_slice()), bits(j.as_slice()), "{side} {frame:?}");
                assert_eq!(bits(bias2.as_slice()), bits(bias.as_slice()), "{side}");
                for t in [&tool, &tool_b] {
                    assert_eq!(
                        bits(tool2.to_homogeneous().as_slice()),
                        bits(t.to_homogeneous().as_slice())
                    );
                }
            }
        }
    }
    // Wrong sizes and non-finite rates are errors, as in the two calls.
    let chain = humanoid_arm("left");
    let q = [0.1; 7];
    let mut j = SMatrix::<f64, 6, 7>::zeros();
    assert!(
        chain
            .jacobian_and_bias_into(&q, &[0.0; 6], JacobianFrame::Base, &mut j)
            .is_err()
    );
    assert!(
        chain
            .jacobian_and_bias_into(&q[..6], &[0.0; 7], JacobianFrame::Base, &mut j)
            .is_err()
    );
    let mut qd = [0.0; 7];
    qd[3] = f64::NAN;
    assert!(
        chain
            .jacobian_and_bias_into(&q, &qd, JacobianFrame::Base, &mut j)
            .is_err()
    );
    let mut narrow = SMatrix::<f64, 6, 6>::zeros();
    assert!(
        chain
            .jacobian_and_bias_into(&q, &[0.0; 7], JacobianFrame::Base, &mut narrow)
            .is_err()
    );
}
