//! The run record (record modes, reservation, rows read back) and the summary built from rows
//! (max, mean and RMS against hand computations, its JSON, its violation lines).

use bimanual_kinematics::Pose;
use bimanual_kinematics::arm_control::CommandView;
use bimanual_kinematics::control::StepInfo;
use bimanual_kinematics::coordination::JointState;
use bimanual_kinematics::se3::pose;
use bimanual_kinematics::wrench::InternalWrench;
use bimanual_sim::engine::{Sensing, WristWrench};
use bimanual_sim::health::Quantity;
use bimanual_sim::record::{Record, RecordMode, Sample};
use bimanual_sim::summary::{SummaryBuilder, SummaryRow};
use bimanual_sim::{SimError, Violation};
use nalgebra::{DVector, Rotation3, Vector3, Vector6};
use serde_json::Value;

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + b.abs())
}

#[test]
fn record_modes_keep_the_start_every_stride_th_step_and_the_last() {
    assert_eq!(RecordMode::Full.stride(1000.0), Some(1));
    assert_eq!(RecordMode::Decimated { rate_hz: 100.0 }.stride(1000.0), Some(10));
    assert_eq!(RecordMode::Decimated { rate_hz: 300.0 }.stride(1000.0), Some(3));
    assert_eq!(RecordMode::Decimated { rate_hz: 5000.0 }.stride(1000.0), Some(1));
    assert_eq!(RecordMode::Summary.stride(1000.0), None);

    assert_eq!(RecordMode::Full.samples(1000.0, 1000), 1001);
    assert_eq!(RecordMode::Full.samples(1000.0, 0), 1);
    let every_10th = RecordMode::Decimated { rate_hz: 100.0 };
    assert_eq!(every_10th.samples(1000.0, 1000), 101);
    assert_eq!(
        every_10th.samples(1000.0, 1005),
        102,
        "the last step, which the stride skips"
    );
    assert_eq!(every_10th.samples(1000.0, 5), 2);
    assert_eq!(RecordMode::Summary.samples(1000.0, 1000), 0);
}

#[test]
fn try_with_capacity_reserves_exactly_and_refuses_the_impossible() {
    let n = 37;
    // Arms of different joint counts: per-joint fields hold both arms' joints per row.
    let dofs = [7, 6];
    let joints = 13;
    for sensing in [false, true] {
        let r = Record::try_with_capacity(n, sensing, dofs).unwrap();
        assert_eq!(r.dofs, dofs);
        assert!(r.is_empty());
        let always = [
            (&r.time_s, 1),
            (&r.q, joints),
            (&r.qd, joints),
            (&r.qdd, joints),
            (&r.q_cmd, joints),
            (&r.qd_cmd, joints),
            (&r.qdd_cmd, joints),
            (&r.payload_desired, 16),
            (&r.payload_actual, 16),
            (&r.payload_by_arm, 32),
            (&r.error, 6),
            (&r.residual, 6),
            (&r.sigma_min, 2),
            (&r.damping, 2),
            (&r.velocity_saturated, 2),
            (&r.position_saturated, 2),
        ];
        let physics = [
            (&r.wrench_sensor, 12),
            (&r.wrench_torso, 12),
            (&r.on_payload, 12),
            (&r.joint_torque, joints),
            (&r.joint_feedforward, joints),
            (&r.internal, 3),
            (&r.weld_error, 4),
            (&r.torque_saturated, 2),
        ];
        for (k, (v, per)) in always.iter().enumerate() {
            assert_eq!(v.capacity(), n * per, "field {k}");
        }
        for (k, (v, per)) in physics.iter().enumerate() {
            assert_eq!(v.capacity(), if sensing { n * per } else { 0 }, "physics field {k}");
        }
    }
    for samples in [usize::MAX, usize::MAX / 8] {
        match Record::try_with_capacity(samples, true, [7, 7]) {
            Err(SimError::OutOfMemory(m)) => assert!(m.contains("record=\"decimated\""), "{m}"),
            other => panic!("expected OutOfMemory, got {other:?}"),
        }
    }
}

