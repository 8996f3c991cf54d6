"""Bad input, generated with Hypothesis, for every array entry point and run's scalar arguments.

What is checked, for ``Arm.fk`` … ``jacobian_batch``, ``ik``/``ik_result``, ``Arm.from_dh``,
``Scenario.sample`` and ``bimanual.run``:

1. never a crash: the risky cases (huge broadcast batches, huge time arrays, deep nesting,
   2**64 integers, unaligned buffers, endless iterators) run in a child process with a memory
   cap, which must exit normally having printed a bimanual exception;
2. never a hang: the child processes have timeouts and every in-process call is timed
   (a watchdog ends the whole run with a traceback if one call really hangs);
3. never a non-``bimanual`` exception: anything raised must be a ``BimanualError``;
4. for accepted inputs, the same answer (bit for bit) as for the C-contiguous float64 copy,
   whatever the memory layout (C, Fortran, transposed, negative steps, step slices,
   byte-swapped, read-only), the dtype (float32/16, long double, signed and unsigned ints:
   compared against the same values cast to float64) or the container (lists, tuples, 0-d
   arrays and NumPy scalars for scalars);

plus explicit cases for the typed errors (NonFiniteError naming the entry, ShapeError,
ArgumentTypeError, ArgumentError) of every argument.
"""

from __future__ import annotations

import faulthandler
import itertools
import math
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import bimanual

SETTINGS = settings(
    max_examples=60,
    deadline=None,  # bounded by CALL_LIMIT_S and the watchdog below instead (CI machines vary)
    derandomize=True,
    database=None,
    print_blob=False,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
)

#: No single call may take longer than this (the slowest legitimate one here is a few ms).
CALL_LIMIT_S = 5.0
#: A call that really hangs cannot be interrupted from Python: dump the stacks and exit.
WATCHDOG_S = 300.0
#: Child processes for the risky cases.
CHILD_TIMEOUT_S = 60.0
#: Address-space cap of a child (bytes): big enough for NumPy + bimanual, far below the
#: machine's memory, so an allocation that would have eaten the machine fails instead.
CHILD_MEMORY = 3 * 2**30


@pytest.fixture(autouse=True)
def _watchdog():
    faulthandler.dump_traceback_later(WATCHDOG_S, exit=True)
    yield
    faulthandler.cancel_dump_traceback_later()


ROBOT = bimanual.Robot.humanoid()
LEFT = ROBOT.arm("left")
RIGHT = ROBOT.arm("right")
#: A stand-alone D-H arm with 3 joints (one unlimited) so that n is not always 7.
DH3 = bimanual.Arm.from_dh(
    [[0.3, 0.2, 0.1, 0.0], [0.25, -1.0, 0.0, 0.5], [0.1, 0.0, 0.05, 0.0]],
    limits=[[-2.0, 2.0], [-1.5, 1.5], [-np.inf, np.inf]],
    joint_names=["a", "b", "c"],
)
ARMS = [LEFT, RIGHT, DH3]

_TEXT = bimanual.Scenario.load("paper-rmrc").text
assert "duration_s = 10.0" in _TEXT
#: paper-rmrc shortened to 0.05 s (50 control periods): a run takes milliseconds.
SHORT = bimanual.Scenario.from_string(_TEXT.replace("duration_s = 10.0", "duration_s = 0.05"))
SAMPLER = bimanual.Scenario.load("paper-rmrc")


# ---------------------------------------------------------------------------------------------
# Outcomes


def outcome(fn):
    """("ok", value) or ("err", type, message); any non-bimanual exception fails the test."""
    start = time.perf_counter()
    try:
        value = fn()
    except bimanual.BimanualError as e:
        result = ("err", type(e), str(e))
    else:
        result = ("ok", value)
    elapsed = time.perf_counter() - start
    assert elapsed < CALL_LIMIT_S, f"call took {elapsed:.1f} s"
    return result


def _plain(value):
    """Results made comparable: arrays, IkResult fields, dicts of arrays."""
    if isinstance(value, bimanual.IkResult):
        return ("IkResult", value.q, value.residual_m, value.residual_rad, value.iterations, value.restarts)
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, bimanual.Arm):
        return ("Arm", value.dof, value.joint_names, value.limits, value.fixed_frames)
    return value


def assert_same(got, want):
    """Two outcomes are the same: equal values bit for bit, or the same error and message."""
    assert got[0] == want[0], f"{got} != {want}"
    if got[0] == "err":
        assert got[1] is want[1] and got[2] == want[2], f"{got} != {want}"
        return
    g, w = _plain(got[1]), _plain(want[1])
    if isinstance(w, dict):
        assert g.keys() == w.keys()
        for k in w:
            np.testing.assert_array_equal(g[k], w[k], strict=True)
    elif isinstance(w, tuple):
        assert len(g) == len(w)
        for a, b in zip(g, w):
            np.testing.assert_array_equal(a, b, strict=True)
    else:
        np.testing.assert_array_equal(g, w, strict=True)


def _index_text(shape, flat):
    return ", ".join(str(int(i)) for i in np.unravel_index(flat, shape)) if shape else ""


def expect_error(fn, cls, *fragments):
    kind, *rest = outcome(fn)
    assert kind == "err", f"expected {cls.__name__}, got a result {rest}"
    got_cls, message = rest
    assert issubclass(got_cls, cls), f"expected {cls.__name__}, got {got_cls.__name__}: {message}"
    for f in fragments:
        assert f in message, f"{f!r} not in {message!r}"
    return message


# ---------------------------------------------------------------------------------------------
# Strategies: values, dtypes, layouts

FLOAT_DTYPES = [np.float64, np.float32, np.float16, np.longdouble]
INT_DTYPES = [np.int64, np.int32, np.int8, np.uint8, np.uint64, np.uint16]
REAL_DTYPES = FLOAT_DTYPES + INT_DTYPES


def elements(dtype, lo=-4.0, hi=4.0, wide=True):
    """Values of `dtype`: mostly in [lo, hi], sometimes anywhere the dtype reaches (finite)."""
    dtype = np.dtype(dtype)
    if dtype.kind == "f":
        width = {2: 16, 4: 32}.get(dtype.itemsize, 64)
        small = st.floats(lo, hi, width=width)
        if not wide:
            return small
        full = st.floats(allow_nan=False, allow_infinity=False, width=width)
        return st.one_of(small, small, full)
    info = np.iinfo(dtype)
    small = st.integers(max(info.min, math.ceil(lo)), min(info.max, math.floor(hi)))
    if not wide:
        return small
    return st.one_of(small, small, st.integers(info.min, info.max))


def real_arrays(shape, lo=-4.0, hi=4.0, dtypes=REAL_DTYPES, wide=True):
    return st.sampled_from(dtypes).flatmap(
        lambda d: hnp.arrays(d, shape, elements=elements(d, lo, hi, wide))
    )


def _all(a):
    return (slice(None, None, -1),) * a.ndim


def _nested_tuples(x):
    return tuple(_nested_tuples(v) for v in x) if isinstance(x, list) else x


def _stepped(a, k):
    if a.ndim == 0:
        return a
    big = np.zeros(tuple(k * d for d in a.shape), dtype=a.dtype)
    idx = (slice(None, None, k),) * a.ndim
    big[idx] = a
    return big[idx]


def _readonly(a):
    b = a.copy()
    b.flags.writeable = False
    return b


def _first_reversed(a):
    return a if a.ndim == 0 else a[::-1].copy()[::-1]


#: Same logical values, other memory layouts and containers.
LAYOUTS = {
    "c": lambda a: np.array(a, order="C"),
    "fortran": lambda a: np.array(a, order="F"),
    "transposed": lambda a: np.array(a.T, order="C").T,
    "reversed": lambda a: np.array(a[_all(a)], order="C")[_all(a)],
    "first_axis_reversed": _first_reversed,
    "step2": lambda a: _stepped(a, 2),
    "step3": lambda a: _stepped(a, 3),
    "byteswapped": lambda a: a.astype(a.dtype.newbyteorder()),
    "readonly": _readonly,
    "list": lambda a: a.tolist(),
    "tuple": lambda a: _nested_tuples(a.tolist()),
}
layouts = st.sampled_from(sorted(LAYOUTS))


def as64(a):
    """The reference input: the same values as a C-contiguous float64 array."""
    return np.array(np.asarray(a), dtype=np.float64, order="C")


def _limits_strategy(arm, margin=0.05):
    lim = arm.limits
    lo = np.where(np.isfinite(lim[:, 0]), lim[:, 0], -3.0)
    hi = np.where(np.isfinite(lim[:, 1]), lim[:, 1], 3.0)
    return lo + margin * (hi - lo), hi - margin * (hi - lo)


@st.composite
def q_within_limits(draw, arm, dtypes=(np.float64, np.float32)):
    """Joint angles inside the arm's limits, in one of `dtypes` (ints: whole radians)."""
    lo, hi = _limits_strategy(arm)
    u = draw(hnp.arrays(np.float64, arm.dof, elements=st.floats(0, 1)))
    q = lo + u * (hi - lo)
    dtype = np.dtype(draw(st.sampled_from(dtypes)))
    if dtype.kind in "iu":
        q = np.clip(np.round(q), np.ceil(lo), np.floor(hi))
        if dtype.kind == "u":
            q = np.abs(q) * (np.floor(hi) >= np.abs(q))
    return q.astype(dtype)


# ---------------------------------------------------------------------------------------------
# 4. Same answer whatever the layout, dtype or container

#: name -> (call(arm, q, qd), arms it applies to)
VECTOR_CALLS = {
    "fk": lambda arm, q, qd: arm.fk(q),
    "frames": lambda arm, q, qd: arm.frames(q),
    "frame_pose": lambda arm, q, qd: arm.frame_pose(arm.fixed_frames[0], q),
    "jacobian": lambda arm, q, qd: arm.jacobian(q),
    "jacobian_body": lambda arm, q, qd: arm.jacobian(q, frame="body"),
    "jacobian_dot": lambda arm, q, qd: arm.jacobian_dot(q, qd),
    "jacobian_dot_body": lambda arm, q, qd: arm.jacobian_dot(q, qd, frame="body"),
    "bias_acceleration": lambda arm, q, qd: arm.bias_acceleration(q, qd),
    "twist": lambda arm, q, qd: arm.twist(q, qd),
    "manipulability": lambda arm, q, qd: arm.manipulability(q),
    "singular_values": lambda arm, q, qd: arm.singular_values(q),
}


