//! Order of accuracy of the controllers' discretisation, measured by halving the control
//! period: with all feedback gains zero (the pure resolution, nothing corrects the integration
//! error) the error after the paper's 10 s motion is O(Δt) for Euler's rule and O(Δt²) for the
//! midpoint rule, at velocity and at acceleration level.

use bimanual_humanoid as humanoid;
use bimanual_kinematics::control::{Discretization, Gains, Level, NullSpace};
use bimanual_sim::{KinematicEngine, RunOptions, Runner, Scenario, Setup};

/// Max payload position error (m) over the run at `rate_hz`, open loop, with `rule`.
fn open_loop_error(level: Level, rule: Discretization, rate_hz: f64) -> f64 {
    let robot = humanoid::robot().unwrap();
    let scenario = Scenario::load("paper-rmrc").unwrap();
    let options = RunOptions {
        control_rate_hz: Some(rate_hz),
        ..RunOptions::new(level)
    };
    let mut setup = Setup::new(&robot, &scenario, &options).unwrap();
    setup.settings.gains = Gains::open_loop();
    setup.settings.null_space = NullSpace::None;
    setup.settings.discretization = rule;
    let engine = Box::new(KinematicEngine::new([&setup.q0[0], &setup.q0[1]]));
    let mut runner = Runner::new(setup, engine).unwrap();
    while !runner.is_done() {
        runner.advance(10_000).unwrap();
    }
    runner
        .summary()
        .max_position_error_mm
        .iter()
        .cloned()
        .fold(0.0, f64::max)
        * 1e-3
}

/// log2 of the error ratio between Δt and Δt/2: the observed order of accuracy.
fn observed_order(level: Level, rule: Discretization) -> (f64, f64) {
    let coarse = open_loop_error(level, rule, 250.0);
    let fine = open_loop_error(level, rule, 500.0);
    ((coarse / fine).log2(), fine)
}

#[test]
fn euler_is_first_order_and_midpoint_second_order_at_both_levels() {
    // Measured (250 → 500 Hz): velocity Euler 1.00, midpoint 2.00; acceleration Euler 1.00,
    // midpoint 2.00 (to two decimals).
    for level in [Level::Velocity, Level::Acceleration] {
        let (euler, euler_err) = observed_order(level, Discretization::Euler);
        let (midpoint, midpoint_err) = observed_order(level, Discretization::Midpoint);
        eprintln!(
            "{level:?}: Euler order {euler:.3} ({euler_err:.3e} m), midpoint order {midpoint:.3} ({midpoint_err:.3e} m)"
        );
        assert!((euler - 1.0).abs() < 0.15, "{level:?}: Euler order {euler}");
        assert!((midpoint - 2.0).abs() < 0.15, "{level:?}: midpoint order {midpoint}");
        assert!(
            midpoint_err < euler_err / 50.0,
            "{level:?}: {midpoint_err} vs {euler_err}"
        );
    }
}