/// Joints of the left-side (7) and right-side (6) arm of the record tests.
const DOFS: [usize; 2] = [7, 6];

fn joint(k: usize, arm: usize, scale: f64) -> DVector<f64> {
    DVector::from_fn(DOFS[arm], |i, _| scale * (1 + i + 10 * arm + 100 * k) as f64)
}

#[test]
fn summary_row_reads_back_what_push_stored() {
    let mut record = Record::try_with_capacity(3, true, DOFS).unwrap();
    let mut expected = Vec::new();
    for k in 0..3 {
        let state = [0, 1].map(|a| JointState {
            q: joint(k, a, 1e-3),
            qd: joint(k, a, 1e-2),
        });
        let qdd = [0, 1].map(|a| joint(k, a, 0.1));
        let commands = [0, 1].map(|a| [joint(k, a, 2e-3), joint(k, a, 2e-2), joint(k, a, 0.2)]);
        let view = |a: usize| CommandView {
            q: commands[a][0].as_slice(),
            qd: commands[a][1].as_slice(),
            qdd: commands[a][2].as_slice(),
        };
        let x = k as f64;
        let desired = pose(
            Rotation3::from_euler_angles(0.1 * x, -0.2, 0.3),
            Vector3::new(0.6, 0.01 * x, 0.27),
        );
        let actual = pose(
            Rotation3::from_euler_angles(0.1 * x + 0.001, -0.2, 0.3),
            Vector3::new(0.6005, 0.01 * x, 0.2701),
        );
        let by_arm = [actual, Pose::translation(x, 1.0, 2.0)];
        let residual = Vector6::from_fn(|i, _| 1e-4 * (i as f64 + x));
        let info = [0, 1].map(|a| StepInfo {
            sigma_min: 0.1 + 0.01 * (a + k) as f64,
            damping: 0.0,
            velocity_saturated: (k + a) % 2 == 0,
            position_saturated: k == 2 && a == 1,
            ik_iterations: 0,
            slowdown: 1.0,
        });
        let sensing = Sensing {
            payload_pose: actual,
            tool_pose: [Pose::identity(); 2],
            wrist_wrench: [WristWrench::default(); 2],
            on_payload: [Vector6::zeros(); 2],
            joint_torque_nm: [joint(k, 0, 1.0), joint(k, 1, 1.0)],
            joint_feedforward_nm: [joint(k, 0, 0.5), joint(k, 1, 0.5)],
            weld_error: [(1e-4 * x, 1e-3 * x), (2e-4 * x, 2e-3 * x)],
            torque_saturated: [k, 2 - k],
        };
        let internal = InternalWrench {
            squeeze_n: 3.0 - x,
            force_norm_n: 5.0 + x,
            moment_norm_nm: 0.5 * x,
            ..Default::default()
        };
        let sample = Sample {
            t: 0.001 * x,
            state: [&state[0], &state[1]],
            qdd: &qdd,
            command: [view(0), view(1)],
            desired: &desired,
            actual: &actual,
            by_arm: &by_arm,
            residual: &residual,
            info: &info,
            sensing: Some(&sensing),
            internal: Some(&internal),
        };
        record.push(&sample);
        expected.push(sample.summary_row());
    }
    assert_eq!(record.len(), 3);
    for (k, e) in expected.iter().enumerate() {
        let got = record.summary_row(k);
        assert_eq!(got.error, e.error, "row {k}");
        assert_eq!(got.euler_error_deg, e.euler_error_deg, "row {k}");
        assert_eq!(got.residual, e.residual, "row {k}");
        assert_eq!(got.velocity_saturated, e.velocity_saturated, "row {k}");
        assert_eq!(got.position_saturated, e.position_saturated, "row {k}");
        assert_eq!(got.sigma_min, e.sigma_min, "row {k}");
        assert_eq!(got.internal, e.internal, "row {k}");
        assert_eq!(got.weld_error, e.weld_error, "row {k}");
        assert_eq!(got.torque_saturated, e.torque_saturated, "row {k}");
    }
    // Row 1 is the left arm's 7 joints then the right arm's 6.
    let row = 13;
    assert_eq!(record.q[row..row + 7], joint(1, 0, 1e-3).as_slice()[..]);
    assert_eq!(record.q[row + 7..2 * row], joint(1, 1, 1e-3).as_slice()[..]);
    assert_eq!(record.qdd_cmd[2 * row + 7..3 * row], joint(2, 1, 0.2).as_slice()[..]);
    assert_eq!(record.joint_feedforward[row..row + 7], joint(1, 0, 0.5).as_slice()[..]);
}

