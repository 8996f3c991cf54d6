//! The MCAP log of a short run through `build`, read back with the mcap crate and the Foxglove
//! SDK's protobuf types: every topic at its rate, timestamps equal to log time, the run and
//! result metadata, and the no-clobber rule.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use bimanual_humanoid as humanoid;
use bimanual_kinematics::control::Level;
use bimanual_sim::log::messages::TrackingError;
use bimanual_sim::log::{LOG_EPOCH_NS, LogOptions, LogRates};
use bimanual_sim::{Built, EngineKind, RunConfig, RunOptions, Scenario, SimError, build};
use foxglove::messages::{FrameTransforms, JointStates, PoseInFrame, SceneUpdate, Timestamp};
use prost::Message;
use serde_json::Value;

/// The paper's velocity case (10 s) at a 100 Hz control rate: 1000 control periods.
fn scenario() -> Scenario {
    Scenario::load("paper-rmrc").unwrap()
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("bimanual-log-run-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn start(log: LogOptions) -> Result<Built, SimError> {
    let robot = humanoid::robot().unwrap();
    let options = RunOptions {
        control_rate_hz: Some(100.0),
        ..RunOptions::new(Level::Velocity)
    };
    let mut config = RunConfig::new(options, EngineKind::Kinematic);
    config.log = Some(log);
    build(&robot, &scenario(), &config)
}

fn run_to_end(built: &mut Built) {
    while !built.runner.is_done() {
        built.runner.advance(1000).unwrap();
    }
}

fn names_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    names.sort();
    names
}

fn metadata(bytes: &[u8], name: &str) -> BTreeMap<String, String> {
    let summary = mcap::Summary::read(bytes)
        .unwrap()
        .expect("a finished log has a summary");
    let index = summary
        .metadata_indexes
        .iter()
        .find(|i| i.name == name)
        .unwrap_or_else(|| panic!("no metadata record {name}"));
    mcap::read::metadata(bytes, index).unwrap().metadata
}

/// A message's own timestamp (ns).
fn ns(time: &Option<Timestamp>) -> u64 {
    time.expect("every message is stamped").total_nanos()
}

