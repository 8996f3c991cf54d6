"""The Python API: shapes, conventions, batch forms, reprs and typed errors."""

import ast
import pathlib

import numpy as np
import pytest

import bimanual
from conftest import random_q


def test_humanoid_arms(robot):
    assert robot.arm_names == ["left", "right"]
    assert robot.root_frame == "torso"
    left = robot.arm("left")
    assert left.dof == 7
    assert left.joint_names == [f"left_j{i}" for i in range(1, 8)]
    assert left.limits.shape == (7, 2)
    np.testing.assert_allclose(np.degrees(left.limits[:, 1]), [180, 120, 170, 150, 170, 120, 180])
    assert robot["right"].tool_frame == "right_tool"
    assert "left_ft_sensor" in left.fixed_frames
    assert repr(left) == 'Arm(name="left", dof=7, base_frame="torso", tool_frame="left_tool")'
    assert repr(robot).startswith('Robot(name="bimanual_humanoid"')


def test_shapes_and_dtypes(robot):
    arm = robot.arm("left")
    q = np.full(7, 0.2)
    qd = np.full(7, -0.3)
    assert arm.fk(q).shape == (4, 4)
    assert arm.frames(q).shape == (7, 4, 4)
    assert arm.jacobian(q).shape == (6, 7)
    assert arm.jacobian(q, frame="body").shape == (6, 7)
    assert arm.jacobian_dot(q, qd).shape == (6, 7)
    assert arm.bias_acceleration(q, qd).shape == (6,)
    assert arm.twist(q, qd).shape == (6,)
    assert arm.singular_values(q).shape == (6,)
    assert arm.fk(q).dtype == np.float64
    # Lists, tuples and non-contiguous views are accepted as well as arrays.
    np.testing.assert_array_equal(arm.fk(list(q)), arm.fk(q))
    wide = np.zeros((7, 2))
    wide[:, 0] = q
    np.testing.assert_array_equal(arm.fk(wide[:, 0]), arm.fk(q))
    np.testing.assert_array_equal(arm.fk(q.astype(np.float32)), arm.fk(q.astype(np.float32).astype(float)))


def test_conventions(robot):
    """Twist = J q̇, body Jacobian = tool-axes rotation of the base one, manipulability."""
    arm = robot.arm("right")
    q = np.array([0.3, -0.5, 0.2, 1.1, -0.4, 0.6, 0.1])
    qd = np.array([0.2, 0.1, -0.3, 0.4, 0.5, -0.6, 0.7])
    J = arm.jacobian(q)
    np.testing.assert_allclose(arm.twist(q, qd), J @ qd, atol=1e-15)
    R = arm.fk(q)[:3, :3]
    Jb = arm.jacobian(q, frame="body")
    np.testing.assert_allclose(Jb[:3], R.T @ J[:3], atol=1e-15)
    np.testing.assert_allclose(Jb[3:], R.T @ J[3:], atol=1e-15)
    np.testing.assert_allclose(arm.manipulability(q), np.sqrt(np.linalg.det(J @ J.T)), rtol=1e-12)
    np.testing.assert_allclose(arm.singular_values(q), np.linalg.svd(J, compute_uv=False), rtol=1e-12)
    np.testing.assert_allclose(arm.jacobian_dot(q, qd) @ qd, arm.bias_acceleration(q, qd), atol=1e-13)


def test_batch_equals_single_calls(robot, rng):
    arm = robot.arm("left")
    Q = random_q(arm, rng, 300)
    T = arm.fk_batch(Q)
    J = arm.jacobian_batch(Q, frame="body")
    for k in range(0, 300, 7):
        np.testing.assert_array_equal(T[k], arm.fk(Q[k]))
        np.testing.assert_array_equal(J[k], arm.jacobian(Q[k], frame="body"))
    assert arm.fk_batch(np.zeros((0, 7))).shape == (0, 4, 4)
    # Large batches are split over threads: every slot must still hold its own answer.
    Q = random_q(arm, rng, 50_001)
    J = arm.jacobian_batch(Q)
    for k in list(range(0, 50_001, 997)) + [50_000]:
        np.testing.assert_array_equal(J[k], arm.jacobian(Q[k]))


def test_ik_result_and_warm_start(robot):
    arm = robot.arm("left")
    q_true = np.array([0.4, 0.3, -0.2, 1.2, 0.1, -0.5, 0.3])
    res = arm.ik_result(arm.fk(q_true), q_true + 0.05)
    assert res.residual_m <= 1e-10 and res.residual_rad <= 1e-10
    assert res.restarts == 0 and res.iterations < 10
    np.testing.assert_allclose(arm.fk(res.q), arm.fk(q_true), atol=1e-10)
    assert repr(res).startswith("IkResult(q=[")


