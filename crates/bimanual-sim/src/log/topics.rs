//! The logged topics, their groups and the rate of each group.

/// One logged topic (an index into per-topic tables).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Topic(usize);

pub(super) const DESCRIPTION: Topic = Topic(0);
pub(super) const TF: Topic = Topic(1);
pub(super) const JOINTS: Topic = Topic(2);
pub(super) const WRENCH: [Topic; 2] = [Topic(3), Topic(4)];
pub(super) const DESIRED: Topic = Topic(5);
pub(super) const ACTUAL: Topic = Topic(6);
pub(super) const ERROR: Topic = Topic(7);
pub(super) const INTERNAL: Topic = Topic(8);
pub(super) const SCENE: Topic = Topic(9);
pub(super) const TOPIC_COUNT: usize = 10;

impl Topic {
    pub(super) fn index(self) -> usize {
        self.0
    }
}

/// How often each group of topics is logged (Hz). `None` logs every control step. A rate at or
/// above the control rate logs every step; below it, every round(control / rate)-th step, so the
/// kept rate is control / that (400 Hz asked at 1 kHz keeps every 3rd step: 333 Hz).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogRates {
    /// `/joint_states`.
    pub joints_hz: Option<f64>,
    /// `/wrench/<arm>` and `/internal_force` (physics runs).
    pub wrenches_hz: Option<f64>,
    /// `/payload/desired`, `/payload/actual` and `/tracking_error`.
    pub payload_hz: Option<f64>,
    /// `/tf` and `/scene` (what the 3D panel draws).
    pub tf_hz: Option<f64>,
}

impl Default for LogRates {
    /// Joints and wrenches at the control rate (what a controller or a force analysis needs
    /// sample by sample); the payload topics at 100 Hz and the 3D view at 50 Hz, which show a
    /// smooth motion as well, for a fifth fewer bytes than a log of every group at full rate
    /// (the run's own result has every sample).
    fn default() -> Self {
        LogRates {
            joints_hz: None,
            wrenches_hz: None,
            payload_hz: Some(100.0),
            tf_hz: Some(50.0),
        }
    }
}

/// The group names [`LogRates::set`] takes.
pub const RATE_GROUPS: [&str; 4] = ["joints", "wrenches", "payload", "tf"];

impl LogRates {
    /// Sets the rate of group `name` (one of [`RATE_GROUPS`]; `None` = every control step).
    pub fn set(&mut self, name: &str, rate_hz: Option<f64>) -> Result<(), String> {
        if let Some(r) = rate_hz
            && !(r.is_finite() && r > 0.0)
        {
            return Err(format!("log rate of {name} must be a positive number of Hz, got {r}"));
        }
        let slot = match name {
            "joints" => &mut self.joints_hz,
            "wrenches" => &mut self.wrenches_hz,
            "payload" => &mut self.payload_hz,
            "tf" => &mut self.tf_hz,
            _ => {
                return Err(format!(
                    "unknown log rate group '{name}' (expected one of: {})",
                    RATE_GROUPS.join(", ")
                ));
            }
        };
        *slot = rate_hz;
        Ok(())
    }

    /// Checks every rate (positive and finite).
    pub fn validate(&self) -> Result<(), String> {
        let mut copy = *self;
        for (name, r) in RATE_GROUPS.iter().zip(self.as_array()) {
            copy.set(name, r)?;
        }
        Ok(())
    }

    fn as_array(&self) -> [Option<f64>; 4] {
        [self.joints_hz, self.wrenches_hz, self.payload_hz, self.tf_hz]
    }

    /// Control steps between two messages of each group, in [`RATE_GROUPS`] order.
    pub(crate) fn every(&self, control_rate_hz: f64) -> Every {
        let steps = |r: Option<f64>| r.map_or(1, |r| ((control_rate_hz / r).round() as usize).max(1));
        let [joints, wrenches, payload, tf] = self.as_array().map(steps);
        Every {
            joints,
            wrenches,
            payload,
            tf,
        }
    }
}

/// Control steps between two messages of each group.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Every {
    pub(crate) joints: usize,
    pub(crate) wrenches: usize,
    pub(crate) payload: usize,
    pub(crate) tf: usize,
}

impl Every {
    /// Control steps between two messages of `topic` (its group's; 1 for the description,
    /// which is written once, at the start).
    pub(super) fn of(&self, topic: Topic) -> usize {
        match topic {
            JOINTS => self.joints,
            t if WRENCH.contains(&t) || t == INTERNAL => self.wrenches,
            DESIRED | ACTUAL | ERROR => self.payload,
            TF | SCENE => self.tf,
            _ => 1,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_topic_takes_its_groups_rate() {
        let e = Every {
            joints: 2,
            wrenches: 3,
            payload: 5,
            tf: 7,
        };
        assert_eq!(e.of(JOINTS), 2);
        assert_eq!([e.of(WRENCH[0]), e.of(WRENCH[1]), e.of(INTERNAL)], [3; 3]);
        assert_eq!([e.of(DESIRED), e.of(ACTUAL), e.of(ERROR)], [5; 3]);
        assert_eq!([e.of(TF), e.of(SCENE)], [7; 2]);
        assert_eq!(e.of(DESCRIPTION), 1, "written once, at the start");
    }

    #[test]
    fn rates_become_whole_steps_and_bad_ones_are_named() {
        let mut r = LogRates::default();
        assert_eq!(
            r.every(1000.0),
            Every {
                joints: 1,
                wrenches: 1,
                payload: 10,
                tf: 20
            }
        );
        r.set("joints", Some(100.0)).unwrap();
        r.set("wrenches", Some(5000.0)).unwrap(); // above the control rate: every step
        r.set("payload", Some(400.0)).unwrap();
        r.set("tf", None).unwrap();
        assert_eq!(
            r.every(1000.0),
            Every {
                joints: 10,
                wrenches: 1,
                payload: 3,
                tf: 1
            }
        );
        assert!(
            r.set("joint", Some(1.0))
                .unwrap_err()
                .contains("joints, wrenches, payload, tf")
        );
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = r.set("tf", Some(bad)).unwrap_err();
            assert!(e.contains("log rate of tf"), "{e}");
        }
        let bad = LogRates {
            payload_hz: Some(-3.0),
            ..LogRates::default()
        };
        assert!(bad.validate().unwrap_err().contains("payload"));
    }
}
