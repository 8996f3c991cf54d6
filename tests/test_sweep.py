"""Sweeps: designs, executors (serial, process pool, a real Dask LocalCluster), failures as
rows, Ctrl-C, tables, study files, the CLI, and the grasp offset they vary."""

from __future__ import annotations

import concurrent.futures as cf
import math
import sys

import numpy as np
import pytest

import bimanual
from bimanual import Choice, LogUniform, Normal, Uniform
from bimanual.cli import main

# Short runs: 1 s of the paper's RMRC motion (1000 control periods).
SHORT = {"trajectory.duration_s": 1.0}


def short(**values):
    return bimanual.Scenario.load("paper-rmrc").with_values({**SHORT, **values})


def figures(result):
    """The rows without what depends on the machine (wall time)."""
    return [{k: v for k, v in row.items() if k != "wall_time_s"} for row in result.rows]


GRID = {"payload.mass_kg": [5.0, 20.0], "control.velocity_kp_per_s": [10.0, 50.0]}


@pytest.fixture(scope="module")
def serial_grid():
    return bimanual.sweep(short(), GRID, executor="serial", progress=False)


def test_a_grid_runs_every_combination_in_order(serial_grid):
    r = serial_grid
    assert len(r) == r.runs == 4 and not r.failed and not r.interrupted
    assert [row["run"] for row in r] == [0, 1, 2, 3]
    # The first key varies slowest.
    assert list(r.column("payload.mass_kg")) == [5.0, 5.0, 20.0, 20.0]
    assert list(r.column("control.velocity_kp_per_s")) == [10.0, 50.0, 10.0, 50.0]
    # Each row is the run's own summary: the same as run() on that point.
    one = bimanual.run(short(**{"payload.mass_kg": 20.0, "control.velocity_kp_per_s": 10.0}),
                       progress=False, strict=False).summary()
    row = r.rows[2]
    assert row["max_residual_mm"] == one.max_residual_mm
    assert row["mean_position_error_mm"] == one.mean_position_error_mm
    assert row["max_position_error_mm"] == pytest.approx(math.hypot(*one.max_position_error_mm), rel=1e-15)
    assert row["min_sigma_left"] == one.min_sigma[0]
    # A lower feedback gain tracks worse (the closed-loop error scales as 1/Kp).
    assert r.rows[0]["mean_position_error_mm"] > r.rows[1]["mean_position_error_mm"]
    # The kinematic engine has no internal force.
    assert row["peak_squeeze_n"] is None and row["status"] == "ok"
    assert "SweepResult(runs=4/4, failed=0, engine='kinematic', level='velocity'" in repr(r)


def test_process_pool_and_dask_give_the_rows_of_a_serial_loop(serial_grid):
    distributed = pytest.importorskip("dask.distributed")
    pool = bimanual.sweep(short(), GRID, max_workers=2, progress=False)
    assert figures(pool) == figures(serial_grid)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        on_client = bimanual.sweep(short(), GRID, executor=client, progress=False)
        address = cluster.scheduler_address.replace("tcp://", "dask://")
        by_address = bimanual.sweep(short(), GRID, executor=address, progress=False)
        by_executor = bimanual.sweep(short(), GRID, executor=client.get_executor(), progress=False)
    for r in (on_client, by_address, by_executor):
        assert figures(r) == figures(serial_grid)


def test_random_designs_are_reproducible_from_the_seed():
    params = {"payload.mass_kg": Uniform(5, 20), "control.velocity_kp_per_s": LogUniform(10, 100),
              "simulation.grasp_offset_right_mm": Normal(0, 0.5, size=3), "run.feedback": Choice(["commanded"])}
    a = bimanual.sweep(short(), params, samples=5, seed=7, engine="rapier", executor="serial", progress=False)
    b = bimanual.sweep(short(), params, samples=5, seed=7, engine="rapier", executor="serial", progress=False)
    c = bimanual.sweep(short(), params, samples=5, seed=8, engine="rapier", executor="serial", progress=False)
    cols = ["payload.mass_kg", "control.velocity_kp_per_s", "simulation.grasp_offset_right_mm[2]"]
    assert figures(a) == figures(b) and not a.failed
    for col in cols:
        assert np.array_equal(a.column(col), b.column(col))
        assert not np.array_equal(a.column(col), c.column(col))
    m = a.column("payload.mass_kg")
    assert ((5 <= m) & (m < 20)).all()
    kp = a.column("control.velocity_kp_per_s")
    assert ((10 <= kp) & (kp < 100)).all()
    # Same draws as numpy's generator from the seed, in key order.
    rng = np.random.default_rng(7)
    assert np.array_equal(m, rng.uniform(5, 20, 5))


