//! The built-in scenarios, compiled in from this crate's `scenarios/` folder (the repository's
//! `assets/scenarios/` holds the user-facing copies, kept byte-identical by a test).

/// The built-in scenarios: `(name, TOML text)`.
pub const BUILT_IN: [(&str, &str); 3] = [
    ("paper-rmpc", include_str!("../../scenarios/paper-rmpc.toml")),
    ("paper-rmrc", include_str!("../../scenarios/paper-rmrc.toml")),
    ("paper-rmac", include_str!("../../scenarios/paper-rmac.toml")),
];

/// The text of the built-in scenario `name`.
pub(super) fn text(name: &str) -> Option<&'static str> {
    BUILT_IN.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// The built-in names, in order.
pub(super) fn names() -> Vec<&'static str> {
    BUILT_IN.iter().map(|(n, _)| *n).collect()
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    use super::*;
    use crate::scenario::Scenario;

    #[test]
    fn built_in_scenarios_parse() {
        for (name, _) in BUILT_IN {
            let s = Scenario::load(name).unwrap();
            assert_eq!(s.name, name);
            assert_eq!(s.payload.mass_kg, 10.0);
            assert!((s.payload.inertia_kg_m2[(0, 0)] - 1.3418e-2).abs() < 1e-15);
            assert_eq!(s.trajectory.duration_s(), 10.0);
        }
        let s = Scenario::load("paper-rmac").unwrap();
        let end = s.trajectory.sample(10.0).pose;
        assert!((end.translation.vector - Vector3::new(0.8, 0.2, 0.0)).amax() < 1e-15);
        let e = bimanual_kinematics::se3::to_euler_xyz(&end.rotation).map(f64::to_degrees);
        assert!((e - Vector3::new(5.0, 10.0, 15.0)).amax() < 1e-12);
    }
}