@SETTINGS
@given(data=st.data(), call=st.sampled_from(sorted(VECTOR_CALLS)), arm=st.sampled_from(ARMS))
def test_vector_arguments_any_layout_same_answer(data, call, arm):
    if call == "frame_pose":
        assume(arm.fixed_frames)
    fn = VECTOR_CALLS[call]
    q = data.draw(real_arrays(arm.dof), label="q")
    qd = data.draw(real_arrays(arm.dof), label="qd")
    lq, lqd = data.draw(layouts, label="q layout"), data.draw(layouts, label="qd layout")
    want = outcome(lambda: fn(arm, as64(q), as64(qd)))
    got = outcome(lambda: fn(arm, LAYOUTS[lq](q), LAYOUTS[lqd](qd)))
    assert_same(got, want)
    if want[0] == "err":
        # Finite inputs fail only when the result overflows (q̇ of 1e200 squared).
        assert want[1] is bimanual.NonFiniteError and "too large to compute with" in want[2], want


@SETTINGS
@given(data=st.data(), call=st.sampled_from(["fk_batch", "jacobian_batch", "jacobian_batch_body"]),
       arm=st.sampled_from(ARMS))
def test_batch_any_layout_same_answer(data, call, arm):
    fn = {
        "fk_batch": lambda Q: arm.fk_batch(Q),
        "jacobian_batch": lambda Q: arm.jacobian_batch(Q),
        "jacobian_batch_body": lambda Q: arm.jacobian_batch(Q, frame="body"),
    }[call]
    rows = data.draw(st.integers(0, 12), label="N")
    if data.draw(st.booleans(), label="broadcast one row"):
        row = data.draw(real_arrays(arm.dof), label="row")
        Q = np.broadcast_to(row, (rows, arm.dof))  # zero row stride, read-only
        ref = as64(np.tile(row, (rows, 1)))
    else:
        Q = data.draw(real_arrays((rows, arm.dof)), label="Q")
        Q = LAYOUTS[data.draw(layouts, label="layout")](Q)
        ref = as64(Q)
    want = outcome(lambda: fn(ref))
    assert_same(outcome(lambda: fn(Q)), want)
    assert want[0] == "ok", want
    # Each row is the single call's answer.
    single = arm.fk if call == "fk_batch" else (lambda q: arm.jacobian(q, frame="body" if "body" in call else "base"))
    for k in range(rows):
        np.testing.assert_array_equal(want[1][k], single(ref[k]))


@SETTINGS
@given(data=st.data(), arm=st.sampled_from(ARMS), result=st.booleans())
def test_ik_pose_and_q0_any_layout_same_answer(data, arm, result):
    target = data.draw(q_within_limits(arm, dtypes=(np.float64,)), label="target")
    pose = arm.fk(target)
    pose_dtype = data.draw(st.sampled_from([np.float64, np.float32, np.longdouble]), label="pose dtype")
    pose = pose.astype(pose_dtype)
    q0 = data.draw(q_within_limits(arm, dtypes=(np.float64, np.float32, np.int64, np.int8, np.uint8)), label="q0")
    lp, lq = data.draw(layouts, label="pose layout"), data.draw(layouts, label="q0 layout")
    solve = arm.ik_result if result else arm.ik
    kw = dict(tol=1e-9, restarts=data.draw(st.integers(0, 3), label="restarts"))
    want = outcome(lambda: solve(as64(pose), as64(q0), **kw))
    got = outcome(lambda: solve(LAYOUTS[lp](pose), LAYOUTS[lq](q0), **kw))
    assert_same(got, want)
    if want[0] == "err":
        assert want[1] in (bimanual.IkError, bimanual.LimitError), want


@st.composite
def rigid_transforms(draw):
    quat = draw(hnp.arrays(np.float64, 4, elements=st.floats(-1, 1)))
    assume(np.linalg.norm(quat) > 0.1)
    w, x, y, z = quat / np.linalg.norm(quat)
    R = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = draw(hnp.arrays(np.float64, 3, elements=st.floats(-2, 2)))
    return T


@SETTINGS
@given(data=st.data(), n=st.integers(1, 5))
def test_from_dh_any_layout_same_arm(data, n):
    rows = data.draw(real_arrays((n, 4), lo=-1, hi=1, wide=False), label="rows")
    base = data.draw(st.none() | rigid_transforms(), label="base")
    tool = data.draw(st.none() | rigid_transforms(), label="tool")
    limits = None
    if data.draw(st.booleans(), label="limits"):
        lo = data.draw(hnp.arrays(np.float64, n, elements=st.sampled_from([-np.inf, -3.0, -1.5, -0.5])))
        hi = data.draw(hnp.arrays(np.float64, n, elements=st.sampled_from([np.inf, 3.0, 1.5, 0.5])))
        limits = np.stack([lo, hi], axis=1)
    names = data.draw(st.none() | st.just([f"j{i}" for i in range(n)]), label="names")
    names_as = data.draw(st.sampled_from(["list", "tuple", "iter", "array"]), label="names container")
    L = {k: data.draw(layouts, label=f"{k} layout") for k in ("rows", "base", "tool", "limits")}
    lay = lambda k, a: None if a is None else LAYOUTS[L[k]](a)  # noqa: E731
    ref64 = lambda a: None if a is None else as64(a)  # noqa: E731
    containers = {"list": list, "tuple": tuple, "iter": iter, "array": np.array}
    want = outcome(lambda: bimanual.Arm.from_dh(as64(rows), base=ref64(base), tool=ref64(tool),
                                                limits=ref64(limits), joint_names=names))
    got = outcome(lambda: bimanual.Arm.from_dh(
        lay("rows", rows), base=lay("base", base), tool=lay("tool", tool), limits=lay("limits", limits),
        joint_names=None if names is None else containers[names_as](names)))
    assert_same(got, want)
    assert want[0] == "ok", want
    q = np.linspace(-0.4, 0.3, n)
    for fn in ("fk", "frames", "jacobian"):
        np.testing.assert_array_equal(getattr(got[1], fn)(q), getattr(want[1], fn)(q))


@SETTINGS
@given(data=st.data())
def test_sample_any_shape_layout_same_answer(data):
    shape = data.draw(hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=5), label="shape")
    t = data.draw(real_arrays(shape, lo=-1, hi=12), label="t_s")
    layout = data.draw(layouts, label="layout")
    # Nested lists or tuples cannot keep the axes after an empty one: [] is shape (0,).
    assume(not (layout in ("list", "tuple") and 0 in shape[:-1]))
    want = outcome(lambda: SAMPLER.sample(as64(t)))
    got = outcome(lambda: SAMPLER.sample(LAYOUTS[layout](t)))
    assert_same(got, want)
    assert want[0] == "ok", want
    out = want[1]
    assert out["pose"].shape == shape + (4, 4)
    assert out["velocity"].shape == shape + (6,) and out["acceleration"].shape == shape + (6,)
    assert all(np.isfinite(v).all() for v in out.values())


@SETTINGS
@given(t=st.one_of(st.floats(-1, 12), st.floats(allow_nan=False, allow_infinity=False), st.integers(-20, 20)),
       form=st.sampled_from(["python", "np.float64", "np.float32", "0-d", "0-d float32", "np.int64", "0-d int"]))
def test_sample_scalar_forms_same_answer(t, form):
    if form in ("np.int64", "0-d int"):
        t = int(max(min(t, 2**62), -(2**62)))  # whole numbers only
    if "float32" in form:
        with np.errstate(over="ignore"):
            t32 = np.float32(t)
        t = float(t32) if np.isfinite(t32) else 1.0
    value = {
        "python": lambda: t,
        "np.float64": lambda: np.float64(t),
        "np.float32": lambda: np.float32(t),
        "0-d": lambda: np.array(float(t)),
        "0-d float32": lambda: np.array(t, dtype=np.float32),
        "np.int64": lambda: np.int64(t),
        "0-d int": lambda: np.array(t, dtype=np.int64),
    }[form]()
    want = outcome(lambda: SAMPLER.sample(np.array(float(t))))
    assert_same(outcome(lambda: SAMPLER.sample(value)), want)
    assert want[0] == "ok" and want[1]["pose"].shape == (4, 4)


# ---------------------------------------------------------------------------------------------
# 3. Anything at all: only bimanual errors, the right class, checked in a fixed order

WEIRD_DTYPES = [np.bool_, np.complex128, np.complex64, "U3", "S3", "datetime64[s]", "timedelta64[ms]",
                object, [("a", "f8")]]


def _weird_array(dtype, shape):
    dtype = np.dtype(dtype)
    size = int(np.prod(shape))
    if dtype.kind == "O":
        return np.array([1.0] * size + [None], dtype=object)[:size].reshape(shape)
    return np.zeros(shape, dtype=dtype)


@st.composite
def anything(draw, good_shape):
    """Arrays of any dtype, shape and values (NaN, ±inf) and non-arrays; often the good shape."""
    shape = draw(st.one_of(st.just(good_shape), hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=8)))
    kind = draw(st.sampled_from(["real", "real", "real", "special", "weird", "masked", "object", "scalar"]))
    if kind in ("real", "special"):
        dtype = np.dtype(draw(st.sampled_from(REAL_DTYPES)))
        if kind == "special" and dtype.kind == "f":
            el = st.one_of(elements(dtype), st.sampled_from([np.nan, np.inf, -np.inf]))
        else:
            el = elements(dtype)
        a = draw(hnp.arrays(dtype, shape, elements=el))
        if kind == "special" and dtype.kind == "f" and a.size:
            flat = a.reshape(-1)
            flat[draw(st.integers(0, a.size - 1))] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
        return LAYOUTS[draw(layouts)](a)
    if kind == "weird":
        return _weird_array(draw(st.sampled_from(WEIRD_DTYPES)), shape)
    if kind == "masked":
        return np.ma.masked_array(np.zeros(shape), mask=np.zeros(shape, dtype=bool))
    if kind == "object":
        return draw(st.sampled_from([None, {}, {"q": 1}, set(), "text", b"bytes", object(), 1 + 2j, [1.0, "x"],
                                     [[1.0, 2.0], [3.0]], [None] * 7, np.datetime64("2024-01-01"), True,
                                     np.bool_(False), Ellipsis, slice(1), [2**64] * 7, [2**1024] * 7]))
    return draw(st.sampled_from([0.5, 3, np.float64(1.0), np.float32(2.0), np.int64(7), np.uint8(3)]))