def test_grid_and_random_use_the_same_draws_at_every_grid_point():
    r = bimanual.sweep(short(), {"run.level": ["velocity", "acceleration"], "payload.mass_kg": Uniform(5, 20)},
                       samples=3, executor="serial", progress=False)
    m = r.column("payload.mass_kg")
    assert len(r) == 6 and np.array_equal(m[:3], m[3:])
    assert [row["run.level"] for row in r] == ["velocity"] * 3 + ["acceleration"] * 3
    assert not r.failed


def test_failed_runs_are_rows_with_their_error():
    # The hands cannot reach 3 m ahead: the run fails; the sweep goes on.
    r = bimanual.sweep(short(), {"trajectory.end.position_mm": [[700, 0, 272], [3000, 0, 272]]},
                       executor="serial", run_args={"strict": True}, progress=False)
    assert [row["status"] for row in r] == ["ok", "failed"]
    bad = r.failed[0]
    assert bad["error_type"] == "SimulationError" and bad["error"] and bad["error_time_s"] > 0
    assert bad["max_residual_mm"] is None
    assert r.rows[0]["max_residual_mm"] is not None
    # A worker that dies is a row too.
    pool = bimanual.sweep(short(), {"payload.mass_kg": [5.0]}, executor=_Dying(), progress=False)
    assert pool.rows[0]["status"] == "failed" and "the worker failed" in pool.rows[0]["error"]


class _Dying(cf.Executor):
    def submit(self, fn, /, *args, **kwargs):
        f: cf.Future = cf.Future()
        f.set_exception(cf.process.BrokenProcessPool("a worker was killed"))
        return f


def test_strict_false_by_default_counts_violations():
    r = bimanual.sweep(short(), {"payload.mass_kg": [10.0]}, executor="serial", progress=False,
                       run_args={"health": {"max_tracking_error_m": 1e-12}})
    row = r.rows[0]
    assert row["status"] == "ok" and row["violations"] >= 1
    assert "tracking" in row["first_violation"]


def test_a_design_is_validated_before_anything_runs():
    counted = _Counting()
    cases = [
        ({"payload.mas_kg": [5.0]}, bimanual.ScenarioError, "payload.mas_kg: unknown field `mas_kg`"),
        ({"payload.mass_kg": [5.0, -1.0]}, bimanual.ScenarioError, "run 1 of the design (payload.mass_kg=-1.0)"),
        ({"payload.mass_kg": Normal(10, 100)}, bimanual.ScenarioError, "payload.mass_kg: must be positive"),
        ({"run.colour": [1]}, bimanual.ArgumentError, "run() has no argument 'colour'"),
        ({"run.log": ["x.mcap"]}, bimanual.ArgumentError, "run() has no argument 'log'"),
        ({"payload.mass_kg": []}, bimanual.ArgumentError, "empty list"),
        ({"payload.mass_kg": 5.0}, bimanual.ArgumentTypeError, "expected a list of values or a distribution"),
        ({"payload.mass_kg": "5"}, bimanual.ArgumentTypeError, "expected a list of values or a distribution"),
        ({"payload.mass_kg": Uniform(5, 20)}, bimanual.ArgumentError, "samples: a random design needs"),
        ({"payload.mass_kg": Uniform(20, 5)}, bimanual.ArgumentError, "low < high"),
        ({"payload.mass_kg": LogUniform(0, 5)}, bimanual.ArgumentError, "0 < low < high"),
        ({"payload.mass_kg": Normal(5, float("nan"))}, bimanual.ArgumentError, "finite numbers"),
        ({"payload.mass_kg": Uniform(5, 6, size=0)}, bimanual.ArgumentError, "size must be"),
        ({"payload.size_m[3]": [0.5]}, bimanual.ScenarioError, "has 3 entries, so it has no [3]"),
        ({"payload.mass_kg": [object()]}, bimanual.ArgumentTypeError, "expected a bool, number, str, list or dict"),
        ({"run.control_rate_hz": [-5.0]}, bimanual.ArgumentError, "run 0 of the design: control_rate_hz"),
        ({"simulation.grasp_offset_right_mm": [[0, 1, 0]]}, bimanual.ArgumentError,
         "grasp_offset_right_mm: only applies to engine=\"rapier\""),
    ]
    for params, kind, text in cases:
        random = any(isinstance(v, (Uniform, Normal, LogUniform)) for v in params.values())
        kwargs = {"samples": 3} if random and "samples:" not in text else {}
        with pytest.raises(kind) as info:
            bimanual.sweep(short(), params, executor=counted, progress=False, **kwargs)
        assert text in str(info.value), (params, str(info.value))
    with pytest.raises(bimanual.ArgumentError, match="samples: only for random designs"):
        bimanual.sweep(short(), {"payload.mass_kg": [5.0]}, samples=3, executor=counted, progress=False)
    with pytest.raises(bimanual.ArgumentError, match="run_args: run\\(\\) has no argument 'robot'"):
        bimanual.sweep(short(), {"payload.mass_kg": [5.0]}, run_args={"robot": None}, executor=counted, progress=False)
    with pytest.raises(bimanual.ArgumentTypeError, match="executor: expected None"):
        bimanual.sweep(short(), {"payload.mass_kg": [5.0]}, executor=42, progress=False)
    assert counted.submitted == 0