def test_from_dh_matches_closed_form():
    a1, a2 = 0.7, 0.4
    arm = bimanual.Arm.from_dh([[a1, 0, 0, 0], [a2, 0, 0, 0]], limits=[[-3, 3], [-2, 2]], joint_names=["s", "e"])
    q1, q2 = 0.3, -1.1
    T = arm.fk([q1, q2])
    np.testing.assert_allclose(T[:2, 3], [a1 * np.cos(q1) + a2 * np.cos(q1 + q2), a1 * np.sin(q1) + a2 * np.sin(q1 + q2)], atol=1e-15)
    assert arm.joint_names == ["s", "e"]
    np.testing.assert_array_equal(arm.limits, [[-3, 3], [-2, 2]])
    shifted = bimanual.Arm.from_dh([[a1, 0, 0, 0], [a2, 0, 0, 0]], base=np.array([[1, 0, 0, 5.0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]))
    np.testing.assert_allclose(shifted.fk([q1, q2])[:3, 3], T[:3, 3] + [5, 0, 0], atol=1e-15)


def test_humanoid_dh_table_through_python_matches_urdf(robot, rng):
    """The issue's D-H table entered by hand reproduces the bundled URDF arm."""
    d = np.radians
    rows = [[0, d(90), 0, 0], [0, d(90), 0, d(90)], [0.5, 0, 0, 0], [0.5, 0, 0, 0], [0, d(90), 0, 0], [0, d(-90), 0, 0], [0, 0, 0.15, 0]]
    c, s = 0.0, 1.0  # Ry(+90°)
    base = np.array([[c, 0, s, 0], [0, 1, 0, 0.30], [-s, 0, c, 0.25], [0, 0, 0, 1]])
    dh = bimanual.Arm.from_dh(rows, base=base)
    left = robot.arm("left")
    for q in random_q(left, rng, 200):
        np.testing.assert_allclose(dh.fk(q), left.fk(q), atol=1e-12)


def test_urdf_file_loading(humanoid_urdf_path):
    r = bimanual.Robot.from_urdf(humanoid_urdf_path, arms={"left": ("torso", "left_tool"), "right": ("torso", "right_tool")})
    assert r.arm_names == ["left", "right"]
    assert r.urdf == bimanual.assets.text("robots/humanoid.urdf")
    sensor_arm = bimanual.Robot.from_urdf(humanoid_urdf_path, arms={"l": ("torso", "left_ft_sensor")}).arm("l")
    q = np.full(7, 0.1)
    np.testing.assert_allclose(sensor_arm.fk(q), r.arm("left").frame_pose("left_ft_sensor", q), atol=1e-15)


@pytest.mark.parametrize(
    "call, exc, message",
    [
        (lambda a: a.fk(np.zeros(6)), bimanual.ShapeError, "q: expected shape (7,) (joint angles, rad), got (6,)"),
        (lambda a: a.fk(np.zeros((7, 1))), bimanual.ShapeError, "q: expected shape (7,) (joint angles, rad), got (7, 1)"),
        (lambda a: a.fk("left"), bimanual.ArgumentTypeError, "q: expected an array of real numbers, got str"),
        (lambda a: a.fk(None), bimanual.ArgumentTypeError, "q: expected an array of real numbers, got NoneType"),
        (lambda a: a.fk(["a"] * 7), bimanual.ArgumentTypeError, "q: expected real numbers, got an array of text"),
        (lambda a: a.fk([0, 0, 0, np.nan, 0, 0, 0]), bimanual.NonFiniteError, "q[3] is NaN, which is not a finite number"),
        (lambda a: a.jacobian(np.zeros(7), frame="world"), bimanual.ArgumentError, 'frame: expected "base" or "body" (also "tool"), got "world"'),
        (lambda a: a.jacobian_dot(np.zeros(7), [np.inf] * 7), bimanual.NonFiniteError, "qd[0] is inf"),
        (lambda a: a.fk_batch(np.zeros((5, 6))), bimanual.ShapeError, "Q: expected shape (N, 7), got (5, 6)"),
        (lambda a: a.fk_batch(np.array([[0.0] * 7, [np.nan] * 7])), bimanual.NonFiniteError, "Q[1, 0] is NaN"),
        (lambda a: a.ik(np.eye(3), np.zeros(7)), bimanual.ShapeError, "pose: expected shape (4, 4)"),
        (lambda a: a.ik(np.diag([1.0, 1, -1, 1]), np.zeros(7)), bimanual.ArgumentError, "pose: not a rigid transform: rotation block has determinant -1"),
        (lambda a: a.ik(np.eye(4), np.full(7, 3.0)), bimanual.LimitError, "arm 'left': q0: joint 'left_j2' is at 3.000000 rad, outside its limits"),
        (lambda a: a.frame_pose("nose", np.zeros(7)), bimanual.ArgumentError, 'name: arm has no frame "nose"'),
    ],
)
def test_bad_input_raises_typed_errors(robot, call, exc, message):
    with pytest.raises(exc) as info:
        call(robot.arm("left"))
    assert message in str(info.value)
    assert isinstance(info.value, bimanual.BimanualError)


def test_unreachable_ik_carries_residual(robot):
    arm = robot.arm("left")
    far = np.eye(4)
    far[:3, 3] = [3.0, 0.0, 0.0]
    with pytest.raises(bimanual.IkError) as info:
        arm.ik(far, np.zeros(7), restarts=2)
    assert 1.6 < info.value.residual_m < 2.0
    assert info.value.iterations > 0
    assert isinstance(info.value, ValueError)


def test_limit_error_attributes(robot):
    with pytest.raises(bimanual.LimitError) as info:
        robot.arm("right").ik(np.eye(4), [0, 0, 0, 2.7, 0, 0, 0])
    e = info.value
    assert (e.joint, e.value_rad) == ("right_j4", 2.7)
    assert e.upper_rad == pytest.approx(np.radians(150))


@pytest.mark.parametrize(
    "text, arms, message",
    [
        ("<robot name='r'><link name='a'>", {"x": ("a", "a")}, "URDF text: URDF could not be parsed"),
        ("<robot name='r'><link name='a'/></robot>", {"x": ("a", "b")}, "URDF text: URDF link 'b' does not exist"),
        (
            "<robot name='r'><link name='a'/><link name='b'/><joint name='p' type='prismatic'><parent link='a'/><child link='b'/>"
            "<limit lower='0' upper='1' effort='1' velocity='1'/></joint></robot>",
            {"x": ("a", "b")},
            "URDF joint 'p' has type prismatic",
        ),
    ],
)
def test_bad_urdf_raises_model_error(text, arms, message):
    with pytest.raises(bimanual.ModelError) as info:
        bimanual.Robot.from_urdf_string(text, arms=arms)
    assert message in str(info.value)


def test_other_model_errors(tmp_path, humanoid_urdf_path):
    with pytest.raises(bimanual.ModelError, match="cannot read URDF file"):
        bimanual.Robot.from_urdf(tmp_path / "missing.urdf", arms={"a": ("torso", "left_tool")})
    with pytest.raises(bimanual.ArgumentError, match="arms: give at least one arm"):
        bimanual.Robot.from_urdf(humanoid_urdf_path, arms={})
    with pytest.raises(bimanual.ArgumentTypeError, match=r"arms\[\"a\"\]: expected a \(base_link, tip_link\) pair"):
        bimanual.Robot.from_urdf(humanoid_urdf_path, arms={"a": "torso"})
    with pytest.raises(bimanual.ModelError, match="starts at 'left_base' but the first arm starts at 'torso'"):
        bimanual.Robot.from_urdf(humanoid_urdf_path, arms={"a": ("torso", "left_tool"), "b": ("left_base", "left_tool")})
    with pytest.raises(bimanual.NonFiniteError, match=r"rows\[0, 0\] is NaN"):
        bimanual.Arm.from_dh([[np.nan, 0, 0, 0]])
    with pytest.raises(bimanual.ModelError, match=r"joint 'joint1': limits \[1, -1\] rad are not an interval"):
        bimanual.Arm.from_dh([[0.1, 0, 0, 0]], limits=[[1, -1]])
    with pytest.raises(bimanual.ShapeError, match=r"rows: expected shape \(N, 4\), got \(1, 3\)"):
        bimanual.Arm.from_dh([[0, 0, 0]])
    with pytest.raises(bimanual.ArgumentError, match="no arm \"middle\""):
        bimanual.Robot.humanoid().arm("middle")


def test_stubs_list_every_public_member():
    """The .pyi stubs and the extension module name the same classes and methods."""
    stub = ast.parse((pathlib.Path(bimanual.__file__).parent / "_core.pyi").read_text())
    declared = {}
    for node in stub.body:
        if isinstance(node, ast.ClassDef):
            declared[node.name] = {n.name for n in node.body if isinstance(n, ast.FunctionDef)}
        elif isinstance(node, ast.FunctionDef):
            declared[node.name] = set()
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and not node.target.id.startswith("_"):
            declared[node.target.id] = set()
    for name, members in declared.items():
        obj = getattr(bimanual._core, name)
        if isinstance(obj, type):
            public = {m for m in dir(obj) if not m.startswith("_")} | ({"__getitem__", "__enter__", "__exit__"} & set(dir(obj)))
            members = members - {"__init__"}
            assert public == members, f"{name}: stub lacks {public - members}, runtime lacks {members - public}"
    runtime = {n for n in dir(bimanual._core) if not n.startswith("_")}
    assert runtime == set(declared), runtime ^ set(declared)


def _stub_signatures():
    """{qualified name: [(parameter, kind, default or <required>)]} from the .pyi stubs."""
    stub = ast.parse((pathlib.Path(bimanual.__file__).parent / "_core.pyi").read_text())
    out = {}

    def params(fn):
        a = fn.args
        pos = a.posonlyargs + a.args
        defaults = [None] * (len(pos) - len(a.defaults)) + list(a.defaults)
        rows = [(p.arg, "positional", "<required>" if d is None else ast.literal_eval(d)) for p, d in zip(pos, defaults)]
        rows += [(p.arg, "keyword", "<required>" if d is None else ast.literal_eval(d))
                 for p, d in zip(a.kwonlyargs, a.kw_defaults)]
        return [r for r in rows if r[0] != "self"]

    for node in stub.body:
        if isinstance(node, ast.ClassDef):
            for fn in node.body:
                if isinstance(fn, ast.FunctionDef) and not any(
                        isinstance(d, ast.Name) and d.id == "property" for d in fn.decorator_list):
                    out[f"{node.name}.{fn.name}"] = params(fn)
        elif isinstance(node, ast.FunctionDef):
            out[node.name] = params(node)
    return out


def test_stub_signatures_and_defaults_match_the_runtime():
    """Every parameter the stubs declare has the same name, kind and default at runtime."""
    import inspect

    checked = 0
    for name, stub_params in _stub_signatures().items():
        owner, _, member = name.rpartition(".")
        obj = getattr(bimanual._core, owner) if owner else bimanual._core
        fn = obj if member == "__init__" and False else getattr(obj, member)
        if member == "__init__":
            fn = obj
        try:
            sig = inspect.signature(fn)
        except (TypeError, ValueError):
            continue  # no runtime signature (e.g. slot wrappers)
        runtime = []
        for p in sig.parameters.values():
            if p.name == "self":
                continue
            kind = "keyword" if p.kind is p.KEYWORD_ONLY else "positional"
            runtime.append((p.name, kind, "<required>" if p.default is p.empty else p.default))
        assert runtime == stub_params, f"{name}:\n runtime {runtime}\n stub    {stub_params}"
        checked += 1
    assert checked >= 20


def test_ik_signature_defaults_are_the_rust_defaults():
    import inspect

    for fn in (bimanual.Arm.ik, bimanual.Arm.ik_result):
        params = inspect.signature(fn).parameters
        for name, value in bimanual._core.IK_DEFAULTS.items():
            assert params[name].default == value, (fn.__name__, name)


def test_assets_are_bundled(tmp_path):
    assert "robots/humanoid.urdf" in bimanual.assets.names()
    p = bimanual.assets.path("robots/humanoid.urdf", directory=tmp_path)
    assert p.read_text() == bimanual.assets.text("robots/humanoid.urdf")
    assert bimanual.assets.path("robots/humanoid.urdf", directory=tmp_path) == p


def test_cli_humanoid(capsys):
    from bimanual.cli import main

    assert main(["humanoid"]) == 0
    out = capsys.readouterr().out
    assert "left_j4" in out and "torso -> right_tool" in out


def test_scenario_simulation_gives_the_files_physics_settings_in_si_units():
    s = bimanual.Scenario.load("paper-rmpc")
    assert all(v is None for k, v in s.simulation.items() if k != "grasp_offset_m")
    np.testing.assert_array_equal(s.simulation["grasp_offset_m"], np.zeros((2, 3)))
    s = s.with_values({"simulation.substeps": 2, "simulation.effort_scale": 0.5, "simulation.physics_rate_hz": 2000,
                       "simulation.grasp_offset_left_mm": [1.0, 2.0, 3.0], "simulation.feedforward": False})
    sim = s.simulation
    assert (sim["substeps"], sim["effort_scale"], sim["physics_rate_hz"], sim["feedforward"]) == (2, 0.5, 2000.0, False)
    np.testing.assert_allclose(sim["grasp_offset_m"], [[1e-3, 2e-3, 3e-3], [0.0, 0.0, 0.0]], rtol=1e-15)
