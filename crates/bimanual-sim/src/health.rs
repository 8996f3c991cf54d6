//! The run-health policy every engine shares.
//!
//! At setup each hand must hold its grasp on the payload; during the run each arm's tracking
//! error (the payload as its hand carries it, against the desired payload pose) and the
//! closed-chain residual (the hands against each other) must stay below thresholds. A strict
//! run stops at the first violation with [`SimError::Unhealthy`]; a lenient one keeps going and
//! records, per quantity and arm, when it first happened, how bad it got and for how many
//! samples. The defaults sit far above what the method achieves (the paper's cases stay below
//! 0.005 mm on every engine with the default settings) and far below what a broken run shows.

use bimanual_kinematics::Pose;
use bimanual_kinematics::se3::pose_error;
use nalgebra::Vector6;

use crate::error::SimError;

/// Thresholds of the run-health policy (SI units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HealthLimits {
    /// At setup, each hand within this of its grasp on the payload (m, rad).
    pub grasp_tolerance_m: f64,
    /// At setup, each hand within this angle of its grasp on the payload (rad).
    pub grasp_tolerance_rad: f64,
    /// During the run, the payload as each hand carries it within this of the desired pose.
    pub max_tracking_error_m: f64,
    /// During the run, the payload as each hand carries it within this angle of the desired
    /// attitude (rad).
    pub max_tracking_error_rad: f64,
    /// During the run, the hands within this of their grasp relative to each other.
    pub max_residual_m: f64,
    /// During the run, the hands within this angle of their grasp relative to each other (rad).
    pub max_residual_rad: f64,
}

impl Default for HealthLimits {
    fn default() -> Self {
        HealthLimits {
            grasp_tolerance_m: 1e-3,
            grasp_tolerance_rad: 0.1f64.to_radians(),
            max_tracking_error_m: 0.02,
            max_tracking_error_rad: 2f64.to_radians(),
            max_residual_m: 2.5e-3,
            max_residual_rad: 0.25f64.to_radians(),
        }
    }
}

impl HealthLimits {
    /// Names of the settable thresholds, as `run(health={...})` and scenario files spell them.
    pub const KEYS: [&'static str; 6] = [
        "grasp_tolerance_m",
        "grasp_tolerance_rad",
        "max_tracking_error_m",
        "max_tracking_error_rad",
        "max_residual_m",
        "max_residual_rad",
    ];

    /// Sets one threshold by name; it must be a positive number (inf turns a check off).
    pub fn set(&mut self, key: &str, value: f64) -> Result<(), String> {
        if value.is_nan() || value <= 0.0 {
            return Err(format!(
                "{key}: must be positive (inf turns the check off), got {value}"
            ));
        }
        let slot = match key {
            "grasp_tolerance_m" => &mut self.grasp_tolerance_m,
            "grasp_tolerance_rad" => &mut self.grasp_tolerance_rad,
            "max_tracking_error_m" => &mut self.max_tracking_error_m,
            "max_tracking_error_rad" => &mut self.max_tracking_error_rad,
            "max_residual_m" => &mut self.max_residual_m,
            "max_residual_rad" => &mut self.max_residual_rad,
            other => {
                return Err(format!(
                    "{other:?} is not a health threshold; expected one of {}",
                    Self::KEYS.join(", ")
                ));
            }
        };
        *slot = value;
        Ok(())
    }
}

/// What a check measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// Distance (m) between the desired payload position and the payload as one hand carries it.
    TrackingPosition,
    /// Rotation angle (rad) between the desired payload attitude and the payload as one hand
    /// carries it.
    TrackingAttitude,
    /// Position part (m) of the closed-chain residual: hand 1 relative to hand 0 against the
    /// grasp.
    ResidualPosition,
    /// Angle part (rad) of the closed-chain residual.
    ResidualAngle,
    /// Position part (m) of the commanded hands' closed-chain residual, on a physics engine
    /// (whose own residual is the weld's, closed by the physics however the commands disagree).
    CommandResidualPosition,
    /// Angle part (rad) of the commanded hands' closed-chain residual, on a physics engine.
    CommandResidualAngle,
}

