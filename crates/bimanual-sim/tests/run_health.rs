//! The run-health policy, the step-count rules and the record modes, through `build` on both
//! engines.

use bimanual_humanoid as humanoid;
use bimanual_kinematics::control::Level;
use bimanual_sim::{
    EngineKind, RecordMode, RunConfig, RunOptions, Scenario, SimError, Summary, build, health::Quantity,
};

fn scenario(edit: impl Fn(String) -> String) -> Scenario {
    let text = edit(Scenario::load("paper-rmrc").unwrap().source_text);
    Scenario::parse(&text, "edited.toml").unwrap()
}

fn run(scenario: &Scenario, options: RunOptions, engine: EngineKind) -> Result<Summary, SimError> {
    let robot = humanoid::robot().unwrap();
    let mut built = build(&robot, scenario, &RunConfig::new(options, engine))?;
    while !built.runner.is_done() {
        built.runner.advance(1000)?;
    }
    Ok(built.runner.summary())
}

/// The paper's open-loop resolution at 5 Hz (5.3 mm of tracking error, 0.93 mm of closed-chain
/// residual on the kinematic engine) against limits of 2 mm and 0.5 mm: a run that cannot track.
fn coarse() -> RunOptions {
    let mut options = RunOptions {
        control_rate_hz: Some(5.0),
        open_loop: true,
        ..RunOptions::new(Level::Velocity)
    };
    options.health.max_tracking_error_m = 2e-3;
    options.health.max_residual_m = 5e-4;
    options
}

#[test]
fn gains_the_control_rate_cannot_hold_are_refused_before_the_run() {
    let options = RunOptions {
        control_rate_hz: Some(5.0),
        ..RunOptions::new(Level::Velocity)
    };
    let robot = humanoid::robot().unwrap();
    match build(&robot, &scenario(|t| t), &RunConfig::new(options, EngineKind::Kinematic)) {
        Err(SimError::Setup(m)) => assert!(
            m.starts_with("control gain velocity_kp_per_s = 50 /s at the control rate 5 Hz (Δt = 0.2 s) breaks K_p Δt ≤ 2")
                && m.ends_with("lower it to at most 10 /s (scenario [control] velocity_kp_per_s) or raise the control rate to at least 25 Hz"),
            "{m}"
        ),
        other => panic!("expected a setup error, got {:?}", other.map(|_| ())),
    }
}

#[test]
fn a_run_that_cannot_track_fails_on_both_engines_with_time_arm_and_quantity() {
    let s = scenario(|t| t);
    for engine in [EngineKind::Kinematic, EngineKind::Rapier] {
        match run(&s, coarse(), engine) {
            Err(SimError::Unhealthy {
                time_s,
                quantity,
                value,
                threshold,
                ..
            }) => {
                assert!(time_s > 0.0 && time_s < 10.0, "{engine}: t = {time_s}");
                assert!(quantity.starts_with("tracking_error") || quantity.starts_with("residual"));
                assert!(value > threshold, "{engine}: {value} <= {threshold}");
            }
            // The physics world may lose the payload first: also a loud failure.
            Err(SimError::Diverged { .. }) if engine == EngineKind::Rapier => {}
            other => panic!("{engine}: expected a health failure, got {other:?}"),
        }
    }
}