def predict(x, name, shape=None, batch_inner=None, allow_inf=False):
    """What the conversion layer must do with `x`: None (accept) or (class, message fragment).

    Order: type, then shape, then values (first bad entry in C order)."""
    ATE = bimanual.ArgumentTypeError
    if isinstance(x, np.ma.MaskedArray):
        return ATE, f"{name}: masked arrays are not accepted"
    if x is None or isinstance(x, (str, bytes, bool, np.bool_)):
        return ATE, f"{name}: expected an array of real numbers"
    try:
        a = np.asarray(x)
    except Exception:
        return ATE, f"{name}: expected an array of real numbers"
    if a.dtype.kind == "b":
        return ATE, f"{name}: expected"
    if a.dtype.kind not in "fiu":
        return ATE, f"{name}: expected real numbers"
    if shape is not None and a.shape != tuple(shape):
        return bimanual.ShapeError, f"{name}: expected shape"
    if batch_inner is not None and (a.ndim != len(batch_inner) + 1 or a.shape[1:] != tuple(batch_inner)):
        return bimanual.ShapeError, f"{name}: expected shape (N, "
    with np.errstate(over="ignore"):
        f = a.astype(np.float64)
    bad = np.isnan(f) if allow_inf else ~np.isfinite(f)
    if bad.any():
        first = int(np.flatnonzero(bad.reshape(-1))[0])
        return bimanual.NonFiniteError, f"{name}[{_index_text(a.shape, first)}] is "
    return None


def check_predicted(fn, prediction, ok_errors=()):
    result = outcome(fn)
    if prediction is None:
        if result[0] == "err":
            assert issubclass(result[1], ok_errors), result
        return result
    cls, fragment = prediction
    assert result[0] == "err", f"expected {cls.__name__} ({fragment}), got a result"
    assert result[1] is cls, f"expected {cls.__name__} ({fragment}), got {result[1].__name__}: {result[2]}"
    assert fragment in result[2], (fragment, result[2])
    return result


@SETTINGS
@given(data=st.data(), call=st.sampled_from(sorted(VECTOR_CALLS)), which=st.sampled_from(["q", "qd"]),
       arm=st.sampled_from(ARMS))
def test_vector_arguments_anything(data, call, which, arm):
    if call == "frame_pose":
        assume(arm.fixed_frames)
    takes_qd = call in ("jacobian_dot", "jacobian_dot_body", "bias_acceleration", "twist")
    assume(which == "q" or takes_qd)
    x = data.draw(anything((arm.dof,)), label=which)
    good = np.linspace(-0.3, 0.4, arm.dof)
    q, qd = (x, good) if which == "q" else (good, x)
    result = check_predicted(lambda: VECTOR_CALLS[call](arm, q, qd), predict(x, which, shape=(arm.dof,)),
                             ok_errors=(bimanual.NonFiniteError,))
    if result[0] == "ok" and call not in ("manipulability",):
        assert isinstance(result[1], np.ndarray) and result[1].dtype == np.float64


@SETTINGS
@given(data=st.data(), call=st.sampled_from(["fk_batch", "jacobian_batch"]), arm=st.sampled_from(ARMS))
def test_batch_anything(data, call, arm):
    x = data.draw(anything((data.draw(st.integers(0, 4)), arm.dof)), label="Q")
    result = check_predicted(lambda: getattr(arm, call)(x), predict(x, "Q", batch_inner=(arm.dof,)))
    if result[0] == "ok":
        n = np.asarray(x).shape[0]
        assert result[1].shape == ((n, 4, 4) if call == "fk_batch" else (n, 6, arm.dof))


@SETTINGS
@given(data=st.data(), which=st.sampled_from(["pose", "q0"]), result=st.booleans())
def test_ik_anything(data, which, result):
    good_pose = LEFT.fk(np.full(7, 0.2))
    good_q0 = np.full(7, 0.25)
    x = data.draw(anything((4, 4) if which == "pose" else (7,)), label=which)
    pose, q0 = (x, good_q0) if which == "pose" else (good_pose, x)
    solve = LEFT.ik_result if result else LEFT.ik
    prediction = predict(x, which, shape=(4, 4) if which == "pose" else (7,))
    # A finite 4x4 that is not a rigid transform is an ArgumentError; q0 may be out of limits.
    check_predicted(lambda: solve(pose, q0, restarts=2), prediction,
                    ok_errors=(bimanual.ArgumentError, bimanual.IkError))


@SETTINGS
@given(data=st.data(), which=st.sampled_from(["rows", "base", "tool", "limits"]))
def test_from_dh_anything(data, which):
    n = 3
    good = {"rows": np.full((n, 4), 0.1), "base": None, "tool": None, "limits": None}
    shape = {"rows": (n, 4), "base": (4, 4), "tool": (4, 4), "limits": (n, 2)}[which]
    x = data.draw(anything(shape), label=which)
    args = dict(good, **{which: x})
    rows = args.pop("rows")
    if which == "rows":
        prediction = predict(x, "rows", batch_inner=(4,))
    elif which == "limits":
        if x is None:
            prediction = None
        else:
            prediction = predict(x, "limits", batch_inner=(2,), allow_inf=True)
            if prediction is None and np.asarray(x).shape[0] != n:
                prediction = (bimanual.ShapeError, "limits: expected shape (3, 2)")
    else:
        prediction = None if x is None else predict(x, which, shape=(4, 4))
    if which == "rows" and prediction is None and np.asarray(x).shape[0] == 0:
        prediction = (bimanual.ShapeError, "rows: expected shape (n, 4) with n >= 1")
    # Finite values may still make no arm (limits not an interval, base not rigid).
    check_predicted(lambda: bimanual.Arm.from_dh(rows, **args), prediction,
                    ok_errors=(bimanual.ModelError, bimanual.ArgumentError))


@SETTINGS
@given(data=st.data())
def test_sample_anything(data):
    x = data.draw(anything((3,)), label="t_s")
    result = check_predicted(lambda: SAMPLER.sample(x), predict(x, "t_s"))
    if result[0] == "ok":
        shape = np.asarray(x).shape
        assert result[1]["pose"].shape == shape + (4, 4)


# ---------------------------------------------------------------------------------------------
# IK settings: tol, rot_tol, max_iters, restarts, seed

SCALAR_ZOO = [
    None, True, False, np.bool_(True), 0, 1, 2, 3, 7, -1, 10_000, 10_001, 1_000, 1_001, 2**31, 2**63, 2**64,
    2**64 - 1, -(2**64), 2**1024, 10**400, 0.0, -0.0, 1e-12, 1e-9, 0.5, 1.0, 3.0, -1e-3, 5e-324, 1e300,
    float("nan"), float("inf"), -float("inf"), np.float64(1e-8), np.float32(1e-6), np.float16(0.01),
    np.int64(5), np.int8(-3), np.uint8(4), np.uint64(2**64 - 1), np.array(4), np.array(1e-7), np.array(True),
    np.array([3]), np.array(2.0, dtype=np.longdouble), 1 + 0j, np.complex128(1), "3", b"3", [1], (2,), {},
    object(), np.datetime64(1, "s"), np.timedelta64(3), np.float64("nan"),
]


def _kind_of(v):
    """"bool", "int" (whole number), "float" (real, not whole), or "other"."""
    if isinstance(v, (bool, np.bool_)) or (isinstance(v, np.ndarray) and v.dtype.kind == "b"):
        return "bool"
    if isinstance(v, np.ndarray):
        if v.ndim != 0:
            return "other"
        v = v[()]
    if isinstance(v, (int, np.integer)):
        return "int"
    if isinstance(v, (float, np.floating)):
        return "float"
    return "other"


def _real_value(v):
    v = v[()] if isinstance(v, np.ndarray) else v
    try:
        return float(v)
    except OverflowError:
        return None


def predict_setting(name, v):
    """The checks of ik's settings: None (fine), or (class, fragment)."""
    ATE, AE = bimanual.ArgumentTypeError, bimanual.ArgumentError
    if v is None:
        return None
    kind = _kind_of(v)
    if name in ("tol", "rot_tol"):
        if kind not in ("int", "float"):
            return ATE, f"{name}: expected a real number"
        x = _real_value(v)
        if x is None:
            return AE, f"{name}: "
        if not math.isfinite(x):
            return bimanual.NonFiniteError, f"{name} is "
        if x <= 0:
            return AE, f"{name}: must be positive"
        return None
    if kind != "int":
        return ATE, f"{name}: expected a whole number"
    i = int(v[()] if isinstance(v, np.ndarray) else v)
    lo, hi = {"max_iters": (1, 10_000), "restarts": (0, 1_000), "seed": (0, 2**64 - 1)}[name]
    if not lo <= i <= hi:
        return AE, f"{name}: expected a whole number from {lo} to "
    return None


@settings(SETTINGS, max_examples=100)
@given(data=st.data())
def test_ik_settings(data):
    names = ["tol", "rot_tol", "max_iters", "restarts", "seed"]
    chosen = data.draw(st.lists(st.sampled_from(names), min_size=1, max_size=3, unique=True), label="set")
    kw = {n: data.draw(st.sampled_from(SCALAR_ZOO), label=n) for n in chosen}
    # Keep unconvergeable settings cheap: at most a few thousand iterations.
    if predict_setting("max_iters", kw.get("max_iters")) is None and predict_setting("restarts", kw.get("restarts")) is None:
        iters = int(np.asarray(kw["max_iters"])) if kw.get("max_iters") is not None else 100
        restarts = int(np.asarray(kw["restarts"])) if kw.get("restarts") is not None else 20
        assume(iters * (restarts + 1) <= 20_000 or kw.get("tol") is None)
    prediction = None
    for n in names:  # checked in this order
        if n in kw and prediction is None:
            prediction = predict_setting(n, kw[n])
    if prediction is None:
        iters = int(np.asarray(kw["max_iters"])) if kw.get("max_iters") is not None else 100
        restarts = int(np.asarray(kw["restarts"])) if kw.get("restarts") is not None else 20
        if iters * (restarts + 1) > 1_000_000:
            prediction = (bimanual.ArgumentError, "exceeds 1000000 iterations per call")
    q_true = np.array([0.4, 0.3, -0.2, 1.2, 0.1, -0.5, 0.3])
    solve = data.draw(st.sampled_from([LEFT.ik, LEFT.ik_result]), label="call")
    check_predicted(lambda: solve(LEFT.fk(q_true), q_true + 0.05, **kw), prediction, ok_errors=(bimanual.IkError,))