impl Quantity {
    /// The quantity's name with its unit, as results and errors report it.
    pub fn name(self) -> &'static str {
        match self {
            Quantity::TrackingPosition => "tracking_error_m",
            Quantity::TrackingAttitude => "tracking_error_rad",
            Quantity::ResidualPosition => "residual_m",
            Quantity::ResidualAngle => "residual_rad",
            Quantity::CommandResidualPosition => "command_residual_m",
            Quantity::CommandResidualAngle => "command_residual_rad",
        }
    }

    /// The threshold key that bounds it.
    pub fn limit_key(self) -> &'static str {
        match self {
            Quantity::TrackingPosition => "max_tracking_error_m",
            Quantity::TrackingAttitude => "max_tracking_error_rad",
            Quantity::ResidualPosition | Quantity::CommandResidualPosition => "max_residual_m",
            Quantity::ResidualAngle | Quantity::CommandResidualAngle => "max_residual_rad",
        }
    }

    fn limit(self, l: &HealthLimits) -> f64 {
        match self {
            Quantity::TrackingPosition => l.max_tracking_error_m,
            Quantity::TrackingAttitude => l.max_tracking_error_rad,
            Quantity::ResidualPosition | Quantity::CommandResidualPosition => l.max_residual_m,
            Quantity::ResidualAngle | Quantity::CommandResidualAngle => l.max_residual_rad,
        }
    }

    /// `value` in the unit people read (mm, deg).
    pub fn readable(self, value: f64) -> String {
        match self {
            Quantity::TrackingPosition | Quantity::ResidualPosition | Quantity::CommandResidualPosition => {
                format!("{:.3} mm", value * 1e3)
            }
            Quantity::TrackingAttitude | Quantity::ResidualAngle | Quantity::CommandResidualAngle => {
                format!("{:.3}°", value.to_degrees())
            }
        }
    }

    /// `value` and `threshold` readable, with as many decimals as it takes to tell them apart
    /// (a value just over its limit must not read "3.000 mm exceeds the limit 3.000 mm").
    pub fn readable_pair(self, value: f64, threshold: f64) -> (String, String) {
        let (scale, unit) = match self {
            Quantity::TrackingPosition | Quantity::ResidualPosition | Quantity::CommandResidualPosition => (1e3, " mm"),
            Quantity::TrackingAttitude | Quantity::ResidualAngle | Quantity::CommandResidualAngle => {
                (180.0 / std::f64::consts::PI, "°")
            }
        };
        let (v, t) = (value * scale, threshold * scale);
        let mut digits = 3;
        while digits < 12 && format!("{v:.digits$}") == format!("{t:.digits$}") {
            digits += 1;
        }
        (format!("{v:.digits$}{unit}"), format!("{t:.digits$}{unit}"))
    }

    fn label(self) -> &'static str {
        match self {
            Quantity::TrackingPosition => "tracking error (position)",
            Quantity::TrackingAttitude => "tracking error (attitude)",
            Quantity::ResidualPosition => "closed-chain residual (position)",
            Quantity::ResidualAngle => "closed-chain residual (angle)",
            Quantity::CommandResidualPosition => "commanded closed-chain residual (position)",
            Quantity::CommandResidualAngle => "commanded closed-chain residual (angle)",
        }
    }
}

/// One quantity over its threshold, for one arm (or the closed chain, `arm = None`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Violation {
    /// What was over its threshold.
    pub quantity: Quantity,
    /// Index of the arm (0, 1), or None for the closed chain.
    pub arm: Option<usize>,
    /// The threshold it exceeded (m or rad, as `quantity`).
    pub threshold: f64,
    /// When it was first over the threshold (s).
    pub first_time_s: f64,
    /// Its value then (m or rad).
    pub first_value: f64,
    /// The worst value seen (NaN if it ever was NaN).
    pub peak_value: f64,
    /// When the worst value was seen (s).
    pub peak_time_s: f64,
    /// Samples over the threshold.
    pub samples: usize,
}

impl Violation {
    /// A sentence naming the time, the subject and the quantity.
    pub fn describe(&self, arm_names: &[String; 2]) -> String {
        let q = self.quantity;
        let (value, limit) = q.readable_pair(self.first_value, self.threshold);
        format!(
            "at t = {} s, {}: {} {value} exceeds the limit {limit} (health {}); worst {} at t = {} s over {} sample(s)",
            crate::error::number_to(self.first_time_s, 4),
            subject(self.arm, arm_names),
            q.label(),
            q.limit_key(),
            q.readable(self.peak_value),
            crate::error::number_to(self.peak_time_s, 4),
            self.samples
        )
    }
}

