//! URDF loading: arbitrary axes match the closed form, and malformed input is rejected with
//! errors that name the element. (The humanoid's own model tests live in bimanual-humanoid.)

use bimanual_kinematics::{ModelError, Pose, Robot};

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
    // A review: a NaN limit was reported as "limit lower NaN rad > upper 1 rad".
    for (written, side) in [
        (r#"lower="nan" upper="1""#, "lower"),
        (r#"lower="-1" upper="NaN""#, "upper"),
    ] {
        let nan_limit = TWO_LINK.replace(r#"lower="-1" upper="1""#, written);
        assert_eq!(
            err(&nan_limit, "base", "b"),
            format!("URDF joint 'j1': <limit {side}> is not a number (NaN)")
        );
    }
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