/// Three rows with errors, residuals and physics values simple enough to summarise by hand.
fn rows() -> [SummaryRow; 3] {
    let row = |error: [f64; 6], residual: [f64; 6], internal: [f64; 3]| SummaryRow {
        error: Vector6::from_row_slice(&error),
        euler_error_deg: [[0.0; 3]; 2],
        residual: Vector6::from_row_slice(&residual),
        velocity_saturated: [false; 2],
        position_saturated: [false; 2],
        sigma_min: [0.9, 0.9],
        internal: Some(internal),
        weld_error: [0.0; 4],
        torque_saturated: [0.0; 2],
    };
    let mut r = [
        row(
            [1e-3, -2e-3, 5e-4, 0.0, 0.0, 0.0],
            [1e-4, 0.0, 0.0, 0.0, 0.0, 2e-3],
            [2.0, 5.0, 1.0],
        ),
        row([-3e-3, 1e-3, 0.0, 0.0, 0.0, 0.01], [0.0; 6], [-4.0, 3.0, 2.0]),
        row([0.0; 6], [0.0, 3e-4, 4e-4, 0.0, 0.0, 0.0], [0.0; 3]),
    ];
    let turned = pose(Rotation3::from_euler_angles(0.0, 0.0, -0.01), Vector3::zeros());
    r[1].euler_error_deg = bimanual_sim::summary::euler_errors_deg(&Pose::identity(), &turned);
    r[1].sigma_min = [0.5, 0.3];
    r[2].sigma_min = [0.2, 0.4];
    r[1].velocity_saturated = [true, false];
    r[2].position_saturated = [false, true];
    r[0].weld_error = [1e-3, 0.01, 2e-3, 5e-3];
    r[1].torque_saturated = [1.0, 0.0];
    r
}

fn violations() -> [Violation; 2] {
    [
        Violation {
            quantity: Quantity::TrackingPosition,
            arm: Some(1),
            threshold: 0.02,
            first_time_s: 1.5,
            first_value: 0.025,
            peak_value: 0.04,
            peak_time_s: 2.0,
            samples: 12,
        },
        Violation {
            quantity: Quantity::ResidualAngle,
            arm: None,
            threshold: f64::NAN,
            first_time_s: 3.0,
            first_value: 0.1,
            peak_value: 0.1,
            peak_time_s: 3.0,
            samples: 1,
        },
    ]
}