#[test]
fn a_short_run_logs_every_topic_at_its_rate_with_timestamps_at_log_time() {
    let dir = scratch("topics");
    let path = dir.join("run.mcap");
    let mut built = start(LogOptions::new(&path)).unwrap();
    assert_eq!(built.runner.log_path(), Some(path.as_path()));
    run_to_end(&mut built);
    assert_eq!(built.runner.finish_log("complete").unwrap(), Some(path.clone()));
    assert_eq!(names_in(&dir), ["run.mcap"], "no temporary file left behind");
    let bytes = std::fs::read(&path).unwrap();

    let mut count: BTreeMap<String, usize> = BTreeMap::new();
    let mut times: BTreeMap<String, Vec<u64>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let topic = m.channel.topic.clone();
        assert_eq!(m.log_time, m.publish_time, "{topic}");
        *count.entry(topic.clone()).or_default() += 1;
        times.entry(topic.clone()).or_default().push(m.log_time);
        if topic == "/robot_description" {
            let len = u32::from_le_bytes(m.data[..4].try_into().unwrap()) as usize;
            assert_eq!(len + 4, m.data.len());
            assert!(std::str::from_utf8(&m.data[4..]).unwrap().contains("<robot"));
            assert_eq!(m.log_time, LOG_EPOCH_NS);
            continue;
        }
        let data = m.data.as_ref();
        let schema = m.channel.schema.as_ref().unwrap();
        assert_eq!(
            (schema.encoding.as_str(), m.channel.message_encoding.as_str()),
            ("protobuf", "protobuf"),
            "{topic}"
        );
        match topic.as_str() {
            "/tf" => {
                let tf = FrameTransforms::decode(data).unwrap().transforms;
                assert!(tf.len() > 2, "the URDF joints and the two payload frames");
                for t in &tf {
                    assert_eq!(ns(&t.timestamp), m.log_time);
                }
                let children: Vec<_> = tf.iter().map(|t| t.child_frame_id.as_str()).collect();
                assert!(children.contains(&"payload") && children.contains(&"payload_desired"));
                assert_eq!(schema.name, "foxglove.FrameTransforms");
            }
            "/scene" => {
                for e in SceneUpdate::decode(data).unwrap().entities {
                    assert_eq!(ns(&e.timestamp), m.log_time);
                }
            }
            "/joint_states" => {
                let js = JointStates::decode(data).unwrap();
                assert_eq!(ns(&js.timestamp), m.log_time);
                assert_eq!(js.joints.len(), 14);
                assert!(
                    js.joints.iter().all(|j| j.effort.is_none()),
                    "no efforts without physics"
                );
            }
            "/payload/desired" | "/payload/actual" => {
                let p = PoseInFrame::decode(data).unwrap();
                assert_eq!(ns(&p.timestamp), m.log_time);
                assert_eq!(p.frame_id, "torso");
            }
            "/tracking_error" => {
                let e = TrackingError::decode(data).unwrap();
                assert_eq!(ns(&e.timestamp), m.log_time);
                assert!(e.position_norm_mm < 1e-3, "{e:?}");
                assert_eq!(schema.name, "bimanual.TrackingError");
            }
            other => panic!("unexpected topic {other}"),
        }
    }
    // 1000 control periods and the start: 1001 samples; /tf and /scene every 2nd (50 Hz).
    let expected = BTreeMap::from(
        [
            ("/joint_states", 1001),
            ("/payload/actual", 1001),
            ("/payload/desired", 1001),
            ("/tracking_error", 1001),
            ("/tf", 501),
            ("/scene", 501),
            ("/robot_description", 1),
        ]
        .map(|(t, n)| (t.to_string(), n)),
    );
    assert_eq!(
        count, expected,
        "the kinematic engine logs no wrenches and no internal force"
    );
    let at = |k: u64| LOG_EPOCH_NS + k * 10_000_000;
    assert_eq!(times["/joint_states"], (0..=1000).map(at).collect::<Vec<_>>());
    assert_eq!(times["/tf"], (0..=1000).step_by(2).map(at).collect::<Vec<_>>());
    assert_eq!(times["/scene"], times["/tf"]);

    let run = metadata(&bytes, "bimanual.run");
    for key in [
        "package",
        "scenario",
        "scenario_toml",
        "level",
        "engine",
        "control_rate_hz",
        "duration_s",
        "feedback",
        "null_space",
        "discretization",
        "gains",
        "log_epoch_ns",
        "arm_names",
        "joint_names",
        "log_rates_hz",
        "log_encoding",
    ] {
        assert!(run.contains_key(key), "bimanual.run has no {key}: {:?}", run.keys());
    }
    assert!(
        !run.contains_key("physics"),
        "the kinematic engine has no physics settings"
    );
    assert_eq!(run["scenario"], "paper-rmrc");
    assert_eq!(run["engine"], "kinematic");
    assert_eq!(run["control_rate_hz"], "100");
    assert_eq!(run["log_epoch_ns"], LOG_EPOCH_NS.to_string());
    assert_eq!(
        run["log_rates_hz"],
        r#"{"joints":null,"wrenches":null,"payload":100.0,"tf":50.0}"#
    );
    assert_eq!(
        run["log_rates_kept_hz"], r#"{"joints":100.0,"payload":100.0,"tf":50.0}"#,
        "a kinematic run logs no wrenches, so it keeps none"
    );
    assert_eq!(run["log_encoding"], "protobuf");
    for key in ["gains", "arm_names", "joint_names", "log_rates_hz"] {
        serde_json::from_str::<Value>(&run[key]).unwrap_or_else(|e| panic!("{key}: {e}"));
    }
    let result = metadata(&bytes, "bimanual.result");
    let keys: Vec<_> = result.keys().map(String::as_str).collect();
    assert_eq!(keys, ["end_time_s", "samples", "status", "summary", "summary_table"]);
    assert_eq!(result["status"], "complete");
    assert_eq!(result["samples"], "1001");
    assert_eq!(result["end_time_s"], "10");
    let summary: Value = serde_json::from_str(&result["summary"]).unwrap();
    assert_eq!(summary["samples"], 1001);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_existing_log_is_never_replaced_unless_asked() {
    let dir = scratch("noclobber");
    let path = dir.join("run.mcap");
    std::fs::write(&path, b"precious").unwrap();
    // Before the run: the build fails and writes nothing.
    match start(LogOptions::new(&path)) {
        Err(SimError::LogExists(p)) => assert!(p.contains("run.mcap"), "{p}"),
        Err(other) => panic!("expected LogExists, got {other:?}"),
        Ok(_) => panic!("expected LogExists, the build succeeded"),
    }
    assert_eq!(std::fs::read(&path).unwrap(), b"precious");
    assert_eq!(names_in(&dir), ["run.mcap"]);

    // Appearing during the run: finish refuses and says where the log is instead.
    let other = dir.join("later.mcap");
    let mut built = start(LogOptions::new(&other)).unwrap();
    run_to_end(&mut built);
    std::fs::write(&other, b"written meanwhile").unwrap();
    let e = built.runner.finish_log("complete").unwrap_err().to_string();
    assert!(e.contains("appeared during the run"), "{e}");
    assert_eq!(std::fs::read(&other).unwrap(), b"written meanwhile");
    let kept: Vec<_> = names_in(&dir).into_iter().filter(|n| n.ends_with(".partial")).collect();
    assert_eq!(kept.len(), 1, "the finished log stays under its temporary name");
    assert!(e.contains(&kept[0]), "{e}");
    let bytes = std::fs::read(dir.join(&kept[0])).unwrap();
    assert_eq!(metadata(&bytes, "bimanual.result")["status"], "complete");

    // Asked to: replaced.
    let mut built = start(LogOptions {
        overwrite: true,
        ..LogOptions::new(&path)
    })
    .unwrap();
    run_to_end(&mut built);
    built.runner.finish_log("complete").unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(metadata(&bytes, "bimanual.result")["status"], "complete");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn each_topic_group_is_logged_at_its_own_rate() {
    let dir = scratch("rates");
    let path = dir.join("run.mcap");
    let mut rates = LogRates::default();
    rates.set("joints", Some(20.0)).unwrap(); // every 5th period of 100 Hz
    rates.set("payload", Some(50.0)).unwrap(); // every 2nd
    rates.set("tf", Some(10.0)).unwrap(); // every 10th
    let mut built = start(LogOptions {
        rates,
        ..LogOptions::new(&path)
    })
    .unwrap();
    run_to_end(&mut built);
    built.runner.finish_log("complete").unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let mut times: BTreeMap<String, Vec<u64>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        times.entry(m.channel.topic.clone()).or_default().push(m.log_time);
    }
    let at = |every: usize| {
        (0..=1000u64)
            .step_by(every)
            .map(|k| LOG_EPOCH_NS + k * 10_000_000)
            .collect::<Vec<_>>()
    };
    assert_eq!(times["/joint_states"], at(5));
    assert_eq!(times["/payload/actual"], at(2));
    assert_eq!(times["/tracking_error"], at(2));
    assert_eq!(times["/tf"], at(10));
    assert_eq!(times["/scene"], at(10));
    let bad = LogRates {
        joints_hz: Some(0.0),
        ..LogRates::default()
    };
    let e = start(LogOptions {
        rates: bad,
        ..LogOptions::new(dir.join("bad.mcap"))
    })
    .err()
    .expect("a zero rate is an error")
    .to_string();
    assert!(e.contains("log rate of joints"), "{e}");
    assert!(!dir.join("bad.mcap").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}