fn subject(arm: Option<usize>, arm_names: &[String; 2]) -> String {
    match arm {
        Some(i) => format!("{} arm", arm_names[i]),
        None => "closed chain".into(),
    }
}

/// Room for every (quantity, arm) pair, reserved up front so checks never allocate.
const MAX_VIOLATIONS: usize = 8;

/// The policy as a run applies it.
#[derive(Debug, Clone)]
pub struct Health {
    /// The thresholds it applies.
    pub limits: HealthLimits,
    /// Stop at the first violation (otherwise record and continue).
    pub strict: bool,
    violations: Vec<Violation>,
}

impl Health {
    /// The policy with `limits`; `strict` stops at the first violation.
    pub fn new(limits: HealthLimits, strict: bool) -> Self {
        Health {
            limits,
            strict,
            violations: Vec::with_capacity(MAX_VIOLATIONS),
        }
    }

    /// The violations recorded so far, one per quantity and arm, in the order first seen.
    pub fn violations(&self) -> &[Violation] {
        &self.violations
    }

    /// Checks one sample: the payload as each arm carries it against `desired`, and the
    /// closed-chain `residual` `[Δp; Δθ]`.
    pub fn check(
        &mut self,
        t: f64,
        desired: &Pose,
        by_arm: &[Pose; 2],
        residual: &Vector6<f64>,
        arm_names: &[String; 2],
    ) -> Result<(), SimError> {
        for (i, carried) in by_arm.iter().enumerate() {
            let e = pose_error(desired, carried);
            let (p, r) = split_norms(&e);
            self.one(t, Quantity::TrackingPosition, Some(i), p, arm_names)?;
            self.one(t, Quantity::TrackingAttitude, Some(i), r, arm_names)?;
        }
        let (p, r) = split_norms(residual);
        self.one(t, Quantity::ResidualPosition, None, p, arm_names)?;
        self.one(t, Quantity::ResidualAngle, None, r, arm_names)
    }

    /// Checks the commanded hands' closed-chain `residual` `[Δp; Δθ]` (a physics engine's own
    /// residual is the weld's) against the residual limits.
    pub fn check_command(&mut self, t: f64, residual: &Vector6<f64>, arm_names: &[String; 2]) -> Result<(), SimError> {
        let (p, r) = split_norms(residual);
        self.one(t, Quantity::CommandResidualPosition, None, p, arm_names)?;
        self.one(t, Quantity::CommandResidualAngle, None, r, arm_names)
    }

    fn one(
        &mut self,
        t: f64,
        quantity: Quantity,
        arm: Option<usize>,
        value: f64,
        arm_names: &[String; 2],
    ) -> Result<(), SimError> {
        let threshold = quantity.limit(&self.limits);
        // NaN counts as a violation: a diverged number is never healthy.
        if value <= threshold {
            return Ok(());
        }
        match self
            .violations
            .iter_mut()
            .find(|v| v.quantity == quantity && v.arm == arm)
        {
            Some(v) => {
                v.samples += 1;
                if value > v.peak_value || value.is_nan() {
                    v.peak_value = value;
                    v.peak_time_s = t;
                }
            }
            None => self.violations.push(Violation {
                quantity,
                arm,
                threshold,
                first_time_s: t,
                first_value: value,
                peak_value: value,
                peak_time_s: t,
                samples: 1,
            }),
        }
        if self.strict {
            let (shown, limit) = quantity.readable_pair(value, threshold);
            return Err(SimError::Unhealthy {
                time_s: t,
                arm: arm.map(|i| arm_names[i].clone()),
                quantity: quantity.name(),
                value,
                threshold,
                message: format!(
                    "at t = {} s, {}: {} {shown} exceeds the limit {limit} (health {}); \
                     pass strict=False to record violations and keep running",
                    crate::error::number_to(t, 4),
                    subject(arm, arm_names),
                    quantity.label(),
                    quantity.limit_key()
                ),
            });
        }
        Ok(())
    }
}

fn split_norms(e: &Vector6<f64>) -> (f64, f64) {
    (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm())
}