#[test]
fn the_summary_matches_a_hand_computation() {
    let mut b = SummaryBuilder::new();
    for r in &rows() {
        b.add(r);
    }
    let names = ["left".to_string(), "right".to_string()];
    let s = b.summary(&[], &names);
    assert_eq!(s.samples, 3);
    assert!(
        s.max_position_error_mm
            .iter()
            .zip([3.0, 2.0, 0.5])
            .all(|(a, b)| close(*a, b)),
        "{:?}",
        s.max_position_error_mm
    );
    assert!(close(s.mean_position_error_mm, (5.25f64.sqrt() + 10f64.sqrt()) / 3.0));
    assert!(close(s.max_attitude_error_deg, 0.01f64.to_degrees()));
    assert!(
        close(s.max_euler_xyz_error_deg[2], 0.01f64.to_degrees()),
        "{:?}",
        s.max_euler_xyz_error_deg
    );
    assert!(
        close(s.max_euler_zyx_error_deg[0], 0.01f64.to_degrees()),
        "{:?}",
        s.max_euler_zyx_error_deg
    );
    assert!(close(s.max_residual_mm, 0.5), "{}", s.max_residual_mm);
    assert!(close(s.max_residual_deg, 2e-3f64.to_degrees()));
    assert_eq!(s.velocity_saturated_steps, [1, 0]);
    assert_eq!(s.position_saturated_steps, [0, 1]);
    assert_eq!(s.min_sigma, [0.2, 0.3]);
    let i = s.internal.expect("rows with internal values");
    assert_eq!(
        (i.peak_squeeze_n, i.peak_internal_force_n, i.peak_internal_moment_nm),
        (4.0, 5.0, 2.0),
        "the squeeze peaks by magnitude"
    );
    assert!(close(i.rms_squeeze_n, (20.0f64 / 3.0).sqrt()));
    assert!(close(i.rms_internal_force_n, (34.0f64 / 3.0).sqrt()));
    assert!(close(i.rms_internal_moment_nm, (5.0f64 / 3.0).sqrt()));
    assert_eq!((i.max_weld_error_m, i.max_weld_error_rad), (2e-3, 0.01));
    assert_eq!(i.torque_saturated_steps, [1, 0]);
    assert!(s.violations.is_empty() && s.violation_lines().is_empty());
    assert!(!s.table().contains("health violations"));

    // No rows: zeros, no internal part, and the JSON still holds numbers only.
    let empty = SummaryBuilder::new().summary(&[], &names);
    assert_eq!((empty.samples, empty.mean_position_error_mm), (0, 0.0));
    assert!(empty.internal.is_none());
    let v: Value = serde_json::from_str(&empty.to_json()).unwrap();
    assert_eq!(v["min_sigma"], serde_json::json!([0.0, 0.0]));
    assert!(v["internal"].is_null());
}

#[test]
fn the_summary_json_is_valid_and_carries_every_value_and_violation() {
    let mut b = SummaryBuilder::new();
    for r in &rows() {
        b.add(r);
    }
    let names = ["left".to_string(), "ri\"ght".to_string()];
    let s = b.summary(&violations(), &names);
    let v: Value = serde_json::from_str(&s.to_json()).unwrap_or_else(|e| panic!("{e}: {}", s.to_json()));
    let f = |key: &str| v[key].as_f64().unwrap();
    assert_eq!(f("mean_position_error_mm"), s.mean_position_error_mm);
    assert_eq!(f("max_residual_mm"), s.max_residual_mm);
    assert_eq!(f("max_attitude_error_deg"), s.max_attitude_error_deg);
    assert_eq!(v["samples"], 3);
    assert_eq!(v["velocity_saturated_steps"], serde_json::json!([1, 0]));
    assert_eq!(v["min_sigma"], serde_json::json!([0.2, 0.3]));
    for (k, x) in s.max_position_error_mm.iter().enumerate() {
        assert_eq!(v["max_position_error_mm"][k].as_f64().unwrap(), *x);
    }
    let i = &v["internal"];
    assert_eq!(i["peak_squeeze_n"], 4.0);
    assert_eq!(i["rms_squeeze_n"].as_f64().unwrap(), s.internal.unwrap().rms_squeeze_n);
    assert_eq!(i["torque_saturated_steps"], serde_json::json!([1, 0]));
    let vs = v["violations"].as_array().unwrap();
    assert_eq!(vs.len(), 2);
    assert_eq!(vs[0]["quantity"], "tracking_error_m");
    assert_eq!(vs[0]["arm"], "ri\"ght", "arm names are escaped");
    assert_eq!(vs[0]["threshold"], 0.02);
    assert_eq!(vs[0]["samples"], 12);
    assert_eq!(vs[0]["peak_time_s"], 2.0);
    assert!(vs[1]["arm"].is_null(), "the closed chain has no arm");
    assert!(vs[1]["threshold"].is_null(), "NaN is written as null, JSON has no NaN");

    let lines = s.violation_lines();
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[0], violations()[0].describe(&names));
    assert!(lines[0].starts_with("at t = 1.5000 s, ri\"ght arm:"), "{}", lines[0]);
    assert!(lines[1].starts_with("at t = 3.0000 s, closed chain:"), "{}", lines[1]);
    let table = s.table();
    assert!(table.contains("health violations (2):"), "{table}");
    for line in &lines {
        assert!(table.contains(&format!("  {line}\n")), "{table}");
    }
}
