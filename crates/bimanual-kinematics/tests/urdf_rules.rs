//! URDF rules beyond urdf-rs's own parsing: mimic joints on a chain, velocity and effort
//! limits, rigid-body inertia, kinematic loops, and where malformed XML goes wrong. Each error
//! names the element at fault.

use bimanual_humanoid as humanoid;
use bimanual_kinematics::urdf::{chain_from_urdf, parse};
use bimanual_kinematics::{ModelError, Robot};

/// base → a (revolute j1) → b (continuous j2), plus a gripper finger hanging off b.
const ARM: &str = r#"<robot name="r">
  <link name="base"/><link name="a"/><link name="b"/><link name="finger"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
  <joint name="j2" type="continuous"><parent link="a"/><child link="b"/><origin xyz="0.5 0 0"/><axis xyz="0 0 1"/></joint>
  <joint name="finger_joint" type="revolute"><parent link="b"/><child link="finger"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.5" effort="5" velocity="2"/></joint>
</robot>"#;

fn load(text: &str, tip: &str) -> Result<Robot, ModelError> {
    Robot::from_urdf_str(text, &[("arm", "base", tip)])
}

fn err(text: &str, tip: &str) -> String {
    load(text, tip).unwrap_err().to_string()
}

#[test]
fn the_fixture_loads() {
    let r = load(ARM, "finger").unwrap();
    let arm = r.arm("arm").unwrap();
    assert_eq!(arm.joint_names().collect::<Vec<_>>(), ["j1", "j2", "finger_joint"]);
}

#[test]
fn mimic_joint_on_the_chain_is_rejected_by_name() {
    let mimic = ARM.replace(
        r#"<axis xyz="0 0 1"/></joint>"#,
        r#"<axis xyz="0 0 1"/><mimic joint="j1" multiplier="2"/></joint>"#,
    );
    assert_eq!(
        err(&mimic, "b"),
        "URDF joint 'j2': mimics 'j1'; bimanual does not support mimic joints on an arm chain (lock it or remove the mimic)"
    );
}

#[test]
fn mimic_joint_off_the_chain_is_accepted() {
    let finger_mimics = ARM.replace(
        r#"effort="5" velocity="2"/></joint>"#,
        r#"effort="5" velocity="2"/><mimic joint="j2"/></joint>"#,
    );
    let r = load(&finger_mimics, "b").unwrap();
    assert_eq!(r.arm("arm").unwrap().dof(), 2);
    // The same joint on the chain is refused.
    assert!(err(&finger_mimics, "finger").starts_with("URDF joint 'finger_joint': mimics 'j2';"));
}