# ---------------------------------------------------------------------------------------------
# bimanual.run's scalar arguments

RUN_KINDS = {
    "control_rate_hz": "positive",
    "record_rate_hz": "positive",
    "log_tf_rate_hz": "positive",
    "physics_rate_hz": "positive",
    "substeps": "count",
    "pgs_iterations": "count",
    "open_loop": "flag",
    "strict": "flag",
    "feedforward": "flag",
    "overwrite": "flag",
    "engine": "text",
    "feedback": "text",
    "level": "text",
    "record": "text",
}
RUN_ZOO = [None, True, False, np.bool_(False), 0, 1, 20, 40, 100, 1000, -1, 2**64, 2**1024, 0.0, 20.0, 1000.0,
           1e-300, 5e-324, 1e300, float("nan"), float("inf"), np.float32(100), np.int64(40), np.array(20.0),
           "full", "summary", "decimated", "kinematic", "velocity", "commanded", "yes", "", b"full", 1 + 0j,
           {}, [], object()]


def _run(**kw):
    # The 0.05 s scenario moves too fast for the default health limits: strict=False by default.
    return bimanual.run(SHORT, **{"robot": ROBOT, "progress": False, "strict": False, **kw})


@settings(SETTINGS, max_examples=80)
@given(name=st.sampled_from(sorted(RUN_KINDS)), value=st.sampled_from(RUN_ZOO))
def test_run_scalar_arguments(name, value):
    kind = RUN_KINDS[name]
    # Keep runs short: rates giving many control periods are checked in a child process below.
    if name == "control_rate_hz" and _kind_of(value) in ("int", "float"):
        assume(_real_value(value) is None or not (2000 < _real_value(value) < 1e12))
    if name == "engine":
        assume(value != "rapier")
    result = outcome(lambda: _run(**{name: value}))
    vk = _kind_of(value)
    wrong_type = {
        "positive": vk not in ("int", "float"),
        "count": vk != "int",
        "flag": vk != "bool",
        "text": not isinstance(value, str),
    }[kind]
    if name == "level" and value is None:
        wrong_type = False  # None means the scenario's level
    if value is None and name in ("engine", "record", "strict", "open_loop", "overwrite") :
        wrong_type = False  # None means the default
    if name in ("log_tf_rate_hz", "overwrite"):
        wrong_type = False  # only read with a log
    if wrong_type and value is not None:
        assert result[0] == "err" and result[1] is bimanual.ArgumentTypeError, result
        assert name in result[2], result
    if result[0] == "ok":
        assert isinstance(result[1], bimanual.RunResult)


# ---------------------------------------------------------------------------------------------
# Explicit cases

Q7 = np.full(7, 0.2)
POSE = LEFT.fk(Q7)


def _nan_at(shape, index, value=np.nan):
    a = np.full(shape, 0.2)
    a[index] = value
    return a


def _pose_with(index, value):
    p = POSE.copy()
    p[index] = value
    return p


NONFINITE_CASES = []
for _i in range(7):
    for _v, _t in ((np.nan, "nan"), (np.inf, "inf"), (-np.inf, "-inf")):
        NONFINITE_CASES += [
            (f"fk q[{_i}]={_t}", lambda i=_i, v=_v: LEFT.fk(_nan_at(7, i, v)), f"q[{_i}] is "),
            (f"jacobian_dot qd[{_i}]={_t}", lambda i=_i, v=_v: LEFT.jacobian_dot(Q7, _nan_at(7, i, v)), f"qd[{_i}] is "),
            (f"ik q0[{_i}]={_t}", lambda i=_i, v=_v: LEFT.ik(POSE, _nan_at(7, i, v)), f"q0[{_i}] is "),
        ]
for _i, _j in itertools.product(range(4), range(4)):
    NONFINITE_CASES.append((f"ik pose[{_i},{_j}]", lambda i=_i, j=_j: LEFT.ik(_pose_with((i, j), np.nan), Q7),
                            f"pose[{_i}, {_j}] is NaN"))
    NONFINITE_CASES.append((f"from_dh base[{_i},{_j}]",
                            lambda i=_i, j=_j: bimanual.Arm.from_dh([[0.1, 0, 0, 0]], base=_pose_with((i, j), np.inf)),
                            f"base[{_i}, {_j}] is inf"))
NONFINITE_CASES += [
    ("frames", lambda: LEFT.frames(_nan_at(7, 6)), "q[6] is NaN"),
    ("frame_pose", lambda: LEFT.frame_pose("left_ft_sensor", _nan_at(7, 2)), "q[2] is NaN"),
    ("jacobian", lambda: LEFT.jacobian(_nan_at(7, 5, -np.inf)), "q[5] is -inf"),
    ("bias_acceleration", lambda: LEFT.bias_acceleration(Q7, _nan_at(7, 1)), "qd[1] is NaN"),
    ("twist", lambda: LEFT.twist(_nan_at(7, 0), Q7), "q[0] is NaN"),
    ("manipulability", lambda: LEFT.manipulability(_nan_at(7, 4)), "q[4] is NaN"),
    ("singular_values", lambda: LEFT.singular_values(_nan_at(7, 3, np.inf)), "q[3] is inf"),
    ("ik_result", lambda: LEFT.ik_result(POSE, _nan_at(7, 3)), "q0[3] is NaN"),
    ("fk_batch", lambda: LEFT.fk_batch(_nan_at((5, 7), (3, 6))), "Q[3, 6] is NaN"),
    ("fk_batch fortran", lambda: LEFT.fk_batch(np.asfortranarray(_nan_at((5, 7), (4, 0)))), "Q[4, 0] is NaN"),
    ("fk_batch reversed", lambda: LEFT.fk_batch(_nan_at((5, 7), (0, 1))[::-1]), "Q[4, 1] is NaN"),
    ("jacobian_batch", lambda: LEFT.jacobian_batch(_nan_at((2, 7), (1, 2), np.inf)), "Q[1, 2] is inf"),
    ("from_dh rows", lambda: bimanual.Arm.from_dh(_nan_at((3, 4), (2, 3))), "rows[2, 3] is NaN"),
    ("from_dh tool", lambda: bimanual.Arm.from_dh([[0.1, 0, 0, 0]], tool=_pose_with((0, 3), np.nan)), "tool[0, 3] is NaN"),
    ("from_dh limits NaN", lambda: bimanual.Arm.from_dh([[0.1, 0, 0, 0]] * 2, limits=[[0, 1], [np.nan, 1]]),
     "limits[1, 0] is NaN"),
    ("sample scalar", lambda: SAMPLER.sample(np.nan), "t_s is NaN"),
    ("sample 1-D", lambda: SAMPLER.sample([0.0, 1.0, np.inf]), "t_s[2] is inf"),
    ("sample 3-D", lambda: SAMPLER.sample(_nan_at((2, 3, 4), (1, 2, 3))), "t_s[1, 2, 3] is NaN"),
    ("sample transposed", lambda: SAMPLER.sample(_nan_at((2, 3), (1, 0)).T), "t_s[0, 1] is NaN"),
    ("ik tol", lambda: LEFT.ik(POSE, Q7, tol=np.nan), "tol is NaN"),
    ("ik rot_tol", lambda: LEFT.ik(POSE, Q7, rot_tol=np.inf), "rot_tol is inf"),
    ("run control_rate_hz", lambda: _run(control_rate_hz=np.nan), "control_rate_hz is NaN"),
    ("run record_rate_hz", lambda: _run(record="decimated", record_rate_hz=np.inf), "record_rate_hz is inf"),
]


@pytest.mark.parametrize("call, fragment", [c[1:] for c in NONFINITE_CASES], ids=[c[0] for c in NONFINITE_CASES])
def test_non_finite_names_the_entry(call, fragment):
    expect_error(call, bimanual.NonFiniteError, fragment)


def test_limits_allow_infinity():
    arm = bimanual.Arm.from_dh([[0.1, 0, 0, 0]] * 2, limits=[[-np.inf, np.inf], [-1, np.inf]])
    np.testing.assert_array_equal(arm.limits, [[-np.inf, np.inf], [-1, np.inf]])


