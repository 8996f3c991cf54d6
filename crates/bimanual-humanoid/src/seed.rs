//! The natural-posture IK seeds: where the arms start when a scenario asks for `seed = "natural"`.

/// The natural-posture IK seeds (deg): elbow bent, hand in front of the shoulder. Both arms use
/// the same (unmirrored) D-H table, so the two seeds are not mirror images.
pub const NATURAL_SEED_LEFT_DEG: [f64; 7] = [-30.0, 0.0, -60.0, 105.0, 45.0, -60.0, -90.0];
/// The right arm's natural seed (deg), joints 1..7; see [`NATURAL_SEED_LEFT_DEG`].
pub const NATURAL_SEED_RIGHT_DEG: [f64; 7] = [95.0, 5.0, 50.0, -105.0, 10.0, 5.0, 45.0];

/// The natural seed of arm 0 (left) or 1 (right), rad.
pub fn natural_seed(arm: usize) -> [f64; 7] {
    let deg = if arm == 0 {
        NATURAL_SEED_LEFT_DEG
    } else {
        NATURAL_SEED_RIGHT_DEG
    };
    deg.map(f64::to_radians)
}