#[test]
fn a_lenient_run_finishes_and_records_first_time_peak_and_count() {
    let s = scenario(|t| t);
    let options = RunOptions {
        strict: false,
        ..coarse()
    };
    let summary = run(&s, options, EngineKind::Kinematic).unwrap();
    assert_eq!(summary.samples, 51);
    let v = summary
        .violations
        .iter()
        .find(|v| v.quantity == Quantity::TrackingPosition && v.arm == Some(0))
        .expect("left arm tracking violation recorded");
    assert!(v.first_value > 2e-3 && v.peak_value >= v.first_value);
    assert!(v.peak_time_s >= v.first_time_s && v.samples >= 1 && v.samples <= 51);
    assert!(summary.table().contains("health violations"));
    assert!(
        summary
            .to_json()
            .contains(r#""quantity":"tracking_error_m","arm":"left""#)
    );
}

#[test]
fn the_paper_case_clears_every_default_threshold_by_far() {
    let summary = run(
        &scenario(|t| t),
        RunOptions::new(Level::Velocity),
        EngineKind::Kinematic,
    )
    .unwrap();
    assert!(summary.violations.is_empty());
    let max_mm = summary.max_position_error_mm.iter().cloned().fold(0.0, f64::max);
    // Defaults: 20 mm tracking, 2.5 mm residual; measured ~1e-7 mm on this engine.
    assert!(max_mm < 20.0 / 1e4 && summary.max_residual_mm < 2.5 / 1e4);
}

#[test]
fn hands_far_from_their_grasp_at_the_start_are_an_error_not_a_run() {
    let s = scenario(|t| {
        t.replace(
            "seed = \"natural\"",
            "q_left_deg = [0, 0, 0, 0, 0, 0, 0]\nq_right_deg = [0, 0, 0, 0, 0, 0, 0]",
        )
    });
    for engine in [EngineKind::Kinematic, EngineKind::Rapier] {
        match run(&s, RunOptions::new(Level::Velocity), engine) {
            Err(SimError::Scenario { key, problem, .. }) => {
                assert_eq!(key, "initial");
                assert!(
                    problem.contains("hand is") && problem.contains("from its grasp"),
                    "{problem}"
                );
            }
            other => panic!("{engine}: expected a scenario error, got {other:?}"),
        }
    }
}

#[test]
fn control_periods_must_divide_the_duration_and_stay_bounded() {
    let s = scenario(|t| t);
    for (rate, says) in [
        (0.06, "not a whole number of control periods"),
        (333.33, "not a whole number of control periods"),
        (1e7, "at most 86400000"),
        (f64::INFINITY, "positive number"),
    ] {
        let options = RunOptions {
            control_rate_hz: Some(rate),
            ..RunOptions::new(Level::Velocity)
        };
        match run(&s, options, EngineKind::Kinematic) {
            Err(SimError::Setup(m)) => assert!(m.starts_with("control_rate_hz: ") && m.contains(says), "{m}"),
            other => panic!("{rate} Hz: {other:?}"),
        }
    }
}

#[test]
fn record_modes_keep_what_they_say_and_the_summary_sees_every_step() {
    let s = scenario(|t| t.replace("duration_s = 10.0", "duration_s = 1.0"));
    let robot = humanoid::robot().unwrap();
    let mut summaries = Vec::new();
    for (mode, kept) in [
        (RecordMode::Full, 1001),
        (RecordMode::Decimated { rate_hz: 30.0 }, 1 + 1000 / 33 + 1),
        (RecordMode::Summary, 0),
    ] {
        let options = RunOptions {
            record: mode,
            ..RunOptions::new(Level::Velocity)
        };
        let mut built = build(&robot, &s, &RunConfig::new(options, EngineKind::Kinematic)).unwrap();
        while !built.runner.is_done() {
            built.runner.advance(100).unwrap();
        }
        let record = built.runner.record();
        assert_eq!(record.len(), kept, "{mode:?}");
        assert_eq!(record.q.capacity(), 14 * kept, "{mode:?}: reserved exactly");
        if kept > 0 {
            assert_eq!(*record.time_s.last().unwrap(), 1.0, "{mode:?}: the last sample is kept");
        }
        summaries.push(built.runner.summary());
    }
    assert_eq!(summaries[0].samples, 1001);
    assert_eq!(summaries[0], summaries[1]);
    assert_eq!(summaries[0], summaries[2]);
    assert_eq!(summaries[0], {
        let mut s = Summary::of(&{
            let options = RunOptions::new(Level::Velocity);
            let mut b = build(&robot, &s, &RunConfig::new(options, EngineKind::Kinematic)).unwrap();
            while !b.runner.is_done() {
                b.runner.advance(100).unwrap();
            }
            b.runner.into_record()
        });
        s.arm_names = summaries[0].arm_names.clone();
        s
    });
}

#[cfg(target_os = "linux")]
#[test]
fn a_record_no_machine_can_hold_is_an_error_before_the_run() {
    let s = scenario(|t| t.replace("duration_s = 10.0", "duration_s = 80000.0"));
    let options = RunOptions {
        control_rate_hz: Some(1000.0),
        ..RunOptions::new(Level::Velocity)
    };
    let robot = humanoid::robot().unwrap();
    // 8e7 samples × ~2 kB: far beyond this machine's memory.
    match build(&robot, &s, &RunConfig::new(options, EngineKind::Kinematic)) {
        Err(SimError::OutOfMemory(m)) => assert!(m.contains("record=\"decimated\""), "{m}"),
        Err(other) => panic!("{other:?}"),
        Ok(_) => panic!("a 160 GB record was reserved"),
    }
}

/// A user's loop: measured joints that put a hand off its grasp are an error naming the arm
/// before anything is commanded; the same joints pass with the check turned off.
#[test]
fn the_controller_refuses_measured_hands_off_their_grasp_naming_the_arm() {
    use bimanual_kinematics::coordination::JointState;
    use bimanual_sim::{Controller, Setup};
    let robot = humanoid::robot().unwrap();
    let s = scenario(|t| t);
    let setup = Setup::new(&robot, &s, &RunOptions::new(Level::Velocity)).unwrap();
    let q0 = setup.q0.clone();
    let mut c = Controller::new(setup).unwrap();
    let good = [JointState::at_rest(&q0[0]), JointState::at_rest(&q0[1])];
    c.step(0.0, Some([&good[0], &good[1]])).unwrap();
    let mut off = good.clone();
    off[1].q[0] += 0.05;
    let before = c.command(1).q.to_vec();
    match c.step(0.001, Some([&off[0], &off[1]])) {
        Err(SimError::Unhealthy {
            arm, quantity, message, ..
        }) => {
            assert_eq!(arm.as_deref(), Some("right"));
            assert!(quantity.starts_with("tracking_error"), "{quantity}");
            assert!(message.starts_with("measured q: far from the command"), "{message}");
        }
        other => panic!("expected Unhealthy, got {other:?}"),
    }
    assert_eq!(c.command(1).q, &before[..], "nothing was commanded");
    c.check_states(false);
    c.step(0.001, Some([&off[0], &off[1]])).unwrap();
}

#[test]
fn a_failed_run_goes_no_further_and_its_record_stops_at_the_failure() {
    let s = scenario(|t| t);
    for engine in [EngineKind::Kinematic, EngineKind::Rapier] {
        let robot = humanoid::robot().unwrap();
        let mut built = build(&robot, &s, &RunConfig::new(coarse(), engine)).unwrap();
        let first = built.runner.advance(usize::MAX).unwrap_err();
        let (steps, samples) = (built.runner.steps_done(), built.runner.record().time_s.len());
        // Asked again, it says why instead of stepping the failed world on.
        match built.runner.advance(usize::MAX) {
            Err(SimError::Ended(why)) => assert!(why.contains(&first.to_string()), "{engine}: {why}"),
            other => panic!("{engine}: expected Ended, got {other:?}"),
        }
        assert_eq!(built.runner.steps_done(), steps, "{engine}");
        assert_eq!(built.runner.record().time_s.len(), samples, "{engine}");
    }
}

#[test]
fn a_taken_record_ends_the_run_and_cannot_be_taken_twice() {
    let robot = humanoid::robot().unwrap();
    let options = RunOptions::new(Level::Velocity);
    let mut built = build(
        &robot,
        &scenario(|t| t),
        &RunConfig::new(options, EngineKind::Kinematic),
    )
    .unwrap();
    built.runner.advance(5).unwrap();
    let record = built.runner.take_record().unwrap();
    assert_eq!(record.time_s.len(), 6);
    assert!(matches!(built.runner.advance(1), Err(SimError::Ended(_))));
    assert!(matches!(built.runner.take_record(), Err(SimError::Ended(_))));
    assert_eq!(built.runner.steps_done(), 5);
    // The summary still covers what ran.
    assert_eq!(built.runner.summary().samples, 6);
}
