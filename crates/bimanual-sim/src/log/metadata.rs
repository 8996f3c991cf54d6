//! What the log records about the run once, at its start: [`LogContext::for_run`] and the
//! `bimanual.run` metadata record it fills.

use std::collections::BTreeMap;

use super::{LOG_EPOCH_NS, LogContext};
use crate::error::SimError;

/// What a physics engine adds to the log's context.
#[derive(Debug, Clone, Copy)]
pub struct PhysicsLog<'a> {
    /// The engine's settings.
    pub settings: &'a crate::PhysicsSettings,
    /// Each arm's joint PD gains.
    pub joint_gains: &'a [crate::physics::JointGains; 2],
    /// Each arm's wrist sensor frame (a URDF link): the `frame_id` of its sensor-axes wrench.
    pub sensor_frames: &'a [String; 2],
}

impl LogContext {
    /// The context of a run of `setup` on `engine` (with its physics settings, each arm's
    /// joint PD gains and wrist sensor frames, if any).
    pub fn for_run(
        setup: &crate::Setup,
        robot: &bimanual_kinematics::Robot,
        engine: &str,
        physics: Option<PhysicsLog<'_>>,
        rates: &super::LogRates,
    ) -> Result<LogContext, SimError> {
        let (Some(urdf), Some(model)) = (robot.urdf(), robot.urdf_model()) else {
            return Err(SimError::Setup(
                "logging needs a robot loaded from URDF (for /robot_description and /tf)".into(),
            ));
        };
        let (urdf, model) = (urdf.to_string(), model.clone());
        let joint_names: [Vec<String>; 2] =
            std::array::from_fn(|a| setup.chains[a].joint_names().map(str::to_string).collect());
        let s = &setup.settings;
        let g = &s.gains;
        let mut m = BTreeMap::new();
        let mut put = |k: &str, v: String| {
            m.insert(k.to_string(), v);
        };
        put("package", format!("bimanual {}", env!("CARGO_PKG_VERSION")));
        put("scenario", setup.scenario.name.clone());
        put("scenario_toml", setup.scenario.source_text.clone());
        put("level", s.level.name().to_string());
        put("engine", engine.to_string());
        put("control_rate_hz", format!("{}", setup.control_rate_hz));
        put(
            "duration_s",
            format!("{}", setup.n_steps as f64 * setup.control_period_s),
        );
        put("feedback", format!("{:?}", s.feedback).to_lowercase());
        put("null_space", s.null_space.name().to_string());
        put("discretization", format!("{:?}", s.discretization).to_lowercase());
        put(
            "gains",
            format!(
                r#"{{"velocity_kp_per_s":{},"acceleration_kp_per_s2":{},"acceleration_kd_per_s":{},"null_gain":{},"null_damping_per_s":{}}}"#,
                g.velocity_kp_per_s,
                g.acceleration_kp_per_s2,
                g.acceleration_kd_per_s,
                g.null_gain,
                g.null_damping_per_s
            ),
        );
        if let Some(PhysicsLog {
            settings: p,
            joint_gains: gains,
            ..
        }) = physics
        {
            // {"<arm>": [per joint], ...}; Debug of f64 is a valid JSON number (finite gains).
            let per_arm = |pick: fn(&crate::physics::JointGains) -> &Vec<f64>| {
                let arms: Vec<String> = setup
                    .arm_names
                    .iter()
                    .zip(gains)
                    .map(|(n, g)| format!("{n:?}:{:?}", pick(g)))
                    .collect();
                format!("{{{}}}", arms.join(","))
            };
            put(
                "physics",
                format!(
                    r#"{{"physics_rate_hz":{},"substeps":{},"pgs_iterations":{},"stabilization_iterations":{},"direct_weld_solve":{},"implicit_velocity_terms":{},"feedforward":{},"gravity_m_s2":{:?},"effort_scale":{:?},"joint_stiffness_nm_per_rad":{},"joint_damping_nms_per_rad":{}}}"#,
                    p.physics_rate_hz_used(setup.control_rate_hz),
                    p.substeps,
                    p.pgs_iterations,
                    p.stabilization_iterations,
                    p.direct_weld_solve,
                    p.implicit_velocity_terms,
                    p.feedforward,
                    p.gravity.as_slice(),
                    p.effort_scale,
                    per_arm(|g| &g.0),
                    per_arm(|g| &g.1)
                ),
            );
        }
        put("log_epoch_ns", LOG_EPOCH_NS.to_string());
        let quoted = |v: &[String]| v.iter().map(|n| format!("{n:?}")).collect::<Vec<_>>().join(",");
        put("arm_names", format!("[{}]", quoted(&setup.arm_names)));
        // The frame /tf is rooted at (the arms' common base), which a layout's 3D view follows.
        put("root_frame", robot.root_link().to_string());
        put(
            "joint_names",
            format!("[[{}],[{}]]", quoted(&joint_names[0]), quoted(&joint_names[1])),
        );
        // {"joints": Hz or null (every control step), ...}
        let rate = |r: Option<f64>| r.map_or("null".to_string(), |r| format!("{r:?}"));
        put(
            "log_rates_hz",
            format!(
                r#"{{"joints":{},"wrenches":{},"payload":{},"tf":{}}}"#,
                rate(rates.joints_hz),
                rate(rates.wrenches_hz),
                rate(rates.payload_hz),
                rate(rates.tf_hz)
            ),
        );
        // What is kept: the control rate over each group's whole number of steps. Without
        // physics no wrench is logged, so none is listed as kept.
        let control_hz = setup.control_rate_hz;
        let e = rates.every(control_hz);
        let kept = |n: usize| format!("{:?}", control_hz / n as f64);
        let wrenches = match physics {
            Some(_) => format!(r#""wrenches":{},"#, kept(e.wrenches)),
            None => String::new(),
        };
        put(
            "log_rates_kept_hz",
            format!(
                r#"{{"joints":{},{wrenches}"payload":{},"tf":{}}}"#,
                kept(e.joints),
                kept(e.payload),
                kept(e.tf)
            ),
        );
        put("log_encoding", "protobuf".to_string());
        Ok(LogContext {
            urdf,
            model,
            root_frame: robot.root_link().to_string(),
            arm_names: setup.arm_names.clone(),
            // Without physics no wrench is logged; the tool frames stand in.
            sensor_frames: match physics {
                Some(p) => p.sensor_frames.clone(),
                None => std::array::from_fn(|a| setup.chains[a].tool_frame().to_string()),
            },
            joint_names,
            payload_size_m: setup.scenario.payload.size_m,
            control_rate_hz: setup.control_rate_hz,
            physics: physics.is_some(),
            metadata: m,
        })
    }
}
