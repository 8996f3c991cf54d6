"""Payload motions through timed waypoints: smooth (continuous velocity and acceleration),
through every waypoint, at rest at both ends, and tracked like the point-to-point quintic."""

import numpy as np
import pytest

import bimanual

WAYPOINTS = """
name = "through-waypoints"
[payload]
size_m = [0.4, 0.4, 0.4]
mass_kg = 10.0
inertia_kg_m2 = [0.013418, 0.013418, 0.013418]
[trajectory]
waypoints = [
  { time_s = 0.0, position_mm = [600, 0, 272], euler_xyz_deg = [0, 0, 0] },
  { time_s = 4.0, position_mm = [650, 40, 300], euler_xyz_deg = [0, 5, 5] },
  { time_s = 6.0, position_mm = [700, 40, 340], euler_xyz_deg = [5, 5, 10] },
  { time_s = 10.0, position_mm = [700, 0, 372], euler_xyz_deg = [0, 0, 15] },
]
hold_s = 0.5
"""


def test_the_path_goes_through_every_waypoint_smoothly_and_rests_at_the_ends():
    s = bimanual.Scenario.from_string(WAYPOINTS)
    assert s.duration_s == 10.5
    m = s.sample(np.array([0.0, 4.0, 6.0, 10.0, 10.5]))
    np.testing.assert_allclose(m["pose"][:, :3, 3] * 1e3, [[600, 0, 272], [650, 40, 300], [700, 40, 340],
                                                          [700, 0, 372], [700, 0, 372]], atol=1e-9)
    for k in (0, 3, 4):
        assert np.abs(m["velocity"][k]).max() < 1e-12 and np.abs(m["acceleration"][k]).max() < 1e-9
    # Continuous acceleration across the interior waypoints (both sides within 1e-9).
    for t in (4.0, 6.0):
        a = s.sample(np.array([t - 1e-9, t + 1e-9]))["acceleration"]
        np.testing.assert_allclose(a[0], a[1], atol=1e-6)
    # The acceleration is the derivative of the velocity (central differences, O(h²)).
    t = np.linspace(0.05, 9.95, 50)
    h = 1e-5
    v = s.sample(np.concatenate([t - h, t + h]))["velocity"]
    fd = (v[len(t):] - v[:len(t)]) / (2 * h)
    np.testing.assert_allclose(fd, s.sample(t)["acceleration"], atol=1e-6)


@pytest.mark.parametrize("level", ["position", "velocity", "acceleration"])
def test_waypoint_motions_are_tracked_at_every_level(level):
    r = bimanual.run(bimanual.Scenario.from_string(WAYPOINTS), level=level, progress=False)
    # Measured: RMPC 3.4e-8 mm, RMRC 1.7e-8 mm, RMAC 1.5e-7 mm (over 5 s instead of 10: 1.1e-6 mm,
    # second-order discretisation as for the quintic).
    assert max(r.summary().max_position_error_mm) < 1e-6


@pytest.mark.parametrize("edit, message", [
    (("time_s = 4.0", "time_s = 6.0"), "waypoint times must increase"),
    (("time_s = 0.0", "time_s = 0.5"), "first waypoint must be at time 0"),
    (("hold_s = 0.5", "hold_s = 0.5\nduration_s = 10.0"), "either waypoints or duration_s"),
    (("euler_xyz_deg = [5, 5, 10]", "euler_xyz_deg = [5, 5]"), r"waypoints\[2\].euler_xyz_deg: expected 3"),
])
def test_bad_waypoints_name_the_key(edit, message):
    with pytest.raises(bimanual.ScenarioError, match=message):
        bimanual.Scenario.from_string(WAYPOINTS.replace(*edit))


def test_waypoints_closer_than_a_microsecond_are_refused_not_sampled_to_nan():
    # A review: 1e-300 s apart, samples were NaN with no error (the pieces divide by Δt⁵).
    poses = np.stack([np.eye(4)] * 3)
    poses[1, 0, 3], poses[2, 0, 3] = 0.1, 0.2
    for gap in (1e-300, 1e-12, 9.9e-7):
        with pytest.raises(bimanual.ArgumentError, match=r"waypoint 1 at .* s after the one before, closer than 1e-6 s"):
            bimanual.PayloadTrajectory.waypoints([0.0, gap, 1.0], poses)
    sampled = bimanual.PayloadTrajectory.waypoints([0.0, 1e-6, 1.0], poses).sample(np.array([5e-7, 0.5]))
    assert all(np.isfinite(v).all() for v in sampled.values())
