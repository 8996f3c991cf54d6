//! The humanoid's D-H model, its generated URDF and the committed URDF agree, and the model
//! has the frames, masses and efforts `docs/humanoid.md` documents.

use bimanual_humanoid::{self as humanoid, Side};
use bimanual_kinematics::rng::SplitMix64;
use bimanual_kinematics::{Chain, JacobianFrame, Pose};

fn humanoid_arm(side: &str) -> Chain {
    humanoid::robot()
        .expect("humanoid URDF loads")
        .arm(side)
        .expect("arm exists")
        .clone()
}

fn dh_arm(side: Side) -> Chain {
    humanoid::dh_arm(side).expect("D-H arm builds")
}

/// Uniform random joint vector within the limits.
fn random_q(chain: &Chain, rng: &mut SplitMix64) -> Vec<f64> {
    chain
        .lower()
        .iter()
        .zip(chain.upper())
        .map(|(&l, &u)| rng.range(l, u))
        .collect()
}

#[test]
fn committed_urdf_is_what_the_generator_writes() {
    assert!(
        humanoid::URDF == humanoid::urdf(),
        "data/humanoid.urdf is stale: run `cargo run -p bimanual-humanoid --example write_humanoid_urdf`"
    );
}

#[test]
fn dh_model_and_urdf_model_agree() {
    let mut rng = SplitMix64::new(21);
    for side in Side::BOTH {
        let dh = dh_arm(side);
        let urdf = humanoid_arm(side.name());
        assert_eq!(
            dh.joint_names().collect::<Vec<_>>(),
            urdf.joint_names().collect::<Vec<_>>()
        );
        assert_eq!(dh.lower(), urdf.lower());
        assert_eq!(dh.upper(), urdf.upper());
        for (a, b) in dh.joints().iter().zip(urdf.joints()) {
            assert_eq!(a.effort_limit_nm, b.effort_limit_nm);
            assert_eq!(a.velocity_limit_rad_s, b.velocity_limit_rad_s);
        }
        let mut worst: f64 = 0.0;
        for _ in 0..1000 {
            let q = random_q(&dh, &mut rng);
            let (a, b) = (dh.fk(&q).unwrap(), urdf.fk(&q).unwrap());
            worst = worst.max((a.to_homogeneous() - b.to_homogeneous()).amax());
            let (ja, jb) = (
                dh.jacobian(&q, JacobianFrame::Base).unwrap(),
                urdf.jacobian(&q, JacobianFrame::Base).unwrap(),
            );
            worst = worst.max((ja - jb).amax());
            // URDF link i is D-H frame i-1 turned by joint i; D-H frame i follows by Tz Tx Rx.
            let mut fa = vec![Pose::identity(); 7];
            let mut fb = vec![Pose::identity(); 7];
            dh.frames_into(&q, &mut fa).unwrap();
            urdf.frames_into(&q, &mut fb).unwrap();
            for i in 0..7 {
                let r = humanoid::DH_TABLE[i];
                use bimanual_kinematics::se3::{rot_x, rotation, translation};
                let expect = fb[i] * translation(0.0, 0.0, r.d) * translation(r.a, 0.0, 0.0) * rotation(rot_x(r.alpha));
                worst = worst.max((fa[i].to_homogeneous() - expect.to_homogeneous()).amax());
            }
        }
        assert!(worst <= 1e-12, "{}: D-H vs URDF differ by {worst:e}", side.name());
    }
}

#[test]
fn humanoid_has_sensor_hand_and_tool_frames() {
    let arm = humanoid_arm("left");
    assert_eq!(arm.base_frame(), "torso");
    assert_eq!(arm.tool_frame(), "left_tool");
    let q = [0.1, -0.2, 0.3, 0.4, -0.5, 0.6, -0.7];
    let tool = arm.fk(&q).unwrap();
    let sensor = arm.fixed_frame_pose("left_ft_sensor", &q).unwrap().unwrap();
    // The sensor sits on joint 7's axis, 0.11 m before the tool, with the same orientation.
    let sensor_from_tool = sensor.inverse() * tool;
    assert!((sensor_from_tool.translation.vector - nalgebra::Vector3::new(0.0, 0.0, 0.11)).amax() < 1e-15);
    assert!((sensor_from_tool.rotation.matrix() - nalgebra::Matrix3::identity()).amax() < 1e-15);
    let fixed = arm.fixed_frame("left_tool").unwrap();
    assert_eq!(fixed.link, 7);
    assert!(arm.fixed_frame("left_base").is_some_and(|f| f.link == 0));
}

#[test]
fn humanoid_arm_base_points_joint_one_forward() {
    for side in Side::BOTH {
        let arm = humanoid_arm(side.name());
        let j = arm.jacobian(&[0.0; 7], JacobianFrame::Base).unwrap();
        // Joint 1's axis is the torso's +x, through the shoulder at (0, ±0.30, 0.25).
        assert!((j.fixed_view::<3, 1>(3, 0) - nalgebra::Vector3::x()).amax() < 1e-15);
        let mut frames = vec![Pose::identity(); 7];
        arm.frames_into(&[0.0; 7], &mut frames).unwrap();
        let y = if side == Side::Left { 0.30 } else { -0.30 };
        assert!((frames[0].translation.vector - nalgebra::Vector3::new(0.0, y, 0.25)).amax() < 1e-15);
    }
}

#[test]
fn humanoid_masses_and_efforts_are_as_documented() {
    let arm = humanoid_arm("right");
    let masses: Vec<f64> = arm.inertials().iter().map(|i| i.mass_kg).collect();
    // Link 7 carries the flange (0.5 kg) plus the hand (1.0 kg) folded in through fixed joints.
    assert_eq!(masses, vec![2.0, 2.0, 3.5, 2.5, 1.2, 1.0, 1.5]);
    let efforts: Vec<f64> = arm.joints().iter().map(|j| j.effort_limit_nm).collect();
    assert_eq!(efforts, vec![300.0, 300.0, 300.0, 170.0, 60.0, 60.0, 60.0]);
    // 10 kg at 1.35 m from the shoulder alone needs 132 N·m; the limit covers it with margin.
    assert!(efforts[0] > 10.0 * 9.81 * 1.35 * 1.5);
    // Link 3's centre of mass is midway along the 0.5 m upper arm.
    assert!((arm.inertials()[2].com_m - nalgebra::Vector3::new(0.25, 0.0, 0.0)).amax() < 1e-15);
}