SHAPE_CASES = [
    ("fk short", lambda: LEFT.fk(np.zeros(6)), "q: expected shape (7,)"),
    ("fk long", lambda: LEFT.fk(np.zeros(8)), "q: expected shape (7,)"),
    ("fk 0-d", lambda: LEFT.fk(0.0), "got ()"),
    ("fk empty", lambda: LEFT.fk([]), "got (0,)"),
    ("fk 2-D", lambda: LEFT.fk(np.zeros((1, 7))), "got (1, 7)"),
    ("frames", lambda: LEFT.frames(np.zeros(3)), "q: expected shape (7,)"),
    ("frame_pose", lambda: LEFT.frame_pose("left_ft_sensor", np.zeros(70)), "q: expected shape (7,)"),
    ("jacobian", lambda: LEFT.jacobian(np.zeros((7, 7))), "q: expected shape (7,)"),
    ("jacobian_dot", lambda: LEFT.jacobian_dot(Q7, np.zeros(6)), "qd: expected shape (7,)"),
    ("bias_acceleration", lambda: LEFT.bias_acceleration(Q7, [[0.0] * 7]), "qd: expected shape (7,)"),
    ("twist", lambda: LEFT.twist(np.zeros(5), Q7), "q: expected shape (7,)"),
    ("manipulability", lambda: DH3.manipulability(Q7), "q: expected shape (3,)"),
    ("singular_values", lambda: LEFT.singular_values(np.zeros(0)), "q: expected shape (7,)"),
    ("ik pose 3x3", lambda: LEFT.ik(np.eye(3), Q7), "pose: expected shape (4, 4)"),
    ("ik pose flat", lambda: LEFT.ik(np.eye(4).ravel(), Q7), "pose: expected shape (4, 4)"),
    ("ik pose stack", lambda: LEFT.ik(np.eye(4)[None], Q7), "pose: expected shape (4, 4)"),
    ("ik q0", lambda: LEFT.ik_result(POSE, np.zeros(6)), "q0: expected shape (7,)"),
    ("fk_batch 1-D", lambda: LEFT.fk_batch(Q7), "Q: expected shape (N, 7), got (7,)"),
    ("fk_batch 0-d", lambda: LEFT.fk_batch(1.0), "Q: expected shape (N, 7), got ()"),
    ("fk_batch 3-D", lambda: LEFT.fk_batch(np.zeros((2, 7, 1))), "Q: expected shape (N, 7), got (2, 7, 1)"),
    ("fk_batch transposed", lambda: LEFT.fk_batch(np.zeros((7, 3))), "got (7, 3)"),
    ("jacobian_batch", lambda: LEFT.jacobian_batch(np.zeros((0, 6))), "Q: expected shape (N, 7), got (0, 6)"),
    ("from_dh rows 3 columns", lambda: bimanual.Arm.from_dh([[0, 0, 0]]), "rows: expected shape (N, 4)"),
    ("from_dh rows empty", lambda: bimanual.Arm.from_dh(np.zeros((0, 4))), "with n >= 1"),
    ("from_dh rows 1-D", lambda: bimanual.Arm.from_dh([0.1, 0, 0, 0]), "rows: expected shape (N, 4)"),
    ("from_dh base", lambda: bimanual.Arm.from_dh([[0.1, 0, 0, 0]], base=np.eye(3)), "base: expected shape (4, 4)"),
    ("from_dh tool", lambda: bimanual.Arm.from_dh([[0.1, 0, 0, 0]], tool=np.eye(4)[:3]), "tool: expected shape (4, 4)"),
    ("from_dh limits rows", lambda: bimanual.Arm.from_dh([[0.1, 0, 0, 0]], limits=[[0, 1], [0, 1]]),
     "limits: expected shape (1, 2)"),
    ("from_dh limits columns", lambda: bimanual.Arm.from_dh([[0.1, 0, 0, 0]], limits=[[0, 1, 2]]),
     "limits: expected shape (N, 2)"),
    ("from_dh joint_names", lambda: bimanual.Arm.from_dh([[0.1, 0, 0, 0]], joint_names=["a", "b"]),
     "joint_names: expected 1 names, got 2"),
]


@pytest.mark.parametrize("call, fragment", [c[1:] for c in SHAPE_CASES], ids=[c[0] for c in SHAPE_CASES])
def test_wrong_shapes(call, fragment):
    expect_error(call, bimanual.ShapeError, fragment)


NOT_NUMBERS = {
    "bool list": [True] * 7,
    "bool array": np.ones(7, dtype=bool),
    "complex": np.zeros(7, dtype=complex),
    "complex list": [1j] * 7,
    "str": "0000000",
    "str array": np.array(["0"] * 7),
    "bytes": b"\0" * 7,
    "bytes array": np.array([b"0"] * 7),
    "datetime64": np.zeros(7, dtype="datetime64[s]"),
    "timedelta64": np.zeros(7, dtype="timedelta64[s]"),
    "object array": np.array([0.0] * 7, dtype=object),
    "masked": np.ma.masked_array(np.zeros(7)),
    "masked with mask": np.ma.masked_array(np.zeros(7), mask=[True] + [False] * 6),
    "None": None,
    "dict": {"q": np.zeros(7)},
    "set": {0.0},
    "object": object(),
    "ragged": [[0.0], [0.0, 1.0]],
    "mixed": [0.0] * 6 + ["x"],
    "structured": np.zeros(7, dtype=[("a", "f8")]),
    "generator": (0.0 for _ in range(7)),
}

#: Each entry point with one argument replaced by `x`.
TYPE_TARGETS = {
    "fk": lambda x: LEFT.fk(x),
    "frames": lambda x: LEFT.frames(x),
    "frame_pose": lambda x: LEFT.frame_pose("left_ft_sensor", x),
    "jacobian": lambda x: LEFT.jacobian(x),
    "jacobian_dot q": lambda x: LEFT.jacobian_dot(x, Q7),
    "jacobian_dot qd": lambda x: LEFT.jacobian_dot(Q7, x),
    "bias_acceleration": lambda x: LEFT.bias_acceleration(Q7, x),
    "twist": lambda x: LEFT.twist(x, Q7),
    "manipulability": lambda x: LEFT.manipulability(x),
    "singular_values": lambda x: LEFT.singular_values(x),
    "ik pose": lambda x: LEFT.ik(x, Q7),
    "ik q0": lambda x: LEFT.ik(POSE, x),
    "ik_result q0": lambda x: LEFT.ik_result(POSE, x),
    "fk_batch": lambda x: LEFT.fk_batch(x),
    "jacobian_batch": lambda x: LEFT.jacobian_batch(x),
    "from_dh rows": lambda x: bimanual.Arm.from_dh(x),
    "from_dh base": lambda x: bimanual.Arm.from_dh([[0.1, 0, 0, 0]], base=x),
    "from_dh limits": lambda x: bimanual.Arm.from_dh([[0.1, 0, 0, 0]], limits=x),
    "sample": lambda x: SAMPLER.sample(x),
}


@pytest.mark.parametrize("target", sorted(TYPE_TARGETS))
@pytest.mark.parametrize("what", sorted(NOT_NUMBERS))
def test_not_numbers_are_type_errors(target, what):
    x = NOT_NUMBERS[what]
    if what == "generator":
        x = (0.0 for _ in range(7))
    if what == "None" and target.startswith("from_dh ") and target != "from_dh rows":
        return  # None means the default there
    expect_error(lambda: TYPE_TARGETS[target](x), bimanual.ArgumentTypeError)


@pytest.mark.parametrize("x", [bytearray(7), memoryview(b"\0" * 7)], ids=["bytearray", "memoryview-of-bytes"])
def test_bytes_like_are_type_errors(x):
    expect_error(lambda: LEFT.fk(x), bimanual.ArgumentTypeError)


@pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")
def test_numbers_that_are_accepted():
    """NumPy integer/float scalars and 0-d arrays are numbers; the buffer of a float64 array too."""
    want = LEFT.fk(Q7)
    np.testing.assert_array_equal(LEFT.fk([np.float32(0.2).item()] * 7), LEFT.fk(np.full(7, np.float32(0.2))))
    np.testing.assert_array_equal(LEFT.fk([np.float64(0.2)] * 7), want)
    np.testing.assert_array_equal(LEFT.fk(memoryview(Q7)), want)
    np.testing.assert_array_equal(LEFT.fk(np.array(Q7, dtype=">f8")), want)
    np.testing.assert_array_equal(LEFT.fk(np.matrix(Q7).A1), want)
    np.testing.assert_array_equal(LEFT.fk(np.array([2**63] * 7, dtype=np.uint64)),
                                  LEFT.fk(np.full(7, float(2**63))))


def _ik(**kw):
    return lambda: LEFT.ik(POSE, Q7 + 0.01, **kw)


IK_SETTING_CASES = [
    ("max_iters=-1", _ik(max_iters=-1), bimanual.ArgumentError, "max_iters: expected a whole number from 1 to 10000"),
    ("max_iters=0", _ik(max_iters=0), bimanual.ArgumentError, "max_iters"),
    ("max_iters=10001", _ik(max_iters=10_001), bimanual.ArgumentError, "max_iters"),
    ("max_iters=2**64", _ik(max_iters=2**64), bimanual.ArgumentError, "max_iters"),
    ("max_iters=10**100", _ik(max_iters=10**100), bimanual.ArgumentError, "max_iters"),
    ("max_iters=-2**200", _ik(max_iters=-(2**200)), bimanual.ArgumentError, "max_iters"),
    ("max_iters=5.0", _ik(max_iters=5.0), bimanual.ArgumentTypeError, "max_iters: expected a whole number"),
    ("max_iters=np.float64", _ik(max_iters=np.float64(5)), bimanual.ArgumentTypeError, "max_iters"),
    ("max_iters=True", _ik(max_iters=True), bimanual.ArgumentTypeError, "max_iters"),
    ("max_iters='5'", _ik(max_iters="5"), bimanual.ArgumentTypeError, "max_iters"),
    ("max_iters=[5]", _ik(max_iters=[5]), bimanual.ArgumentTypeError, "max_iters"),
    ("restarts=-1", _ik(restarts=-1), bimanual.ArgumentError, "restarts: expected a whole number from 0 to 1000"),
    ("restarts=1001", _ik(restarts=1001), bimanual.ArgumentError, "restarts"),
    ("restarts=2**64", _ik(restarts=2**64), bimanual.ArgumentError, "restarts"),
    ("restarts=1.5", _ik(restarts=1.5), bimanual.ArgumentTypeError, "restarts"),
    ("restarts=nan", _ik(restarts=float("nan")), bimanual.ArgumentTypeError, "restarts"),
    ("product", _ik(max_iters=10_000, restarts=1000), bimanual.ArgumentError, "exceeds 1000000 iterations"),
    ("seed=-1", _ik(seed=-1), bimanual.ArgumentError, "seed: expected a whole number from 0 to 2**64 - 1"),
    ("seed=2**64", _ik(seed=2**64), bimanual.ArgumentError, "seed"),
    ("seed=np.int64(-5)", _ik(seed=np.int64(-5)), bimanual.ArgumentError, "seed"),
    ("seed=1.0", _ik(seed=1.0), bimanual.ArgumentTypeError, "seed"),
    ("seed='1'", _ik(seed="1"), bimanual.ArgumentTypeError, "seed"),
    ("seed=False", _ik(seed=False), bimanual.ArgumentTypeError, "seed"),
    ("tol=0", _ik(tol=0), bimanual.ArgumentError, "tol: must be positive"),
    ("tol=-1e-3", _ik(tol=-1e-3), bimanual.ArgumentError, "tol: must be positive"),
    ("tol=2**1024", _ik(tol=2**1024), bimanual.ArgumentError, "tol"),
    ("tol='1e-6'", _ik(tol="1e-6"), bimanual.ArgumentTypeError, "tol: expected a real number"),
    ("tol=1j", _ik(tol=1j), bimanual.ArgumentTypeError, "tol"),
    ("tol=True", _ik(tol=True), bimanual.ArgumentTypeError, "tol"),
    ("tol=[1e-6]", _ik(tol=[1e-6]), bimanual.ArgumentTypeError, "tol"),
    ("rot_tol=-1", _ik(rot_tol=-1), bimanual.ArgumentError, "rot_tol: must be positive"),
    ("rot_tol=np.complex128", _ik(rot_tol=np.complex128(1)), bimanual.ArgumentTypeError, "rot_tol"),
]