#[test]
fn a_mimic_off_the_chain_is_locked_where_its_master_is() {
    // A review: a finger mimicking one locked at 0.03 stayed at 0, its frames 3 cm off.
    let two_fingers = ARM
        .replace(r#"<link name="finger"/>"#, r#"<link name="finger"/><link name="finger2"/>"#)
        .replace(
            "</robot>",
            r#"<joint name="finger2_joint" type="prismatic"><parent link="b"/><child link="finger2"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="5" velocity="2"/><mimic joint="finger_joint" multiplier="2" offset="0.1"/></joint>
</robot>"#,
        );
    let spec = [bimanual_kinematics::robot::ArmSpec {
        name: "arm".into(),
        base_link: "base".into(),
        tip_link: "b".into(),
        tip_from_tool: None,
    }];
    let finger2_z = |locked: Vec<(String, f64)>| {
        let overrides = bimanual_kinematics::urdf::Overrides {
            locked,
            limits: Vec::new(),
        };
        let r = Robot::from_urdf_with(&two_fingers, &spec, &overrides).unwrap();
        let (_, pose) = r.arm("arm").unwrap().frame_on_link("finger2").unwrap();
        (pose.translation.z, r.notes().join("\n"))
    };
    // The master locked by the user at 0.2: the mimic at 2 · 0.2 + 0.1.
    let (z, notes) = finger2_z(vec![("finger_joint".into(), 0.2)]);
    assert!((z - 0.5).abs() < 1e-12, "{z}");
    assert!(notes.contains("finger2_joint at 0.5"), "{notes}");
    // Both left to the automatic lock: the master at 0, the mimic at its offset.
    let (z, _) = finger2_z(Vec::new());
    assert!((z - 0.1).abs() < 1e-12, "{z}");
    // The user's own lock of the mimic wins.
    let (z, _) = finger2_z(vec![("finger_joint".into(), 0.2), ("finger2_joint".into(), 0.0)]);
    assert!(z.abs() < 1e-12, "{z}");
    // A master's lock that puts the mimic past its limit takes the limit, and says so (a
    // second review: the robot failed to load, naming a joint the user never locked).
    let (z, notes) = finger2_z(vec![("finger_joint".into(), 0.5)]);
    assert!((z - 1.0).abs() < 1e-12, "{z}");
    assert!(notes.contains("finger2_joint at 1, its limit (1.1 wanted)"), "{notes}");
}

#[test]
fn a_cycle_of_mimics_is_locked_at_zero() {
    // A review: two joints mimicking each other summed to a lock of 2.7e7 rad.
    let cycle = ARM
        .replace(r#"<link name="finger"/>"#, r#"<link name="finger"/><link name="finger2"/>"#)
        .replace(
            r#"effort="5" velocity="2"/></joint>"#,
            r#"effort="5" velocity="2"/><mimic joint="finger2_joint" multiplier="2" offset="0.1"/></joint>"#,
        )
        .replace(
            "</robot>",
            r#"<joint name="finger2_joint" type="revolute"><parent link="b"/><child link="finger2"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="5" velocity="2"/><mimic joint="finger_joint" multiplier="2" offset="0.1"/></joint>
</robot>"#,
        );
    let r = load(&cycle, "b").unwrap();
    for frame in ["finger", "finger2"] {
        let (_, pose) = r.arm("arm").unwrap().frame_on_link(frame).unwrap();
        assert!(pose.rotation.angle() < 1e-12, "{frame}: {}", pose.rotation.angle());
    }
}

#[test]
fn a_mimic_of_a_moving_arm_joint_is_said_to_stay_put() {
    let finger_mimics = ARM.replace(
        r#"effort="5" velocity="2"/></joint>"#,
        r#"effort="5" velocity="2"/><mimic joint="j2"/></joint>"#,
    );
    let r = load(&finger_mimics, "b").unwrap();
    assert!(
        r.notes()
            .iter()
            .any(|n| n.contains("joint finger_joint mimics j2, which moves")),
        "{:?}",
        r.notes()
    );
}

#[test]
fn a_mimic_must_follow_a_joint_that_exists_anywhere_in_the_urdf() {
    // A review: a mimic naming no joint was accepted off the chain (urdfdom and Pinocchio refuse
    // it), so a typo in a gripper went unnoticed.
    for (mimic, problem) in [
        (r#"<mimic joint="j3"/>"#, "mimics joint 'j3', which does not exist"),
        (r#"<mimic joint="finger_joint"/>"#, "mimics itself"),
        (
            r#"<mimic joint="j2" multiplier="nan"/>"#,
            "mimic multiplier or offset is NaN or infinity",
        ),
        (
            r#"<mimic joint="j2" offset="inf"/>"#,
            "mimic multiplier or offset is NaN or infinity",
        ),
    ] {
        let text = ARM.replace(
            r#"effort="5" velocity="2"/></joint>"#,
            &format!(r#"effort="5" velocity="2"/>{mimic}</joint>"#),
        );
        assert_eq!(
            err(&text, "b"),
            format!("URDF joint 'finger_joint': {problem}"),
            "{mimic}"
        );
    }
}

#[test]
fn velocity_and_effort_must_be_positive_or_absent() {
    for (attribute, written) in [("velocity", r#"velocity="1""#), ("effort", r#"effort="10""#)] {
        for value in ["nan", "NaN", "-inf", "0", "0.0", "-1", "-0"] {
            let text = ARM.replace(written, &format!(r#"{attribute}="{value}""#));
            let shown: f64 = value.parse().unwrap();
            assert_eq!(
                err(&text, "b"),
                format!(
                    "URDF joint 'j1': <limit {attribute}=\"{shown}\"> must be a positive number (leave it out for no limit)"
                ),
                "{attribute}={value}"
            );
        }
    }
}

#[test]
fn absent_or_infinite_limits_mean_unlimited() {
    let r = load(ARM, "b").unwrap();
    let j2 = &r.arm("arm").unwrap().joints()[1];
    assert_eq!(
        j2.velocity_limit_rad_s,
        f64::INFINITY,
        "continuous joint without <limit>"
    );
    assert_eq!(j2.effort_limit_nm, f64::INFINITY);
    // A <limit> that gives velocity but no effort: effort is unlimited, not 0.
    let no_effort = ARM.replace(r#" effort="10""#, "");
    let r = load(&no_effort, "b").unwrap();
    let j1 = &r.arm("arm").unwrap().joints()[0];
    assert_eq!((j1.effort_limit_nm, j1.velocity_limit_rad_s), (f64::INFINITY, 1.0));
    let inf = ARM.replace(r#"velocity="1""#, r#"velocity="inf""#);
    assert_eq!(
        load(&inf, "b").unwrap().arm("arm").unwrap().joints()[0].velocity_limit_rad_s,
        f64::INFINITY
    );
    // Explicit zeros on a joint outside the chain do not matter to the chain.
    let finger_zero = ARM.replace(r#"effort="5" velocity="2""#, r#"effort="0" velocity="0""#);
    assert!(load(&finger_zero, "b").is_ok());
    assert!(err(&finger_zero, "finger").starts_with("URDF joint 'finger_joint': <limit velocity=\"0\">"));
    // URDF 1.2: urdf-rs fills absent limits with inf itself; an explicit 0 is still refused.
    let v12 = ARM.replace(r#"<robot name="r">"#, r#"<robot name="r" version="1.2">"#);
    assert!(load(&v12, "b").is_ok());
    assert!(
        err(&v12.replace(r#"velocity="1""#, r#"velocity="0""#), "b").starts_with("URDF joint 'j1': <limit velocity")
    );
}

fn with_inertia(ixx: &str, iyy: &str, izz: &str, products: [&str; 3]) -> String {
    let [ixy, ixz, iyz] = products;
    ARM.replace(
        r#"<link name="a"/>"#,
        &format!(
            r#"<link name="a"><inertial><mass value="1"/><inertia ixx="{ixx}" ixy="{ixy}" ixz="{ixz}" iyy="{iyy}" iyz="{iyz}" izz="{izz}"/></inertial></link>"#
        ),
    )
}

#[test]
fn inertia_must_be_that_of_a_rigid_body() {
    let rigid = "URDF link 'a': inertia is not that of a rigid body: principal moments";
    let bad = [
        with_inertia("-0.1", "0.1", "0.1", ["0", "0", "0"]),
        with_inertia("0.1", "0.1", "0.5", ["0", "0", "0"]),
        // Positive diagonal, but the products make it indefinite.
        with_inertia("0.1", "0.1", "0.1", ["0.2", "0", "0"]),
    ];
    for text in &bad {
        let e = err(text, "b");
        assert!(e.starts_with(rigid), "{e}");
        assert!(e.ends_with("(must be non-negative and satisfy a + b >= c)"), "{e}");
    }
    assert_eq!(
        err(&bad[1], "b"),
        format!("{rigid} [0.1, 0.1, 0.5] (must be non-negative and satisfy a + b >= c)")
    );
    // Also on a link no requested chain uses: the model itself is wrong.
    let off_chain = ARM.replace(
        "</robot>",
        r#"<link name="finger_pad"><inertial><mass value="0.1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="3"/></inertial></link>
  <joint name="pad" type="fixed"><parent link="finger"/><child link="finger_pad"/></joint></robot>"#,
    );
    let e = parse(&off_chain).unwrap_err().to_string();
    assert!(
        e.starts_with("URDF link 'finger_pad': inertia is not that of a rigid body"),
        "{e}"
    );
}

#[test]
fn rigid_body_inertia_edge_cases_are_accepted() {
    for text in [
        // A massless marker link, all six zero.
        with_inertia("0", "0", "0", ["0", "0", "0"]),
        // Equality in the triangle inequality: a thin flat plate.
        with_inertia("0.1", "0.2", "0.3", ["0", "0", "0"]),
        // Thin rod: one moment zero.
        with_inertia("0", "0.1", "0.1", ["0", "0", "0"]),
        // Tiny moments of a small part, and a triangle inequality missed in the 12th digit.
        with_inertia("1e-9", "1e-9", "1e-12", ["0", "0", "0"]),
        with_inertia("0.1", "0.2", "0.300000000001", ["0", "0", "0"]),
        // Rotated principal axes (products of inertia) of a valid body.
        with_inertia("0.2", "0.2", "0.1", ["0.05", "0", "0"]),
    ] {
        assert!(load(&text, "b").is_ok(), "{text}");
    }
    // The humanoid's real inertias load.
    humanoid::robot().unwrap();
}

#[test]
fn a_loop_not_through_the_root_is_rejected_by_its_joints() {
    // x and y hang off each other; neither reaches base.
    let looped = ARM.replace(
        "</robot>",
        r#"<link name="x"/><link name="y"/>
  <joint name="l1" type="fixed"><parent link="x"/><child link="y"/></joint>
  <joint name="l2" type="fixed"><parent link="y"/><child link="x"/></joint></robot>"#,
    );
    let e = err(&looped, "y");
    assert!(
        e == "URDF: joints 'l1' → 'l2' form a loop" || e == "URDF: joints 'l2' → 'l1' form a loop",
        "{e}"
    );
    assert!(parse(&looped).is_err());
    let three = ARM.replace(
        "</robot>",
        r#"<link name="x"/><link name="y"/><link name="z"/>
  <joint name="l1" type="revolute"><parent link="x"/><child link="y"/><limit lower="-1" upper="1" velocity="1"/></joint>
  <joint name="l2" type="fixed"><parent link="y"/><child link="z"/></joint>
  <joint name="l3" type="fixed"><parent link="z"/><child link="x"/></joint></robot>"#,
    );
    let e = err(&three, "b");
    assert!(e.starts_with("URDF: joints '") && e.ends_with("' form a loop"), "{e}");
    for j in ["'l1'", "'l2'", "'l3'"] {
        assert!(e.contains(j), "{e}");
    }
    let selfie = ARM.replace(
        "</robot>",
        r#"<link name="x"/><joint name="s" type="fixed"><parent link="x"/><child link="x"/></joint></robot>"#,
    );
    assert_eq!(
        err(&selfie, "b"),
        "URDF: joint 's' forms a loop (its parent link is its child link)"
    );
}

#[test]
fn chain_walk_is_bounded_even_without_validation() {
    // Build the looped model by hand, bypassing `parse`, and ask for a chain into the loop:
    // `chain_from_urdf` validates again, and its walk is bounded regardless.
    let looped = ARM.replace(
        "</robot>",
        r#"<link name="x"/><link name="y"/>
  <joint name="l1" type="fixed"><parent link="x"/><child link="y"/></joint>
  <joint name="l2" type="fixed"><parent link="y"/><child link="x"/></joint></robot>"#,
    );
    let model = urdf_rs::read_from_string(&looped).unwrap();
    let e = chain_from_urdf(&model, "base", "y").unwrap_err().to_string();
    assert!(e.contains("form a loop"), "{e}");
}

#[test]
fn truncated_text_says_where_it_ends() {
    let text = humanoid::URDF;
    let cut = &text[..text.len() / 2];
    let line = cut.matches('\n').count() + 1;
    let col = cut.rsplit('\n').next().unwrap().chars().count() + 1;
    assert_eq!(
        err(cut, "left_tool"),
        format!(
            "URDF could not be parsed: the XML ends before its root element is closed (the text ends at line {line}, column {col})"
        )
    );
    assert_eq!(
        err("<robot name='r'>\n  <link", "a"),
        "URDF could not be parsed: the XML ends before its root element is closed (the text ends at line 2, column 8)"
    );
}

#[test]
fn empty_and_non_xml_text_are_named() {
    assert_eq!(err("", "a"), "URDF could not be parsed: the text is empty");
    assert_eq!(err(" \n\t", "a"), "URDF could not be parsed: the text is empty");
    assert_eq!(
        err("robot: {name: r}", "a"),
        "URDF could not be parsed: the text is not XML (it contains no element)"
    );
    assert_eq!(
        err("<model name='r'/>", "a"),
        "URDF could not be parsed: the root element is <model>, not <robot>"
    );
    assert_eq!(
        err("<robot name='r'>\n<link name='a'>\n</robot>", "a"),
        "URDF could not be parsed: elements not properly nested: <link> opened at line 2, column 1 is closed by </robot> at line 3, column 1"
    );
}

#[test]
fn a_base_turned_from_the_urdf_root_is_noted_with_the_roots_gravity() {
    // Gravity defaults to the arms' base z; a base turned from the URDF root by fixed joints
    // tilted it silently (a review). The note gives the vector that follows the root.
    let text = ARM.replace(
        r#"<link name="base"/>"#,
        r#"<link name="world"/><joint name="mount" type="fixed"><parent link="world"/><child link="base"/>
    <origin xyz="0 0 1" rpy="0 0.5 0"/></joint><link name="base"/>"#,
    );
    let r = load(&text, "b").unwrap();
    let note = r.notes().iter().find(|n| n.contains("turned")).expect("a note");
    // R_y(0.5)ᵀ·(0, 0, −9.81) = (9.81·sin 0.5, 0, −9.81·cos 0.5).
    let expected = format!("[{:.6}, 0.000000, {:.6}]", 9.81 * 0.5f64.sin(), -9.81 * 0.5f64.cos());
    assert!(
        note.contains("'base' is turned 28.648° from the URDF root 'world'"),
        "{note}"
    );
    assert!(note.contains(&expected), "{note} / {expected}");
    // Not turned: no note.
    let level = text.replace(r#"rpy="0 0.5 0""#, r#"rpy="0 0 0""#);
    assert!(load(&level, "b").unwrap().notes().iter().all(|n| !n.contains("turned")));
}

#[test]
fn a_limit_without_velocity_names_its_joint() {
    // urdf-rs said only "missing field `velocity`" (a review).
    let text = ARM.replace(
        r#"<joint name="j2" type="continuous">"#,
        "<joint name=\"j2\" type=\"continuous\">\n  <limit lower=\"-3\" upper=\"3\" effort=\"150\"/>",
    );
    let message = load(&text, "b").unwrap_err().to_string();
    assert!(
        message.contains("joint 'j2': its <limit> at line ") && message.contains("has no velocity attribute"),
        "{message}"
    );
}

#[test]
fn comments_and_cdata_do_not_confuse_the_limit_scan() {
    // A commented-out <limit> with a velocity must not count as written.
    let text = ARM.replace(
        r#"<joint name="j2" type="continuous">"#,
        r#"<joint name="j2" type="continuous"><!-- <limit velocity="0"/> --><![CDATA[ <limit effort="0"/> ]]>"#,
    );
    let r = load(&text, "b").unwrap();
    let j2 = &r.arm("arm").unwrap().joints()[1];
    assert_eq!(
        (j2.velocity_limit_rad_s, j2.effort_limit_nm),
        (f64::INFINITY, f64::INFINITY)
    );
}

/// The parsed model a robot keeps (which the physics and the log's `/tf` build from) is its
/// URDF text parsed: as loaded, and after edits (a locked passenger joint, new limits), where
/// the text is written from the edited model.
#[test]
fn the_kept_model_is_the_kept_text_parsed() {
    use bimanual_kinematics::robot::ArmSpec;
    use bimanual_kinematics::urdf::{Overrides, to_text};
    let arm = |tip: &str| ArmSpec {
        name: "arm".into(),
        base_link: "base".into(),
        tip_link: tip.into(),
        tip_from_tool: None,
    };
    let limits = Overrides {
        locked: Vec::new(),
        limits: vec![("j1".into(), -0.5, 0.25)],
    };
    for (tip, overrides, edited) in [
        ("finger", Overrides::default(), false),
        ("b", Overrides::default(), true), // finger_joint rides on the arm: locked at 0
        ("finger", limits, true),
    ] {
        let r = Robot::from_urdf_with(ARM, &[arm(tip)], &overrides).unwrap();
        let text = r.urdf().unwrap();
        assert_eq!(text != ARM, edited, "tip {tip}");
        let model = r.urdf_model().unwrap();
        assert_eq!(
            to_text(model).unwrap(),
            to_text(&parse(text).unwrap()).unwrap(),
            "tip {tip}"
        );
    }
    let built = Robot::new(
        "r",
        vec![(
            "arm".into(),
            chain_from_urdf(&parse(ARM).unwrap(), "base", "b").unwrap(),
        )],
    );
    assert!(built.unwrap().urdf_model().is_none());
}

#[test]
fn a_value_that_is_not_a_number_is_named_with_its_element_and_position() {
    // urdf-rs said "custom: Wrong vector element count, expected 3 found 2 for [0 abc 0]": no
    // element, no position, and a count that was not the problem (a review).
    let cases = [
        (
            r#"<origin xyz="0.5 0 0"/>"#,
            r#"<origin xyz="0.5 abc 0"/>"#,
            "joint 'j2': <origin xyz=\"0.5 abc 0\"> at line 5, column 73: 'abc' is not a number",
        ),
        (
            r#"<origin xyz="0.5 0 0"/>"#,
            r#"<origin xyz="0.5,0,0"/>"#,
            "joint 'j2': <origin xyz=\"0.5,0,0\"> at line 5, column 73: '0.5,0,0' is not a number",
        ),
        (
            r#"<origin xyz="0.5 0 0"/>"#,
            r#"<origin xyz="0.5 0" rpy="0 0 0"/>"#,
            "joint 'j2': <origin xyz=\"0.5 0\"> at line 5, column 73: expected 3 number(s) separated by spaces, found 2",
        ),
        (
            r#"<axis xyz="0 1 0"/>"#,
            r#"<axis xyz="0 1 0 0"/>"#,
            "joint 'j1': <axis xyz=\"0 1 0 0\"> at line 3, column 74: expected 3 number(s) separated by spaces, found 4",
        ),
    ];
    for (old, new, want) in cases {
        assert!(ARM.contains(old), "{old}");
        assert_eq!(
            err(&ARM.replacen(old, new, 1), "b"),
            format!("URDF could not be parsed: {want}")
        );
    }
}