class _Counting(cf.ThreadPoolExecutor):
    submitted = 0

    def submit(self, fn, /, *args, **kwargs):
        self.submitted += 1
        return super().submit(fn, *args, **kwargs)


class _InterruptAfter(cf.Executor):
    """Runs tasks inline; the n-th submission raises KeyboardInterrupt (Ctrl-C mid-sweep)."""

    def __init__(self, n):
        self.n, self.count = n, 0

    def submit(self, fn, /, *args, **kwargs):
        self.count += 1
        if self.count == self.n:
            raise KeyboardInterrupt
        f: cf.Future = cf.Future()
        f.set_result(fn(*args, **kwargs))
        return f


def test_ctrl_c_returns_what_finished(capsys):
    # The window is 2 × max_workers = 2: two submitted at once, the third submission is Ctrl-C.
    r = bimanual.sweep(short(), {"payload.mass_kg": [5.0, 6.0, 7.0, 8.0, 9.0]}, executor=_InterruptAfter(4),
                       max_workers=1, progress=False)
    assert r.interrupted and r.runs == 5
    assert [row["run"] for row in r] == [0, 1, 2] and not r.failed
    assert "interrupted" in repr(r)
    assert "sweep interrupted; 3 of 5 runs finished" in capsys.readouterr().err