@pytest.mark.parametrize("call, cls, fragment", [c[1:] for c in IK_SETTING_CASES], ids=[c[0] for c in IK_SETTING_CASES])
def test_ik_setting_errors(call, cls, fragment):
    expect_error(call, cls, fragment)


def test_ik_settings_accept_numpy_scalars():
    want = LEFT.ik_result(POSE, Q7 + 0.01, max_iters=50, restarts=2, seed=7, tol=1e-9)
    for kw in (dict(max_iters=np.int64(50), restarts=np.uint8(2), seed=np.uint64(7), tol=np.float64(1e-9)),
               dict(max_iters=np.array(50), restarts=np.array(2), seed=np.array(7), tol=np.array(1e-9))):
        assert_same(outcome(lambda: LEFT.ik_result(POSE, Q7 + 0.01, **kw)), ("ok", want))
    LEFT.ik(POSE, Q7 + 0.01, seed=2**64 - 1)
    LEFT.ik(POSE, Q7 + 0.01, seed=np.uint64(2**64 - 1))


OTHER_CASES = [
    ("Robot.arm(None)", lambda: ROBOT.arm(None), bimanual.ArgumentTypeError, "name: expected str, got NoneType"),
    ("Robot.arm(3)", lambda: ROBOT.arm(3), bimanual.ArgumentTypeError, "name: expected str, got int"),
    ("Robot.arm(b'left')", lambda: ROBOT.arm(b"left"), bimanual.ArgumentTypeError, "got bytes"),
    ("Robot[None]", lambda: ROBOT[None], bimanual.ArgumentTypeError, "name"),
    ("Robot.arm('')", lambda: ROBOT.arm(""), bimanual.ArgumentError, 'no arm ""'),
    ("Scenario.load(42)", lambda: bimanual.Scenario.load(42), bimanual.ArgumentTypeError, "name_or_path"),
    ("Scenario.load(None)", lambda: bimanual.Scenario.load(None), bimanual.ArgumentTypeError, "name_or_path"),
    ("Scenario.load('')", lambda: bimanual.Scenario.load(""), bimanual.ScenarioError, ""),
    ("Scenario.load('nope')", lambda: bimanual.Scenario.load("nope"), bimanual.ScenarioError, "no built-in scenario"),
    ("Scenario.load(NUL)", lambda: bimanual.Scenario.load("a\0b.toml"), bimanual.BimanualError, ""),
    ("Scenario.load(dir)", lambda: bimanual.Scenario.load("/"), bimanual.ScenarioError, "cannot read"),
    ("Scenario.from_string(b'')", lambda: bimanual.Scenario.from_string(b"name='x'"), bimanual.ArgumentTypeError, "text"),
    ("Scenario.from_string(None)", lambda: bimanual.Scenario.from_string(None), bimanual.ArgumentTypeError, "text"),
    ("Scenario.from_string garbage", lambda: bimanual.Scenario.from_string("[[[["), bimanual.ScenarioError, ""),
    ("from_urdf_string(bytes)", lambda: bimanual.Robot.from_urdf_string(b"<robot name='r'/>", arms={"a": ("x", "y")}),
     bimanual.ArgumentTypeError, "text: expected str, got bytes"),
    ("from_urdf_string(None)", lambda: bimanual.Robot.from_urdf_string(None, arms={"a": ("x", "y")}),
     bimanual.ArgumentTypeError, "text"),
    ("from_urdf_string arms=None", lambda: bimanual.Robot.from_urdf_string("<robot name='r'/>", arms=None),
     bimanual.ArgumentTypeError, "arms"),
    ("from_urdf_string arms key", lambda: bimanual.Robot.from_urdf_string("<robot name='r'/>", arms={1: ("a", "b")}),
     bimanual.ArgumentTypeError, "arms"),
    ("from_urdf(42)", lambda: bimanual.Robot.from_urdf(42, arms={"a": ("x", "y")}), bimanual.ArgumentTypeError, "path"),
    ("frame_pose(None)", lambda: LEFT.frame_pose(None, Q7), bimanual.ArgumentTypeError, "name"),
    ("jacobian frame=1", lambda: LEFT.jacobian(Q7, frame=1), bimanual.ArgumentTypeError, "frame"),
    ("jacobian frame='world'", lambda: LEFT.jacobian(Q7, frame="world"), bimanual.ArgumentError, "frame"),
    ("jacobian_batch frame=b''", lambda: LEFT.jacobian_batch(np.zeros((1, 7)), frame=b"base"),
     bimanual.ArgumentTypeError, "frame"),
    ("from_dh convention=1", lambda: bimanual.Arm.from_dh([[0.1, 0, 0, 0]], convention=1), bimanual.ArgumentTypeError,
     "convention"),
    ("from_dh convention='x'", lambda: bimanual.Arm.from_dh([[0.1, 0, 0, 0]], convention="x"), bimanual.ArgumentError,
     "convention"),
    ("from_dh joint_names str", lambda: bimanual.Arm.from_dh([[0.1, 0, 0, 0]], joint_names="a"),
     bimanual.ArgumentTypeError, "joint_names: expected a list of str, got a single str"),
    ("from_dh joint_names int", lambda: bimanual.Arm.from_dh([[0.1, 0, 0, 0]], joint_names=3),
     bimanual.ArgumentTypeError, "joint_names"),
    ("from_dh joint_names [1]", lambda: bimanual.Arm.from_dh([[0.1, 0, 0, 0]], joint_names=[1]),
     bimanual.ArgumentTypeError, "joint_names[0]"),
    ("from_dh joint_names bytes", lambda: bimanual.Arm.from_dh([[0.1, 0, 0, 0]], joint_names=b"a"),
     bimanual.ArgumentTypeError, "joint_names"),
    ("from_dh limits reversed", lambda: bimanual.Arm.from_dh([[0.1, 0, 0, 0]], limits=[[1, -1]]), bimanual.ModelError,
     "not an interval"),
    ("from_dh base not rigid", lambda: bimanual.Arm.from_dh([[0.1, 0, 0, 0]], base=np.diag([2.0, 1, 1, 1])),
     bimanual.ArgumentError, "base: not a rigid transform"),
    ("ik pose not rigid", lambda: LEFT.ik(np.ones((4, 4)), Q7), bimanual.ArgumentError, "pose: not a rigid transform"),
    ("ik pose bottom row", lambda: LEFT.ik(_pose_with((3, 0), 1.0), Q7), bimanual.ArgumentError, "pose"),
    ("ik q0 outside limits", lambda: LEFT.ik(POSE, np.full(7, 3.0)), bimanual.LimitError, "q0"),
    ("twist overflow", lambda: LEFT.twist(Q7, np.full(7, 1e308)), bimanual.BimanualError, ""),
    ("bias overflow", lambda: LEFT.bias_acceleration(Q7, np.full(7, 1e200)), bimanual.NonFiniteError,
     "too large to compute with"),
    ("jacobian_dot overflow", lambda: LEFT.jacobian_dot(Q7, np.full(7, 1e308)), bimanual.NonFiniteError,
     "too large to compute with"),
]


@pytest.mark.parametrize("call, cls, fragment", [c[1:] for c in OTHER_CASES], ids=[c[0] for c in OTHER_CASES])
def test_other_argument_errors(call, cls, fragment):
    expect_error(call, cls, fragment)


