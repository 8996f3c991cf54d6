//! What the log's unit tests share: a scratch directory, a context and samples, a finished log,
//! and readers of what it holds.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use bimanual_kinematics::se3::Pose;
use nalgebra::Vector3;

use super::{JointValues, LogContext, LogOptions, LogSample, RunLog};

/// A fresh directory under the system temp dir (no tempfile crate in this workspace).
pub(super) fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("bimanual-log-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

pub(super) fn context() -> LogContext {
    let names = |arm: &str| (1..=7).map(|i| format!("{arm}_j{i}")).collect();
    LogContext {
        urdf: bimanual_humanoid::URDF.to_string(),
        model: std::sync::Arc::new(bimanual_kinematics::urdf::parse(bimanual_humanoid::URDF).unwrap()),
        root_frame: "torso".into(),
        arm_names: ["left".into(), "right".into()],
        sensor_frames: ["left_ft_sensor".into(), "right_ft_sensor".into()],
        joint_names: [names("left"), names("right")],
        payload_size_m: Vector3::new(0.3, 0.2, 0.1),
        control_rate_hz: 1000.0,
        physics: true,
        metadata: BTreeMap::from([("scenario".to_string(), "test".to_string())]),
    }
}

pub(super) fn sample(k: usize) -> LogSample {
    let x = k as f64 * 1e-3;
    LogSample {
        t: x,
        q: [JointValues::new(&[x; 7]); 2],
        qd: Some([JointValues::new(&[1.0; 7]); 2]),
        joint_torque_nm: Some([JointValues::new(&[2.0; 7]); 2]),
        desired: Pose::identity(),
        actual: Pose::translation(x, 0.0, 0.0),
        euler_error_deg: [[0.0; 3]; 2],
        wrench_sensor: Some([[x; 6]; 2]),
        wrench_torso: Some([[x; 6]; 2]),
        internal: Some([1.0, 2.0, 3.0]),
    }
}

/// A finished log of `n` samples at 1 kHz.
pub(super) fn write(path: &Path, n: usize) -> PathBuf {
    let mut log = RunLog::create(&LogOptions::new(path), context()).unwrap();
    for k in 0..n {
        log.push(sample(k)).unwrap();
    }
    log.finish(BTreeMap::from([("status".to_string(), "complete".to_string())]))
        .unwrap()
        .expect("a file log ends in a file")
}

/// (channel topic, log time) of every message, in file order.
pub(super) fn messages(bytes: &[u8]) -> Vec<(String, u64)> {
    mcap::MessageStream::new(bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.channel.topic.clone(), m.log_time)
        })
        .collect()
}

pub(super) fn metadata(bytes: &[u8], name: &str) -> BTreeMap<String, String> {
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    let index = summary.metadata_indexes.iter().find(|i| i.name == name).unwrap();
    mcap::read::metadata(bytes, index).unwrap().metadata
}