def test_a_second_ctrl_c_stops_the_wait_and_keeps_the_finished_rows(monkeypatch, capsys):
    # A review: the second Ctrl-C, raised in the wait for the runs in flight, escaped sweep()
    # and took every finished row with it (the CLI wrote no table).
    def ctrl_c(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(cf, "wait", ctrl_c)  # the first wait is Ctrl-C, the wait after it too
    r = bimanual.sweep(short(), {"payload.mass_kg": [5.0, 6.0, 7.0]}, executor=_InterruptAfter(99),
                       max_workers=1, progress=False)
    assert r.interrupted and [row["run"] for row in r] == [0, 1] and not r.failed
    assert "sweep interrupted; 2 of 3 runs finished" in capsys.readouterr().err


class _WorkerTakesCtrlC(cf.Executor):
    """Runs tasks inline; the second run is stopped by a Ctrl-C its worker received."""

    def __init__(self):
        self.count = 0

    def submit(self, fn, /, *args, **kwargs):
        self.count += 1
        f: cf.Future = cf.Future()
        if self.count == 2:
            f.set_exception(KeyboardInterrupt())
        else:
            f.set_result(fn(*args, **kwargs))
        return f


def test_a_run_stopped_midway_is_a_row_pointing_at_its_log(tmp_path, capsys):
    # A review: the runs an interruption stopped (their logs closed, marked interrupted) had no
    # row, so nothing in the table said where their logs were.
    r = bimanual.sweep(short(), {"payload.mass_kg": [5.0, 6.0, 7.0]}, executor=_WorkerTakesCtrlC(),
                       max_workers=1, log_dir=tmp_path, progress=False)
    assert r.interrupted and [(row["run"], row["status"]) for row in r] == [(0, "ok"), (1, "interrupted")]
    assert r[1]["log_path"].endswith("run00001_payload.mass_kg=6.mcap") and r[1]["error_type"] == "KeyboardInterrupt"
    assert not r.failed and r[0] is r.rows[0]
    assert "sweep interrupted; 1 of 3 runs finished" in capsys.readouterr().err


def test_an_empty_table_keeps_its_parameter_columns(tmp_path):
    # A review: a sweep interrupted before its first row wrote a header without the parameters.
    r = bimanual.sweep(short(), {"payload.mass_kg": [5.0, 6.0]}, executor=_InterruptAfter(1), progress=False)
    assert r.interrupted and len(r) == 0
    header = r.to_csv(tmp_path / "empty.csv").read_text().splitlines()[0].split(",")
    assert header[:2] == ["run", "payload.mass_kg"] and "max_position_error_mm" in header


def test_a_varied_level_key_runs_at_that_level():
    # A review: sweeping the scenario's own "level" ran every point at the base scenario's level
    # while the table showed three levels.
    levels = ["velocity", "acceleration", "position"]
    r = bimanual.sweep(short(), {"level": levels}, run_args={"control_rate_hz": 100}, executor="serial",
                       progress=False)
    for row, level in zip(r, levels):
        alone = bimanual.run(short(level=level), control_rate_hz=100, progress=False, strict=False)
        assert row["level"] == level
        assert row["mean_position_error_mm"] == alone.summary().mean_position_error_mm
    assert len({row["mean_position_error_mm"] for row in r}) == 3
    assert r.level is None and r.engine == "kinematic"  # None: it varies
    assert bimanual.sweep(short(), {"payload.mass_kg": [5.0]}, level="acceleration", executor="serial",
                          progress=False).level == "acceleration"


@pytest.mark.parametrize("kwargs, message", [
    (dict(params={"control.control_rate_hz": [100, 200]}, run_args={"control_rate_hz": 50}),
     r"params\['control.control_rate_hz'\]: the run\(\) argument control_rate_hz=50 overrides it at every point"),
    (dict(params={"simulation.feedforward": [True, False]}, engine="rapier", run_args={"feedforward": True}),
     r"params\['simulation.feedforward'\]: the run\(\) argument feedforward=True overrides it"),
    (dict(params={"level": ["velocity"]}, level="position"), r"params\['level'\]: the run\(\) argument level='position'"),
    (dict(params={"control.control_rate_hz": [100], "run.control_rate_hz": [100]}),
     r"the run\(\) argument run.control_rate_hz in params overrides it"),
    (dict(params={"payload.mass_kg": [1.0]}, engine="rapier", run_args={"engine": "kinematic"}),
     r"engine: given as engine='rapier' and in run_args \('kinematic'\); give it once"),
    (dict(params={"run.engine": ["rapier"]}, engine="kinematic"),
     r"params\['run.engine'\]: also fixed \(engine='kinematic'\); vary it or fix it, not both"),
])
def test_a_setting_given_in_two_places_is_refused(kwargs, message):
    # A review: the fixed run() argument silently won over the varied scenario key (the rows said
    # 100 and 200 Hz, both ran at 50).
    with pytest.raises(bimanual.ArgumentError, match=message):
        bimanual.sweep(short(), executor="serial", progress=False, **kwargs)


def test_open_loop_overrides_the_gains_and_run_defaults_override_nothing():
    # A review of the check above: open_loop=True zeroes the gains a design varies, silently;
    # while control_rate_hz=None and open_loop=False (run()'s defaults) were refused as overrides.
    for kwargs, where in [(dict(params={"control.velocity_kp_per_s": [5.0, 50.0]}, run_args={"open_loop": True}),
                           "open_loop=True"),
                          (dict(params={"control.null_gain": [0.5], "run.open_loop": [True, False]}),
                           "run.open_loop in params")]:
        with pytest.raises(bimanual.ArgumentError, match=rf"{where} sets every gain to zero, which overrides it"):
            bimanual.sweep(short(), executor="serial", progress=False, **kwargs)
    r = bimanual.sweep(short(), {"control.control_rate_hz": [100, 200]}, run_args={"control_rate_hz": None},
                       executor="serial", progress=False)
    assert [row["samples"] for row in r] == [101, 201]
    r = bimanual.sweep(short(), {"control.open_loop": [True, False]},
                       run_args={"control_rate_hz": 100, "open_loop": False}, executor="serial", progress=False)
    alone = bimanual.run(short(**{"control.open_loop": True}), control_rate_hz=100, progress=False, strict=False)
    assert r[0]["mean_position_error_mm"] == alone.summary().mean_position_error_mm != r[1]["mean_position_error_mm"]



def test_cli_sweep_overwrite_replaces_the_table_without_a_log_dir(tmp_path, capsys):
    # A review: --overwrite without --log-dir was refused ("overwrite applies to the runs' log files").
    study = tmp_path / "study.toml"
    study.write_text("scenario = 'paper-rmrc'\n[run]\ncontrol_rate_hz = 100\n[grid]\n'payload.mass_kg' = [5.0]\n")
    out = tmp_path / "t.csv"
    out.write_text("old")
    assert main(["sweep", str(study), "-o", str(out), "--executor", "serial", "--no-progress", "--overwrite"]) == 0
    assert out.read_text().startswith("run,payload.mass_kg,")


def test_plot_sweep_refuses_what_it_cannot_draw(serial_grid, tmp_path):
    # A review: x = y crashed inside pandas; an all-empty column (a kinematic sweep's squeeze)
    # drew blank axes from a CSV and was "not a numeric column" from a SweepResult.
    pytest.importorskip("pandas")
    pytest.importorskip("matplotlib")
    csv = serial_grid.to_csv(tmp_path / "k.csv")
    for table in (serial_grid, csv):
        with pytest.raises(bimanual.ArgumentError, match=r"'peak_squeeze_n': no run has a value of it \(a physics "
                           r"figure: the kinematic engine has none\)"):
            bimanual.plot_sweep(table, "peak_squeeze_n", "payload.mass_kg")
        with pytest.raises(bimanual.ArgumentError, match=r"y: the same column as x \('payload.mass_kg'\)"):
            bimanual.plot_sweep(table, "mean_position_error_mm", "payload.mass_kg", "payload.mass_kg")


def test_tables_round_trip(serial_grid, tmp_path):
    pd = pytest.importorskip("pandas")
    df = serial_grid.to_pandas()
    assert list(df.columns) == serial_grid.columns and len(df) == 4
    assert df["payload.mass_kg"].tolist() == [5.0, 5.0, 20.0, 20.0]
    back = pd.read_parquet(serial_grid.to_parquet(tmp_path / "t.parquet"))
    assert back["mean_position_error_mm"].tolist() == df["mean_position_error_mm"].tolist()
    csv = pd.read_csv(serial_grid.to_csv(tmp_path / "t.csv"))
    assert np.allclose(csv["mean_position_error_mm"], df["mean_position_error_mm"], rtol=1e-15, atol=0)
    with pytest.raises(bimanual.ArgumentError, match="no column 'nope'"):
        serial_grid.column("nope")


def test_logs_are_named_by_run_and_parameters_and_never_clobbered(tmp_path):
    r = bimanual.sweep(short(), {"payload.mass_kg": [5.0, 7.5]}, executor="serial", log_dir=tmp_path, progress=False)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["run00000_payload.mass_kg=5.mcap", "run00001_payload.mass_kg=7.5.mcap"]
    assert [row["log_path"] for row in r] == [str(tmp_path / n) for n in names]
    assert bimanual.logs.read_log(tmp_path / names[1]).time_s[-1] == pytest.approx(1.0)
    with pytest.raises(bimanual.LogExistsError, match="exists"):
        bimanual.sweep(short(), {"payload.mass_kg": [5.0]}, executor="serial", log_dir=tmp_path, progress=False)
    bimanual.sweep(short(), {"payload.mass_kg": [5.0]}, executor="serial", log_dir=tmp_path, overwrite=True,
                   progress=False)
    with pytest.raises(bimanual.ArgumentError, match="missing' does not exist"):
        bimanual.sweep(short(), {"payload.mass_kg": [5.0]}, log_dir=tmp_path / "missing", progress=False)
    (tmp_path / "file").write_text("", encoding="utf-8")
    with pytest.raises(bimanual.ArgumentError, match="file' is not a folder"):
        bimanual.sweep(short(), {"payload.mass_kg": [5.0]}, log_dir=tmp_path / "file", progress=False)


def test_grasp_offset_squeezes_the_payload_in_proportion():
    """A hand holding the payload 1 mm off the grasp the controller assumes, along the line
    between the hands, strains the closed chain: the squeeze grows in proportion to the offset
    and changes sign with it (the physics of docs/sweeps.md's study)."""
    offsets = [-1.0, -0.5, 0.0, 0.5, 1.0]
    r = bimanual.sweep(short(), {"simulation.grasp_offset_right_mm": [[0.0, d, 0.0] for d in offsets]},
                       engine="rapier", executor="serial", progress=False)
    assert not r.failed, r.failed
    assert r.column("simulation.grasp_offset_right_mm[1]").tolist() == offsets
    peak, rms = r.column("peak_squeeze_n"), r.column("rms_squeeze_n")
    # Zero offset: the feed-forward leaves next to no squeeze (measured 0.042 N; 0.034 N with the
    # weld by 8 Gauss–Seidel iterations).
    assert peak[2] < 0.1
    # 1 mm: about 33 N here (the arms' joint stiffness through the chain, measured 32.7 N).
    assert 20 < peak[4] < 50
    # Proportional: half the offset, half the squeeze; symmetric in sign (measured to 0.2 %).
    assert rms[3] / rms[4] == pytest.approx(0.5, rel=0.01)
    assert rms[1] / rms[0] == pytest.approx(0.5, rel=0.01)
    assert rms[0] / rms[4] == pytest.approx(1.0, rel=0.01)
    # The right hand's hold moved towards the payload's centre (+y): the hold points are closer
    # than the hands, the arms pull the payload apart: tension (negative squeeze).
    one = bimanual.run(short(**{"simulation.grasp_offset_right_mm": [0.0, 1.0, 0.0]}), engine="rapier",
                       progress=False)
    assert (one.squeeze_n < -10).all()
    # The sweep's row is that run's summary (record="summary" sees every step too).
    assert np.abs(one.squeeze_n).max() == pytest.approx(peak[4], rel=1e-12)
    # The closed chain the controller sees is open by the offset.
    assert r.rows[4]["max_residual_mm"] == pytest.approx(1.0, rel=0.01)


def test_kinematic_engine_refuses_a_grasp_offset():
    with pytest.raises(bimanual.ArgumentError, match="grasp_offset_left_mm: only applies"):
        bimanual.run(short(**{"simulation.grasp_offset_left_mm": [1.0, 0.0, 0.0]}), progress=False)


def test_with_values_sets_dotted_keys():
    s = short(**{"payload.size_m[1]": 0.5, "control.velocity_kp_per_s": np.float64(20), "control.saturate_in_null_space": np.False_})
    assert s.payload["size_m"] == pytest.approx([0.4, 0.5, 0.4])
    assert "velocity_kp_per_s = 20.0" in s.text and s.source == "paper-rmrc"
    assert bimanual.Scenario.from_string(s.text).duration_s == 1.0
    with pytest.raises(bimanual.ArgumentTypeError, match="values: expected a dict"):
        s.with_values([("payload.mass_kg", 1.0)])


STUDY = """
scenario = "paper-rmrc"
engine = "kinematic"
samples = 2
seed = 3
[run]
feedback = "commanded"
[grid]
"trajectory.duration_s" = [1.0]
"control.velocity_kp_per_s" = [20.0, 50.0]
[random]
"payload.mass_kg" = { uniform = [5, 20] }
"""


def test_cli_sweep_and_plot_sweep(tmp_path, capsys):
    study = tmp_path / "study.toml"
    study.write_text(STUDY)
    out = tmp_path / "results.parquet"
    assert main(["sweep", str(study), "-o", str(out), "--executor", "serial", "--no-progress"]) == 0
    assert "4 of 4 runs" in capsys.readouterr().out
    pd = pytest.importorskip("pandas")
    df = pd.read_parquet(out)
    assert len(df) == 4 and (df["status"] == "ok").all()
    assert df["payload.mass_kg"].iloc[0] == df["payload.mass_kg"].iloc[2]  # common random numbers
    # The same table from Python.
    again = bimanual.sweep(**bimanual.load_study(study), executor="serial", progress=False)
    assert again.column("mean_position_error_mm").tolist() == df["mean_position_error_mm"].tolist()
    assert main(["sweep", str(study), "-o", str(out), "--executor", "serial"]) == 2  # exists
    line = tmp_path / "line.png"
    assert main(["plot-sweep", str(out), "--value", "mean_position_error_mm", "--x", "control.velocity_kp_per_s",
                 "-o", str(line)]) == 0
    heat = tmp_path / "heat.png"
    assert main(["plot-sweep", str(out), "--value", "mean_position_error_mm", "--x", "control.velocity_kp_per_s",
                 "--y", "payload.mass_kg", "-o", str(heat)]) == 0
    assert line.stat().st_size > 1000 and heat.stat().st_size > 1000
    assert main(["plot-sweep", str(out), "--value", "nope", "--x", "payload.mass_kg",
                 "-o", str(tmp_path / "x.png")]) == 2
    assert "no such column" in capsys.readouterr().err


@pytest.mark.parametrize("text, message", [
    ("engine = 'kinematic'", "scenario: missing"),
    ("scenario = 'paper-rmrc'\ncolour = 1", "colour: unknown key"),
    ("scenario = 'paper-rmrc'\n[random]\nx = { gamma = [1, 2] }", "random.x: gamma"),
    ("scenario = 'paper-rmrc'\n[grid]\nx = 5", "grid.x: expected a list"),
    ("scenario = 'paper-rmrc'\n[grid]\npayload.mass_kg = [5]",
     "grid.payload: expected a list of values .for the key payload.mass_kg, quote it: 'payload.mass_kg' = "),
    ("scenario = 'paper-rmrc'\n[grid]\nx = [1]\n[random]\nx = { normal = [0, 1] }", "x: in both"),
    ("scenario = [", "study.toml"),
    ("scenario = 'paper-rmrc'\ngrid = 5", "grid: expected a table"),
    ("scenario = 'paper-rmrc'\nrun = 5", "run: expected a table"),
    ("scenario = 'paper-rmrc'\nrandom = 5", "random: expected a table"),
    ("scenario = 'paper-rmrc'\n[random]\nx = { choice = 5 }", "random.x: choice"),
])
def test_study_file_errors_name_the_key(tmp_path, text, message):
    study = tmp_path / "study.toml"
    study.write_text(text)
    with pytest.raises(bimanual.ScenarioError, match=message.replace("(", "\\(")):
        bimanual.load_study(study)


def test_more_mistakes_are_typed_and_early(tmp_path):
    """What a hostile review found: each a typed error before any run."""
    counted = _Counting()
    one = {"payload.mass_kg": [5.0]}
    shut = cf.ThreadPoolExecutor(1)
    shut.shutdown()
    cases = [
        (dict(params={"payload.mass_kg": Choice(5)}, samples=2), bimanual.ArgumentError, "Choice needs a non-empty list"),
        (dict(params={"payload.mass_kg": Uniform(-1e308, 1e308)}, samples=2), bimanual.ArgumentError, "finite distance"),
        (dict(params=one, run_args="feedforward"), bimanual.ArgumentTypeError, "run_args: expected a dict"),
        (dict(params=one, log_dir=5), bimanual.ArgumentTypeError, "log_dir: expected a folder path"),
        (dict(params=one, overwrite="no"), bimanual.ArgumentTypeError, "overwrite: expected True or False"),
        (dict(params=one, engine=5), bimanual.ArgumentTypeError, "engine: expected"),
        (dict(params=one, executor="garbage"), bimanual.ArgumentError, "expected 'process', 'serial' or 'dask://"),
        (dict(params=one, executor="dask://"), bimanual.ArgumentError, "names no scheduler"),
        (dict(params=one, executor=shut), bimanual.ArgumentError, "refuses work"),
        (dict(params={"payload.size_m": [[0.4, 0.4, 0.4]], "payload.size_m[1]": [0.5]}), bimanual.ArgumentError,
         "set the same value"),
        (dict(params=one, run_args={"strict": "yes"}), bimanual.ArgumentTypeError, "strict"),
        (dict(params={"run.level": ["velocity", "bogus"]}), bimanual.ArgumentError, "run 1 of the design"),
        (dict(params={"payload.mass_kg": [None]}), bimanual.ArgumentTypeError, "run 0 of the design"),
    ]
    for kwargs, kind, text in cases:
        kwargs.setdefault("executor", counted)
        with pytest.raises(kind) as info:
            bimanual.sweep(short(), progress=False, **kwargs)
        assert text in str(info.value), (kwargs, str(info.value))
    assert counted.submitted == 0
    # NumPy whole numbers are whole numbers.
    r = bimanual.sweep(short(), {"simulation.grasp_offset_left_mm": Normal(0, 0.1, size=np.int64(3))},
                       samples=np.int64(1), max_workers=np.int64(1), engine="rapier", executor="serial", progress=False)
    assert len(r) == 1 and not r.failed


def test_a_broken_executor_gives_failed_rows_not_the_end():
    class Broken(cf.Executor):
        def submit(self, fn, /, *args, **kwargs):
            raise cf.process.BrokenProcessPool("a worker was killed")

    r = bimanual.sweep(short(), {"payload.mass_kg": [5.0, 6.0]}, executor=Broken(), progress=False)
    assert [row["status"] for row in r] == ["failed", "failed"]
    assert "the executor is broken" in r.rows[0]["error"]


def test_a_study_file_that_is_not_utf8_is_a_scenario_error(tmp_path):
    study = tmp_path / "study.toml"
    study.write_bytes(b"\xff\xfe scenario")
    with pytest.raises(bimanual.ScenarioError, match="not UTF-8"):
        bimanual.load_study(study)


def test_cli_checks_its_outputs_before_the_work(tmp_path, capsys):
    study = tmp_path / "study.toml"
    study.write_text(STUDY)
    assert main(["sweep", str(study), "-o", str(tmp_path / "missing" / "r.csv"), "--executor", "serial"]) == 2
    assert "does not exist" in capsys.readouterr().err
    (tmp_path / "d.csv").mkdir()
    assert main(["sweep", str(study), "-o", str(tmp_path / "d.csv"), "--executor", "serial"]) == 2
    assert "is a directory" in capsys.readouterr().err
    table = tmp_path / "r.csv"
    assert main(["sweep", str(study), "-o", str(table), "--executor", "serial", "--no-progress"]) == 0
    capsys.readouterr()
    for args, message in [
        (["--value", "status", "--x", "payload.mass_kg", "-o", str(tmp_path / "a.png")], "not a numeric column"),
        (["--value", "samples", "--x", "payload.mass_kg", "-o", str(tmp_path / "a.xyz")], "expected an image file"),
        (["--value", "samples", "--x", "payload.mass_kg", "-o", str(tmp_path / "no" / "a.png")], "does not exist"),
    ]:
        assert main(["plot-sweep", str(table)] + args) == 2, args
        assert message in capsys.readouterr().err
    assert main(["plot-sweep", str(tmp_path / "none.csv"), "--value", "samples", "--x", "x", "-o",
                 str(tmp_path / "b.png")]) == 2
    assert "is not a file" in capsys.readouterr().err
    bad = tmp_path / "bad.parquet"
    bad.write_bytes(b"not parquet")
    assert main(["plot-sweep", str(bad), "--value", "samples", "--x", "x", "-o", str(tmp_path / "c.png")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_cli_sweep_to_parquet_without_pandas_says_so_before_any_run(tmp_path, capsys, monkeypatch):
    # A review: every run finished, then the table was lost to "to_pandas needs pandas".
    study = tmp_path / "study.toml"
    study.write_text(STUDY)
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # makes `import pyarrow` raise ImportError
    assert main(["sweep", str(study), "-o", str(tmp_path / "r.parquet"), "--executor", "serial", "--no-progress"]) == 2
    captured = capsys.readouterr()
    assert "a .parquet table needs pyarrow: pip install 'bimanual[sweep]', or write a .csv" in captured.err
    assert "runs" not in captured.out and not (tmp_path / "r.parquet").exists()


def test_a_script_without_a_main_guard_and_one_read_from_stdin_sweep_once(tmp_path):
    # A review: the README's snippet saved as a script (no `if __name__ == "__main__":`) failed
    # all its runs with BrokenProcessPool, as every spawned worker ran the script again; read
    # from standard input, every worker failed with FileNotFoundError. Workers now never run
    # the caller's script.
    import subprocess

    script = tmp_path / "study.py"
    script.write_text(
        "import bimanual\n"
        "print('script ran')\n"
        "r = bimanual.sweep('paper-rmrc', {'payload.mass_kg': [5, 10]}, max_workers=2, progress=False)\n"
        "print('failed', len(r.failed), 'runs', len(r))\n",
        encoding="utf-8",
    )
    for args, stdin in (([str(script)], None), (["-"], script.read_text(encoding="utf-8"))):
        out = subprocess.run([sys.executable, *args], input=stdin, capture_output=True, text=True,
                             timeout=120, cwd=tmp_path)
        assert out.returncode == 0, out.stderr
        assert out.stdout.count("script ran") == 1
        assert "failed 0 runs 2" in out.stdout