RUN_CASES = [
    ("engine=None is the default", dict(engine=None), None, ""),
    ("engine=1", dict(engine=1), bimanual.ArgumentTypeError, "engine"),
    ("engine='warp'", dict(engine="warp"), bimanual.ArgumentError, "engine"),
    ("open_loop='yes'", dict(open_loop="yes"), bimanual.ArgumentTypeError, "open_loop: expected True or False"),
    ("open_loop=1", dict(open_loop=1), bimanual.ArgumentTypeError, "open_loop"),
    ("open_loop=np.bool_", dict(open_loop=np.bool_(True)), None, ""),
    ("strict=0", dict(strict=0), bimanual.ArgumentTypeError, "strict"),
    ("log=123", dict(log=123), bimanual.ArgumentTypeError, "log: expected a path"),
    ("log=b''", dict(log=3.5), bimanual.ArgumentTypeError, "log"),
    ("substeps=2**64", dict(substeps=2**64), bimanual.ArgumentError, "substeps"),
    ("substeps=0", dict(substeps=0), bimanual.ArgumentError, "substeps"),
    ("substeps=1.0", dict(substeps=1.0), bimanual.ArgumentTypeError, "substeps"),
    ("pgs_iterations=-1", dict(pgs_iterations=-1), bimanual.ArgumentError, "pgs_iterations"),
    ("pgs_iterations=2**64", dict(pgs_iterations=2**64), bimanual.ArgumentError, "pgs_iterations"),
    ("control_rate_hz=True", dict(control_rate_hz=True), bimanual.ArgumentTypeError, "control_rate_hz"),
    ("control_rate_hz=0", dict(control_rate_hz=0), bimanual.ArgumentError, "control_rate_hz"),
    ("control_rate_hz=-1000", dict(control_rate_hz=-1000), bimanual.ArgumentError, "control_rate_hz"),
    ("control_rate_hz='1000'", dict(control_rate_hz="1000"), bimanual.ArgumentTypeError, "control_rate_hz"),
    ("control_rate_hz=2**1024", dict(control_rate_hz=2**1024), bimanual.ArgumentError, "control_rate_hz"),
    ("control_rate_hz=1e300", dict(control_rate_hz=1e300), bimanual.ArgumentError, "control_rate_hz"),
    ("control_rate_hz=5e-324", dict(control_rate_hz=5e-324), bimanual.ArgumentError, "control_rate_hz"),
    ("control_rate_hz=7 (no whole periods)", dict(control_rate_hz=7), bimanual.ArgumentError, "control_rate_hz"),
    ("control_rate_hz=np.float32(100)", dict(control_rate_hz=np.float32(100)), None, ""),
    ("control_rate_hz=20 with RMRC's K_p = 50 /s (K_p Δt = 2.5)", dict(control_rate_hz=20, level="velocity"),
     bimanual.ArgumentError, "velocity_kp_per_s = 50 /s at the control rate 20 Hz (Δt = 0.05 s) breaks K_p Δt ≤ 2"),
    ("control_rate_hz=20 with RMAC's K_d = 40 /s: at the bound", dict(control_rate_hz=20, level="acceleration"),
     None, ""),
    ("control_rate_hz=20 with RMPC: no gains", dict(control_rate_hz=20, level="position"), None, ""),
    ("control_rate_hz=20 open loop: no gains", dict(control_rate_hz=20, level="velocity", open_loop=True), None, ""),
    ("physics_rate_hz=-1", dict(physics_rate_hz=-1.0), bimanual.ArgumentError, "physics_rate_hz"),
    ("health={'x': 1}", dict(health={"x": 1}), bimanual.ArgumentError, "health"),
    ("health=[]", dict(health=[]), bimanual.ArgumentTypeError, "health"),
    ("health={1: 1}", dict(health={1: 1.0}), bimanual.ArgumentTypeError, "health"),
    ("health bool", dict(health={"max_tracking_error_m": True}), bimanual.ArgumentTypeError, "health"),
    ("health str", dict(health={"max_tracking_error_m": "1"}), bimanual.ArgumentTypeError, "health"),
    ("health nan", dict(health={"max_tracking_error_m": float("nan")}), bimanual.ArgumentError, "health"),
    ("health 0", dict(health={"max_residual_m": 0.0}), bimanual.ArgumentError, "health"),
    ("health inf turns a check off", dict(health={"max_residual_m": float("inf")}), None, ""),
    ("record='weird'", dict(record="weird"), bimanual.ArgumentError, "record"),
    ("record=1", dict(record=1), bimanual.ArgumentTypeError, "record"),
    ("record decimated without rate", dict(record="decimated"), bimanual.ArgumentError, "record_rate_hz"),
    ("record_rate_hz without decimated", dict(record_rate_hz=10.0), bimanual.ArgumentError, "record_rate_hz"),
    ("record_rate_hz=0", dict(record="decimated", record_rate_hz=0), bimanual.ArgumentError, "record_rate_hz"),
    ("record_rate_hz=5e-324", dict(record="decimated", record_rate_hz=5e-324), None, ""),
    ("record_rate_hz=1e300", dict(record="decimated", record_rate_hz=1e300), bimanual.ArgumentError,
     "record_rate_hz must be positive and at most the control rate"),
    ("level=3", dict(level=3), bimanual.ArgumentTypeError, "level"),
    ("level='fast'", dict(level="fast"), bimanual.ArgumentError, "level"),
    ("feedback='both'", dict(feedback="both"), bimanual.ArgumentError, "feedback"),
    ("progress='yes'", dict(progress="yes"), bimanual.ArgumentTypeError, "progress"),
    ("robot=3", dict(robot=3), bimanual.ArgumentTypeError, "robot"),
]


@pytest.mark.parametrize("kw, cls, fragment", [c[1:] for c in RUN_CASES], ids=[c[0] for c in RUN_CASES])
def test_run_argument_errors(kw, cls, fragment):
    kw = dict(kw)
    call = lambda: _run(**kw)  # noqa: E731
    if cls is None:
        result = outcome(call)
        assert result[0] == "ok", result
        assert isinstance(result[1], bimanual.RunResult) and len(result[1]) > 0
    else:
        expect_error(call, cls, fragment)


@pytest.mark.parametrize("scenario", [42, None, b"paper-rmrc", 1.5, ["paper-rmrc"]])
def test_run_scenario_argument(scenario):
    expect_error(lambda: bimanual.run(scenario, progress=False), bimanual.ArgumentTypeError, "scenario")


# ---------------------------------------------------------------------------------------------
# 1. Never a crash: risky cases in a child process with a memory cap

CHILD = r"""
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, ({memory}, {memory}))
resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
import numpy as np
import bimanual
from numpy.lib.stride_tricks import as_strided
robot = bimanual.Robot.humanoid()
left = robot.arm("left")
scenario = bimanual.Scenario.load("paper-rmrc")
short = bimanual.Scenario.from_string(scenario.text.replace("duration_s = 10.0", "duration_s = 0.05"))
{setup}
try:
    value = ({call})
except bimanual.BimanualError as e:
    print("BIMANUAL", type(e).__name__, str(e)[:500].replace("\n", " "))
except BaseException as e:
    print("OTHER", type(e).__module__ + "." + type(e).__name__, str(e)[:500].replace("\n", " "))
else:
    print("OK", value if isinstance(value, str) else type(value).__name__)
sys.stdout.flush()
"""


def run_child(call, setup="", memory=CHILD_MEMORY, timeout=CHILD_TIMEOUT_S):
    code = CHILD.format(memory=memory, setup=textwrap.dedent(setup), call=call)
    try:
        p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"hang: {call} did not finish within {timeout} s")
    assert p.returncode == 0, f"crash: exit status {p.returncode}\nstdout: {p.stdout[-2000:]}\nstderr: {p.stderr[-3000:]}"
    lines = p.stdout.strip().splitlines()
    assert lines, f"no output\nstderr: {p.stderr[-3000:]}"
    return lines[-1]


def assert_child_raises(call, cls, setup="", fragment="", **kw):
    line = run_child(call, setup, **kw)
    assert line.startswith(f"BIMANUAL {cls.__name__}"), line
    assert fragment in line, line


def risky(name, call, expected, setup="", marks=(), timeout=CHILD_TIMEOUT_S, memory=CHILD_MEMORY):
    return pytest.param(call, setup, expected, timeout, memory, id=name, marks=marks)


RISKY = [
    # Huge batches that need no memory (zero strides): the C-order copy cannot be reserved.
    risky("fk_batch broadcast 1e9", "left.fk_batch(np.broadcast_to(np.zeros(7), (10**9, 7)))", "OutOfMemoryError"),
    risky("jacobian_batch broadcast 1e9", "left.jacobian_batch(np.broadcast_to(np.zeros(7), (10**9, 7)))",
          "OutOfMemoryError"),
    risky("fk_batch as_strided 2**40", "left.fk_batch(as_strided(np.zeros(7), shape=(2**40, 7), strides=(0, 8)))",
          "OutOfMemoryError"),
    risky("fk_batch as_strided 2**59 zero strides",
          "left.fk_batch(as_strided(np.zeros(1), shape=(2**59 // 7, 7), strides=(0, 0)))", "OutOfMemoryError"),
    risky("from_dh rows broadcast 1e9", "bimanual.Arm.from_dh(np.broadcast_to([0.1, 0, 0, 0], (10**9, 4)))",
          "OutOfMemoryError"),
    risky("from_dh limits broadcast 1e9",
          "bimanual.Arm.from_dh([[0.1, 0, 0, 0]], limits=np.broadcast_to([0.0, 1.0], (10**9, 2)))", "BimanualError"),
    risky("sample broadcast 1e12", "scenario.sample(np.broadcast_to(0.0, (10**6, 10**6)))", "OutOfMemoryError"),
    risky("sample as_strided 2**59", "scenario.sample(as_strided(np.zeros(1), shape=(2**59,), strides=(0,)))",
          "OutOfMemoryError"),
    risky("ik huge pose broadcast", "left.ik(np.broadcast_to(np.eye(4), (10**9, 4, 4)), np.zeros(7))", "ShapeError"),
    # Non-float64 input is cast to float64 first: that allocation fails with numpy's MemoryError.
    risky("fk_batch int64 broadcast 1e9", "left.fk_batch(np.broadcast_to(np.zeros(7, dtype=np.int64), (10**9, 7)))",
          "OutOfMemoryError"),
    risky("sample int32 broadcast 1e10", "scenario.sample(np.broadcast_to(np.int32(1), (10**10,)))",
          "OutOfMemoryError"),
    # The input fits (read in place or copied), the outputs cannot be allocated.
    risky("sample outputs too large", "scenario.sample(np.broadcast_to(0.0, (2 * 10**7,)))", "OutOfMemoryError",
          memory=3 * 2**29),
    risky("fk_batch outputs too large (contiguous input)", "left.fk_batch(Q)", "OutOfMemoryError",
          setup="Q = np.zeros((3 * 10**7, 7))"),
    risky("jacobian_batch outputs too large (contiguous input)", "left.jacobian_batch(Q)", "OutOfMemoryError",
          setup="Q = np.zeros((2 * 10**7, 7))"),
    # A sequence too long to convert: NumPy's MemoryError is an OutOfMemoryError.
    risky("sample range(10**12)", "scenario.sample(range(10**12))", "OutOfMemoryError"),
    # Deep nesting and self reference.
    risky("fk deep list", "left.fk(x)", "ArgumentTypeError", setup="x = 0.0\nfor _ in range(100_000):\n    x = [x]"),
    risky("fk self-referential list", "left.fk(x)", "ArgumentTypeError", setup="x = []\nx.append(x)"),
    risky("sample deep tuple", "scenario.sample(x)", "ArgumentTypeError",
          setup="x = 0.0\nfor _ in range(100_000):\n    x = (x,)"),
    risky("from_dh deep joint_names", "bimanual.Arm.from_dh([[0.1, 0, 0, 0]], joint_names=x)", "ArgumentTypeError",
          setup="x = 'j'\nfor _ in range(100_000):\n    x = [x]"),
    risky("from_string deep TOML arrays", "bimanual.Scenario.from_string('x = ' + '[' * 200_000 + ']' * 200_000)",
          "ScenarioError"),
    risky("from_string deep TOML tables",
          "bimanual.Scenario.from_string('x = ' + '{a = ' * 100_000 + '1' + '}' * 100_000)", "ScenarioError"),
    risky("from_urdf_string XML nested 5000 deep",
          "bimanual.Robot.from_urdf_string(\"<robot name='r'>\" + '<a>' * 5000 + '</a>' * 5000 + '</robot>', "
          "arms={'x': ('a', 'b')})", "ModelError"),
    risky("from_urdf_string XML nested 30000 deep",
          "bimanual.Robot.from_urdf_string(\"<robot name='r'>\" + '<a>' * 30_000 + '</a>' * 30_000 + '</robot>', "
          "arms={'x': ('a', 'b')})", "ModelError"),
    risky("from_urdf_string entity expansion", "bimanual.Robot.from_urdf_string(text, arms={'x': ('a', 'b')})",
          "ModelError", setup="""
          text = '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "aaaaaaaaaa">'
          for i in range(1, 10):
              text += f'<!ENTITY a{i} "' + (f'&a{i - 1};' if i > 1 else '&a;') * 10 + '">'
          text += "]><robot name='&a9;'><link name='a'/></robot>"
          """),
    # 2**64 integers.
    risky("fk 2**64 list", "left.fk([2**64] * 7)", "ArgumentTypeError"),
    risky("ik seed 2**64", "left.ik(left.fk(np.full(7, 0.2)), np.full(7, 0.2), seed=2**64)", "ArgumentError"),
    risky("ik max_iters 2**64", "left.ik(left.fk(np.full(7, 0.2)), np.full(7, 0.2), max_iters=2**64)",
          "ArgumentError"),
    risky("ik max_iters 2**63 restarts 2**63",
          "left.ik(left.fk(np.full(7, 0.2)), np.full(7, 0.2), max_iters=2**63, restarts=2**63)", "ArgumentError"),
    risky("ik max_iters 10000 restarts 100 unreachable (1e6 iterations, bounded)",
          "left.ik(far, np.zeros(7), max_iters=10_000, restarts=99)", "IkError",
          setup="far = np.eye(4)\nfar[:3, 3] = [3.0, 0, 0]"),
    risky("run substeps 2**64", "bimanual.run(short, progress=False, substeps=2**64)", "ArgumentError"),
    risky("run control_rate_hz 2**64", "bimanual.run(short, progress=False, control_rate_hz=2**64)", "ArgumentError"),
    # Many control periods: the full record cannot be reserved (and nothing runs for hours).
    risky("run control_rate_hz 1e9", "bimanual.run(short, progress=False, control_rate_hz=1e9)", "OutOfMemoryError"),
    risky("run rapier control_rate_hz 1.72e9", "bimanual.run(short, progress=False, engine='rapier', "
          "control_rate_hz=1.72e9)", "BimanualError", timeout=5),
    # Files that never end.
    risky("Scenario.load /dev/zero", "bimanual.Scenario.load('/dev/zero')", "ScenarioError", memory=2**30),
    risky("Robot.from_urdf /dev/zero", "bimanual.Robot.from_urdf('/dev/zero', arms={'x': ('a', 'b')})",
          "ModelError", memory=2**30),
    # An endless iterator of joint names.
    risky("from_dh endless joint_names", "bimanual.Arm.from_dh([[0.1, 0, 0, 0]], joint_names=itertools.repeat('j'))",
          "ShapeError", setup="import itertools", memory=700 * 2**20, timeout=30),
]


