//! The humanoid's D-H model, its generated URDF and the committed URDF agree; URDF loading
//! rejects malformed input with errors that name the element.

mod common;

use bimanual_kinematics::humanoid::{self, Side};
use bimanual_kinematics::rng::SplitMix64;
use bimanual_kinematics::{JacobianFrame, ModelError, Pose, Robot};
use common::*;

#[test]
fn committed_urdf_is_what_the_generator_writes() {
    assert!(
        humanoid::URDF == humanoid::urdf(),
        "assets/robots/humanoid.urdf is stale: run `cargo run -p bimanual-kinematics --example write_humanoid_urdf`"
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
            assert_eq!(a.effort_limit, b.effort_limit);
            assert_eq!(a.velocity_limit, b.velocity_limit);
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
    assert_eq!(arm.base_name(), "torso");
    assert_eq!(arm.tool_name(), "left_tool");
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
    let masses: Vec<f64> = arm.inertials().iter().map(|i| i.mass).collect();
    // Link 7 carries the flange (0.5 kg) plus the hand (1.0 kg) folded in through fixed joints.
    assert_eq!(masses, vec![2.0, 2.0, 3.5, 2.5, 1.2, 1.0, 1.5]);
    let efforts: Vec<f64> = arm.joints().iter().map(|j| j.effort_limit).collect();
    assert_eq!(efforts, vec![300.0, 300.0, 300.0, 170.0, 60.0, 60.0, 60.0]);
    // 10 kg at 1.35 m from the shoulder alone needs 132 N·m; the limit covers it with margin.
    assert!(efforts[0] > 10.0 * 9.81 * 1.35 * 1.5);
    // Link 3's centre of mass is midway along the 0.5 m upper arm.
    assert!((arm.inertials()[2].com - nalgebra::Vector3::new(0.25, 0.0, 0.0)).amax() < 1e-15);
}

fn load(text: &str, base: &str, tip: &str) -> Result<Robot, ModelError> {
    Robot::from_urdf_str(text, &[("arm", base, tip)])
}

const TWO_LINK: &str = r#"<robot name="r">
  <link name="base"/><link name="a"/><link name="b"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
  <joint name="j2" type="continuous"><parent link="a"/><child link="b"/><origin xyz="0.5 0 0"/><axis xyz="0 0 -1"/></joint>
</robot>"#;

#[test]
fn urdf_with_arbitrary_axes_matches_closed_form() {
    let r = load(TWO_LINK, "base", "b").unwrap();
    let arm = r.arm("arm").unwrap();
    assert_eq!(arm.lower()[1], f64::NEG_INFINITY, "continuous joint is unlimited");
    let (q1, q2) = (0.3, -0.8);
    let t = arm.fk(&[q1, q2]).unwrap();
    // Rotation about +y by q1 moves (0.5, 0, 0) to (0.5 cos q1, 0, -0.5 sin q1).
    assert!((t.translation.vector - nalgebra::Vector3::new(0.5 * q1.cos(), 0.0, -0.5 * q1.sin())).amax() < 1e-15);
    let expect_rot = bimanual_kinematics::se3::rot_y(q1) * bimanual_kinematics::se3::rot_z(-q2);
    assert!((t.rotation.matrix() - expect_rot.matrix()).amax() < 1e-15);
    let mut frames = vec![Pose::identity(); 2];
    arm.frames_into(&[q1, q2], &mut frames).unwrap();
    assert!(
        (frames[1].to_homogeneous() - t.to_homogeneous()).amax() < 1e-15,
        "link b is the tool"
    );
}

#[test]
fn urdf_errors_name_the_problem() {
    let err = |text: &str, base: &str, tip: &str| load(text, base, tip).unwrap_err().to_string();
    assert_eq!(err(TWO_LINK, "base", "nope"), "URDF link 'nope' does not exist");
    assert!(err("<robot name='x'><link name='a'>", "a", "a").starts_with("URDF could not be parsed"));
    assert!(err("not xml at all", "a", "a").starts_with("URDF could not be parsed"));
    let prismatic = TWO_LINK.replace(r#"type="continuous""#, r#"type="prismatic""#).replace(
        "<axis xyz=\"0 0 -1\"/>",
        "<axis xyz=\"0 0 -1\"/><limit lower='0' upper='1' effort='1' velocity='1'/>",
    );
    assert_eq!(
        err(&prismatic, "base", "b"),
        "URDF joint 'j2' has type prismatic, which bimanual does not support (only revolute, continuous and fixed)"
    );
    let dangling = TWO_LINK.replace(r#"<child link="b"/>"#, r#"<child link="ghost"/>"#);
    assert_eq!(
        err(&dangling, "base", "a"),
        "URDF joint 'j2': child link 'ghost' does not exist"
    );
    assert_eq!(
        err(TWO_LINK, "b", "a"),
        "URDF link 'a' is not below 'b': no chain joins them"
    );
    let zero_axis = TWO_LINK.replace(r#"<axis xyz="0 1 0"/>"#, r#"<axis xyz="0 0 0"/>"#);
    assert_eq!(err(&zero_axis, "base", "b"), "URDF joint 'j1': axis has zero length");
    let bad_limits = TWO_LINK.replace(r#"lower="-1" upper="1""#, r#"lower="1" upper="-1""#);
    assert_eq!(
        err(&bad_limits, "base", "b"),
        "URDF joint 'j1': limit lower 1 rad > upper -1 rad"
    );
    let nan = TWO_LINK.replace(r#"<origin xyz="0.5 0 0"/>"#, r#"<origin xyz="nan 0 0"/>"#);
    assert_eq!(
        err(&nan, "base", "b"),
        "URDF joint 'j2': origin or axis contains NaN or infinity"
    );
    let two_parents = TWO_LINK.replace(
        "</robot>",
        r#"<joint name="j3" type="fixed"><parent link="base"/><child link="b"/></joint></robot>"#,
    );
    assert_eq!(
        err(&two_parents, "base", "b"),
        "URDF link 'b': is the child of two joints, 'j2' and 'j3'"
    );
    let only_fixed = r#"<robot name="r"><link name="base"/><link name="a"/><joint name="f" type="fixed"><parent link="base"/><child link="a"/></joint></robot>"#;
    assert_eq!(
        err(only_fixed, "base", "a"),
        "URDF chain 'base' → 'a': has no revolute joints"
    );
}