/// At setup: the hands' poses `hands` must match the grasp on the payload at `payload`.
pub fn check_grasp(
    limits: &HealthLimits,
    payload: &Pose,
    payload_from_hand: &[Pose; 2],
    hands: &[Pose; 2],
    arm_names: &[String; 2],
) -> Result<(), String> {
    for i in 0..2 {
        let want = payload * payload_from_hand[i];
        let (p, r) = split_norms(&pose_error(&want, &hands[i]));
        if !(p <= limits.grasp_tolerance_m && r <= limits.grasp_tolerance_rad) {
            return Err(format!(
                "the {} hand is {:.3} mm and {:.3}° from its grasp on the payload at the start pose \
                 (tolerance {} mm, {}°): the initial joint angles do not hold the payload",
                arm_names[i],
                p * 1e3,
                r.to_degrees(),
                limits.grasp_tolerance_m * 1e3,
                limits.grasp_tolerance_rad.to_degrees()
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use bimanual_kinematics::se3::pose;
    use nalgebra::{Rotation3, Vector3};

    fn names() -> [String; 2] {
        ["left".into(), "right".into()]
    }

    fn shifted(dx: f64) -> Pose {
        pose(Rotation3::identity(), Vector3::new(dx, 0.0, 0.0))
    }

    #[test]
    fn strict_runs_stop_at_the_first_violation_with_time_arm_and_quantity() {
        let mut h = Health::new(HealthLimits::default(), true);
        let ok = [Pose::identity(); 2];
        h.check(0.1, &Pose::identity(), &ok, &Vector6::zeros(), &names())
            .unwrap();
        let err = h
            .check(
                0.2,
                &Pose::identity(),
                &[Pose::identity(), shifted(0.03)],
                &Vector6::zeros(),
                &names(),
            )
            .unwrap_err();
        match err {
            SimError::Unhealthy {
                time_s,
                arm,
                quantity,
                value,
                threshold,
                ..
            } => {
                assert_eq!(time_s, 0.2);
                assert_eq!(arm.as_deref(), Some("right"));
                assert_eq!(quantity, "tracking_error_m");
                assert!((value - 0.03).abs() < 1e-15);
                assert_eq!(threshold, 0.02);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn lenient_runs_record_first_peak_and_count() {
        let mut h = Health::new(HealthLimits::default(), false);
        let mut residual = Vector6::zeros();
        for (k, dx) in [0.0, 0.003, 0.005, 0.004, 0.0].iter().enumerate() {
            residual[0] = *dx;
            h.check(k as f64, &Pose::identity(), &[Pose::identity(); 2], &residual, &names())
                .unwrap();
        }
        let v = h.violations();
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].quantity, Quantity::ResidualPosition);
        assert_eq!(v[0].arm, None);
        assert_eq!((v[0].first_time_s, v[0].first_value), (1.0, 0.003));
        assert_eq!((v[0].peak_time_s, v[0].peak_value), (2.0, 0.005));
        assert_eq!(v[0].samples, 3);
    }

    #[test]
    fn nan_is_never_healthy() {
        let mut h = Health::new(HealthLimits::default(), true);
        let mut residual = Vector6::zeros();
        residual[3] = f64::NAN;
        assert!(
            h.check(0.0, &Pose::identity(), &[Pose::identity(); 2], &residual, &names())
                .is_err()
        );
    }

    #[test]
    fn a_hand_off_its_grasp_is_named() {
        let l = HealthLimits::default();
        let grasp = [Pose::identity(); 2];
        assert!(
            check_grasp(
                &l,
                &Pose::identity(),
                &grasp,
                &[shifted(0.0009), Pose::identity()],
                &names()
            )
            .is_ok()
        );
        let e = check_grasp(
            &l,
            &Pose::identity(),
            &grasp,
            &[Pose::identity(), shifted(0.0011)],
            &names(),
        )
        .unwrap_err();
        assert!(
            e.starts_with("the right hand is 1.100 mm and 0.000° from its grasp"),
            "{e}"
        );
    }

    #[test]
    fn thresholds_are_set_by_name() {
        let mut l = HealthLimits::default();
        l.set("max_residual_m", 0.01).unwrap();
        assert_eq!(l.max_residual_m, 0.01);
        assert!(l.set("max_residual_m", 0.0).is_err());
        assert!(l.set("max_residual_m", f64::NAN).is_err());
        assert!(l.set("max_speed", 1.0).unwrap_err().contains("not a health threshold"));
        l.set("max_tracking_error_m", f64::INFINITY).unwrap();
    }
}