@pytest.mark.parametrize("call, setup, expected, timeout, memory", RISKY)
def test_risky_inputs_do_not_crash(call, setup, expected, timeout, memory):
    line = run_child(call, setup, memory=memory, timeout=timeout)
    assert line.startswith("BIMANUAL"), line
    if expected != "BimanualError":
        assert line.startswith(f"BIMANUAL {expected}"), line


@pytest.mark.parametrize("call", [
    "left.fk(q)", "left.frames(q)", "left.jacobian(q)", "left.twist(q, q)", "left.manipulability(q)",
    "left.fk_batch(Q)", "left.jacobian_batch(Q)", "scenario.sample(Q)", "left.ik(left.fk(np.full(7, 0.2)), q)",
    "bimanual.Arm.from_dh(Q[:, :4]).fk(q[:5])",
])
def test_unaligned_buffers(call):
    """float64 arrays whose data is not 8-byte aligned are read correctly, not crashed on."""
    setup = """
    def unaligned(a):
        buf = np.zeros(a.nbytes + 1, dtype=np.uint8)
        out = np.frombuffer(buf.data, dtype=np.float64, count=a.size, offset=1).reshape(a.shape)
        out[...] = a
        assert not out.flags.aligned
        return out
    def same(got, want):
        if isinstance(want, dict):
            return all(np.array_equal(got[k], want[k]) for k in want)
        return np.array_equal(got, want)
    q, Q = np.linspace(-0.5, 0.6, 7), np.linspace(-0.5, 0.6, 35).reshape(5, 7)
    want = CALL
    q, Q = unaligned(q), unaligned(Q)
    """.replace("CALL", call)
    line = run_child(f"'same' if same({call}, want) else 'DIFFERENT'", setup)
    assert line == "OK same", line


def test_keyboard_interrupt_during_conversion_propagates():
    class Interrupting:
        def __array__(self, dtype=None, copy=None):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        LEFT.fk(Interrupting())


def test_exceptions_raised_by_array_like_objects_become_type_errors():
    class Broken:
        def __array__(self, dtype=None, copy=None):
            raise ZeroDivisionError("no")

    class Lying:
        def __len__(self):
            return 7

        def __getitem__(self, i):
            raise IndexError

    expect_error(lambda: LEFT.fk(Broken()), bimanual.ArgumentTypeError, "q")
    expect_error(lambda: LEFT.fk(Lying()), bimanual.BimanualError)


# ---------------------------------------------------------------------------------------------
# Seeded mutations of the files users hand in: the humanoid URDF and a built-in scenario.

_EDIT_VALUES = ["nan", "-1", "0", "1e309", "-inf", "", "x", "1 2", "1e-320", "999999999999999999999"]


@st.composite
def _mutated(draw, text: str) -> str:
    """`text` after a few seeded edits: a range deleted or duplicated, a number or quoted value
    replaced by an odd one, or the text cut short."""
    for _ in range(draw(st.integers(1, 4))):
        n = len(text)
        kind = draw(st.sampled_from(["delete", "duplicate", "value", "truncate"]))
        i = draw(st.integers(0, max(0, n - 1)))
        j = min(n, i + draw(st.integers(1, 40)))
        if kind == "delete":
            text = text[:i] + text[j:]
        elif kind == "duplicate":
            text = text[:j] + text[i:j] + text[j:]
        elif kind == "truncate":
            text = text[:i]
        else:
            # Replace the next number (or quoted value) at or after i.
            k = next((m for m in range(i, n) if text[m].isdigit()), None)
            if k is not None:
                e = k
                while e < n and (text[e].isdigit() or text[e] in ".e-+"):
                    e += 1
                text = text[:k] + draw(st.sampled_from(_EDIT_VALUES)) + text[e:]
    return text


_URDF = bimanual.assets.text("robots/humanoid.urdf")
_SCENARIO = bimanual.assets.text("scenarios/paper-rmrc.toml")
_ARMS = {"left": ("torso", "left_tool"), "right": ("torso", "right_tool")}


@SETTINGS
@given(text=_mutated(_URDF))
def test_mutated_urdf_gives_a_robot_or_a_model_error(text):
    try:
        robot = bimanual.Robot.from_urdf_string(text, arms=_ARMS)
    except bimanual.BimanualError as e:
        assert isinstance(e, bimanual.ModelError), repr(e)
        return
    # Accepted: the robot answers FK with finite numbers.
    for name in robot.arm_names:
        arm = robot.arm(name)
        assert np.isfinite(arm.fk(np.zeros(arm.dof))).all()


@SETTINGS
@given(text=_mutated(_SCENARIO))
def test_mutated_scenario_gives_a_scenario_or_a_scenario_error(text):
    try:
        scenario = bimanual.Scenario.from_string(text, source="mutated.toml")
    except bimanual.BimanualError as e:
        assert isinstance(e, bimanual.ScenarioError), repr(e)
        assert str(e).startswith("mutated.toml: "), str(e)
        return
    # Accepted: its motion samples to finite numbers.
    d = scenario.sample(np.linspace(0.0, scenario.duration_s, 5))
    assert all(np.isfinite(v).all() for v in d.values())


def test_every_dict_argument_takes_any_mapping():
    # A review: a MappingProxyType (read-only dict) was refused where the stubs say Mapping.
    import types

    frozen = types.MappingProxyType
    run = bimanual.run("paper-rmpc", health=frozen({"max_tracking_error_m": 0.05}), control_rate_hz=100,
                       progress=False)
    assert run.summary().samples == 1001
    c = bimanual.Controller("paper-rmrc", level="velocity", control=frozen({"velocity_kp_per_s": 5.0}))
    c.reset(frozen(dict(c.initial_q)))
    np.testing.assert_array_equal(c.step(0.0).q.shape, (2, 7))
    with pytest.raises(bimanual.ArgumentTypeError, match=r"^health: expected a dict of thresholds"):
        bimanual.run("paper-rmpc", health=[("max_tracking_error_m", 0.05)], progress=False)


def test_a_ctrl_c_during_the_mapping_check_reaches_the_caller():
    # A review: PyO3's Mapping check runs isinstance(obj, collections.abc.Mapping) and swallowed
    # any exception raised there as "unraisable", so a Ctrl-C landing in it during a 1 kHz loop
    # (reset, step(q=...), ControllerLog.write) was lost and the loop went on. An object whose
    # __class__ raises KeyboardInterrupt makes that landing deterministic.
    class Interrupting:
        @property
        def __class__(self):
            raise KeyboardInterrupt

    c = bimanual.Controller("paper-rmrc", level="velocity")
    with pytest.raises(KeyboardInterrupt):
        c.reset(Interrupting())
    with pytest.raises(KeyboardInterrupt):
        bimanual.run("paper-rmpc", health=Interrupting(), progress=False)
    # Arrays, lists and tuples never reach that check (a C type test answers).
    c.reset(np.stack([c.initial_q[a] for a in c.arm_names]))
    c.reset([list(c.initial_q[a]) for a in c.arm_names])
