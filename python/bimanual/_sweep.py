"""Sweeps and Monte Carlo studies: many runs of one scenario with some keys varied, on any
``concurrent.futures`` executor (a local process pool by default, or a Dask cluster).

A study is a design (a grid of values, random draws, or both) over dotted names: scenario keys
(``"payload.mass_kg"``, ``"simulation.grasp_offset_right_mm"``, ``"payload.size_m[1]"``) and
run arguments (``"run.feedforward"``, ``"run.control_rate_hz"``). Each run sends back one row of
summary figures, never its whole :class:`RunResult`; a run that fails is a row with its error.
See ``docs/sweeps.md``.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import inspect
import itertools
import math
import multiprocessing.context
import multiprocessing.spawn
import numbers
import os
import re
import signal
import sys
import threading
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from ._core import Scenario, Simulation
from ._errors import ArgumentError, ArgumentTypeError, BimanualError, LogExistsError, ScenarioError
from ._run import _Progress, run

__all__ = [
    "sweep",
    "SweepResult",
    "Uniform",
    "LogUniform",
    "Normal",
    "Choice",
    "load_study",
    "plot_sweep",
    "FIGURES",
]

#: Most runs one sweep may have (the design is built in memory before anything runs).
MAX_RUNS = 10_000_000
#: Most entries a vector draw (``size=``) may have.
MAX_DRAW_SIZE = 1000

# ---------------------------------------------------------------------------------------------
# Random designs


@dataclass(frozen=True)
class Uniform:
    """Uniform on [low, high); ``size`` draws a vector of that many (e.g. 3 for an offset)."""

    low: float
    high: float
    size: int | None = None

    def _check(self, key: str) -> None:
        _finite(key, self.low, self.high)
        if not self.low < self.high or not math.isfinite(self.high - self.low):
            raise ArgumentError(f"params[{key!r}]: Uniform needs low < high, a finite distance apart, "
                                f"got {self.low} and {self.high}")
        _check_size(key, self.size)

    def _draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return rng.uniform(self.low, self.high, _shape(n, self.size))


@dataclass(frozen=True)
class LogUniform:
    """log-uniform on [low, high), both positive (gains, rates); ``size`` as for :class:`Uniform`."""

    low: float
    high: float
    size: int | None = None

    def _check(self, key: str) -> None:
        _finite(key, self.low, self.high)
        if not 0 < self.low < self.high:
            raise ArgumentError(f"params[{key!r}]: LogUniform needs 0 < low < high, got {self.low} and {self.high}")
        _check_size(key, self.size)

    def _draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return np.exp(rng.uniform(math.log(self.low), math.log(self.high), _shape(n, self.size)))


@dataclass(frozen=True)
class Normal:
    """Normal with mean ``mean`` and standard deviation ``std`` (≥ 0); ``size`` as for :class:`Uniform`."""

    mean: float
    std: float
    size: int | None = None

    def _check(self, key: str) -> None:
        _finite(key, self.mean, self.std)
        if self.std < 0:
            raise ArgumentError(f"params[{key!r}]: Normal needs std >= 0, got {self.std}")
        _check_size(key, self.size)

    def _draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return rng.normal(self.mean, self.std, _shape(n, self.size))


@dataclass(frozen=True)
class Choice:
    """One of ``values``, each equally likely."""

    values: Sequence[Any]

    def _check(self, key: str) -> None:
        if not isinstance(self.values, (list, tuple)) or len(self.values) == 0:
            raise ArgumentError(f"params[{key!r}]: Choice needs a non-empty list of values, got {self.values!r}")

    def _draw(self, rng: np.random.Generator, n: int) -> list[Any]:
        picks = rng.integers(0, len(self.values), n)
        return [self.values[int(i)] for i in picks]


_DISTRIBUTIONS = (Uniform, LogUniform, Normal, Choice)


def _finite(key: str, *values: Any) -> None:
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v):
            raise ArgumentError(f"params[{key!r}]: distribution parameters must be finite numbers, got {v!r}")


def _whole(v: Any) -> bool:
    """A whole number (Python or NumPy), not a bool."""
    return isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_))


def _check_size(key: str, size: int | None) -> None:
    if size is not None and (not _whole(size) or not 1 <= size <= MAX_DRAW_SIZE):
        raise ArgumentError(f"params[{key!r}]: size must be a whole number from 1 to {MAX_DRAW_SIZE}, got {size!r}")


def _shape(n: int, size: int | None) -> tuple[int, ...]:
    return (n,) if size is None else (n, int(size))


# ---------------------------------------------------------------------------------------------
# The design


#: run() arguments a sweep may vary or fix (``run.<name>`` in ``params``, or ``run_args``). The
#: sweep itself owns the others (progress, record, log, live view).
_RUN_ARGS = frozenset(inspect.signature(run).parameters) - {
    "scenario", "robot", "progress", "record", "record_rate_hz", "log", "overwrite", "live", "live_host",
    "live_port", "realtime", "log_tf_rate_hz", "log_rate_hz",
}

#: The summary figures each row holds, in column order (see ``docs/sweeps.md``).
FIGURES = (
    "max_position_error_mm", "max_position_error_x_mm", "max_position_error_y_mm", "max_position_error_z_mm",
    "mean_position_error_mm", "max_attitude_error_deg", "max_residual_mm", "max_residual_deg",
    "velocity_saturated_steps_left", "velocity_saturated_steps_right",
    "position_saturated_steps_left", "position_saturated_steps_right",
    "min_sigma_left", "min_sigma_right",
    "peak_squeeze_n", "rms_squeeze_n", "peak_internal_force_n", "rms_internal_force_n",
    "peak_internal_moment_nm", "rms_internal_moment_nm", "max_weld_error_m", "max_weld_error_rad",
    "torque_saturated_steps_left", "torque_saturated_steps_right",
    "violations", "first_violation", "samples",
)
_STATUS = ("status", "error_type", "error", "error_time_s", "wall_time_s", "log_path")


def _design(params: Mapping[str, Any], samples: int | None, seed: int) -> tuple[list[str], list[dict[str, Any]]]:
    """The design's points, in run order: the grid's product (lists, first key slowest), each
    with every random draw (the same ``samples`` draws at every grid point: common random
    numbers, so grid settings are compared on the same perturbations)."""
    if not isinstance(params, Mapping):
        raise ArgumentTypeError(f"params: expected a dict of dotted name → values or distribution, got {type(params).__name__}")
    grid: dict[str, list[Any]] = {}
    random: dict[str, Any] = {}
    for key, spec in params.items():
        if not isinstance(key, str):
            raise ArgumentTypeError(f"params: keys are dotted names (str), got {key!r}")
        if isinstance(spec, _DISTRIBUTIONS):
            spec._check(key)
            random[key] = spec
        elif isinstance(spec, (str, bytes, Mapping)) or not isinstance(spec, Iterable):
            raise ArgumentTypeError(f"params[{key!r}]: expected a list of values or a distribution "
                                    f"(Uniform, LogUniform, Normal, Choice), got {type(spec).__name__}")
        else:
            values = list(spec)
            if not values:
                raise ArgumentError(f"params[{key!r}]: an empty list of values gives no runs")
            grid[key] = [v.tolist() if isinstance(v, np.ndarray) else v for v in values]
    if random and samples is None:
        raise ArgumentError("samples: a random design needs the number of samples, e.g. samples=100")
    if samples is not None:
        if not _whole(samples) or samples < 1:
            raise ArgumentError(f"samples: expected a whole number ≥ 1, got {samples!r}")
        if not random:
            raise ArgumentError("samples: only for random designs (a distribution in params); a grid runs each point once")
    _check_overlaps(list(params))
    n_grid = math.prod(len(v) for v in grid.values())
    n_draws = int(samples) if random else 1
    if n_grid * n_draws > MAX_RUNS:
        raise ArgumentError(f"params: {n_grid * n_draws} runs, more than one sweep takes ({MAX_RUNS})")
    rng = np.random.default_rng(seed)
    draws = {k: d._draw(rng, n_draws) for k, d in random.items()}
    points = []
    for combo in itertools.product(*grid.values()):
        for s in range(n_draws):
            point = dict(zip(grid, combo))
            for k, values in draws.items():
                v = values[s]
                point[k] = v.tolist() if isinstance(v, np.ndarray) else (float(v) if isinstance(v, np.floating) else v)
            points.append(point)
    return list(params), points


def _check_overlaps(names: list[str]) -> None:
    """Two names for one value (``payload.size_m`` and ``payload.size_m[1]``) would let the
    later one win silently."""
    for a in names:
        for b in names:
            if a != b and b.startswith(a) and b[len(a)] in ".[":
                raise ArgumentError(f"params: {a!r} and {b!r} set the same value; give one of them")


def _split(point: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """A point's scenario keys and run arguments."""
    scenario_values, run_values = {}, {}
    for key, value in point.items():
        if key.startswith("run."):
            name = key[4:]
            if name not in _RUN_ARGS:
                raise ArgumentError(f"params[{key!r}]: run() has no argument {name!r} a sweep can set "
                                    f"(it takes {', '.join(sorted(_RUN_ARGS))})")
            run_values[name] = value
        else:
            scenario_values[key] = value
    return scenario_values, run_values


#: The [control] gains open loop sets to zero.
_GAINS = frozenset({"velocity_kp_per_s", "acceleration_kp_per_s2", "acceleration_kd_per_s", "null_gain",
                    "null_damping_per_s", "velocity_kp", "acceleration_kp", "acceleration_kd", "null_damping"})


def _is_run_default(name: str, value: Any) -> bool:
    """Whether ``value`` is run()'s own default for argument ``name`` (None or a bool)."""
    default = inspect.signature(run).parameters[name].default
    return (value is None and default is None) or (isinstance(default, bool) and value is default)


def _run_arg_of(key: str) -> str | None:
    """The run() argument that overrides scenario key ``key`` when given (``"level"``,
    ``"control.control_rate_hz"`` → ``control_rate_hz``, ``"simulation.feedforward"`` …), or None."""
    section, _, name = key.partition(".")
    if not name:
        return "level" if section == "level" else None
    name = name.split("[")[0]
    return name if section in ("control", "simulation") and name in _RUN_ARGS else None


def _columns(point: Mapping[str, Any]) -> dict[str, Any]:
    """A point as table columns: vectors become one column per entry (``key[0]``, ``key[1]`` …)."""
    out: dict[str, Any] = {}
    for key, value in point.items():
        if isinstance(value, (list, tuple)) and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value):
            for i, x in enumerate(value):
                out[f"{key}[{i}]"] = x
        elif isinstance(value, (Mapping, list, tuple)):
            out[key] = repr(value)
        else:
            out[key] = value
    return out


def _slug(point: Mapping[str, Any]) -> str:
    """A file-name part naming a point's values: ``payload.mass_kg=5__run.feedforward=False``."""
    def text(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:.6g}"
        if isinstance(v, (list, tuple)):
            return ",".join(text(x) for x in v)
        return str(v)

    slug = "__".join(f"{k}={text(v)}" for k, v in point.items())
    return re.sub(r"[^A-Za-z0-9._,=+-]+", "-", slug)[:160]


# ---------------------------------------------------------------------------------------------
# One run, in a worker


def _interrupt_workers(pool: cf.ProcessPoolExecutor) -> None:
    """Ctrl-C to each worker of our own pool, when only this process was signalled (SIGTERM):
    their runs then stop and close their logs as a terminal's Ctrl-C would have them do, and
    no worker outlives the sweep. (`_processes` is the pool's table of its worker processes.)"""
    processes = getattr(pool, "_processes", None) or {}
    for process in list(processes.values()):
        with contextlib.suppress(OSError, AttributeError, TypeError):
            os.kill(process.pid, signal.SIGINT)


def _run_point(task: dict[str, Any]) -> dict[str, Any]:
    """Runs one design point and returns its row (figures, or the error). Runs in a worker."""
    started = time.perf_counter()
    row: dict[str, Any] = {"run": task["index"], **task["columns"]}
    row.update(dict.fromkeys(FIGURES))
    row.update(status="ok", error_type=None, error=None, error_time_s=None, log_path=task["log"])
    try:
        with warnings.catch_warnings():
            # The parent validated the design and showed its warnings once.
            warnings.simplefilter("ignore")
            scenario = Scenario.from_string(task["text"], source=task["source"])
            result = run(scenario, progress=False, record="summary", log=task["log"],
                         overwrite=task["overwrite"], **task["run_args"])
        row.update(_figures(result))
    except BimanualError as exc:
        row.update(status="failed", error_type=type(exc).__name__, error=str(exc),
                   error_time_s=getattr(exc, "time_s", None))
    except (MemoryError, OverflowError, ValueError, TypeError, OSError) as exc:  # never the end of a sweep
        row.update(status="failed", error_type=type(exc).__name__, error=str(exc))
    row["wall_time_s"] = time.perf_counter() - started
    return row


def _figures(result: Any) -> dict[str, Any]:
    s = result.summary()
    ex, ey, ez = s.max_position_error_mm
    out: dict[str, Any] = {
        "max_position_error_mm": math.sqrt(ex * ex + ey * ey + ez * ez),
        "max_position_error_x_mm": ex, "max_position_error_y_mm": ey, "max_position_error_z_mm": ez,
        "mean_position_error_mm": s.mean_position_error_mm, "max_attitude_error_deg": s.max_attitude_error_deg,
        "max_residual_mm": s.max_residual_mm, "max_residual_deg": s.max_residual_deg,
        "samples": s.samples, "violations": len(s.violations),
        "first_violation": s.violations[0]["message"] if s.violations else None,
    }
    for i, side in enumerate(("left", "right")):
        out[f"velocity_saturated_steps_{side}"] = s.velocity_saturated_steps[i]
        out[f"position_saturated_steps_{side}"] = s.position_saturated_steps[i]
        out[f"min_sigma_{side}"] = s.min_sigma[i]
    if s.internal is not None:
        for key, value in s.internal.items():
            if key == "torque_saturated_steps":
                out["torque_saturated_steps_left"], out["torque_saturated_steps_right"] = value
            elif key in FIGURES:
                out[key] = value
    return out


# ---------------------------------------------------------------------------------------------
# The table


class SweepResult:
    """The rows of a sweep, one per run in design order: the varied parameters (vectors as one
    column per entry), the summary figures (:data:`FIGURES`, None where a run failed or the
    engine has no physics) and the run's ``status`` (``"ok"``, ``"failed"``,
    ``"interrupted"``), ``error_type``, ``error``, ``error_time_s``, ``wall_time_s`` and
    ``log_path``.

    ``interrupted`` is True when Ctrl-C stopped the sweep: the rows are those that finished, and
    a row with ``status="interrupted"`` (and its ``log_path``) for each run it stopped midway.
    """

    #: The summary figures of each row, in column order.
    FIGURES = FIGURES

    def __init__(self, rows: list[dict[str, Any]], params: list[str], *, runs: int, interrupted: bool,
                 wall_time_s: float, engine: str | None, level: str | None):
        self.rows = sorted(rows, key=lambda r: r["run"])
        self.params = params
        self.runs = runs
        self.interrupted = interrupted
        self.wall_time_s = wall_time_s
        self.engine = engine
        self.level = level
        # With no rows (an interrupted sweep's), the header still names the parameters.
        names: list[str] = ["run"] + ([] if self.rows else list(params))
        for row in self.rows:
            for key in row:
                if key not in names and key not in FIGURES and key not in _STATUS:
                    names.append(key)
        self.columns: list[str] = names + list(FIGURES) + list(_STATUS)

    def __len__(self) -> int:
        return len(self.rows)

    def __iter__(self):
        return iter(self.rows)

    @property
    def failed(self) -> list[dict[str, Any]]:
        """The rows of runs that raised (their ``error_type`` and ``error`` say why), not those
        an interruption stopped."""
        return [r for r in self.rows if r["status"] == "failed"]

    def __getitem__(self, index: int) -> dict[str, Any]:
        """Row ``index`` (in design order, as iteration gives them)."""
        return self.rows[index]

    def column(self, name: str) -> np.ndarray:
        """One column as a NumPy array (float, NaN for None, where the column is numeric)."""
        if name not in self.columns:
            raise ArgumentError(f"name: the table has no column {name!r} (it has {', '.join(self.columns)})")
        values = [r.get(name) for r in self.rows]
        try:
            return np.array([np.nan if v is None else v for v in values], dtype=float)
        except (TypeError, ValueError):
            return np.array(values, dtype=object)

    def to_pandas(self):
        """The table as a ``pandas.DataFrame`` (``pip install pandas``)."""
        try:
            import pandas as pd
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError("to_pandas needs pandas: pip install 'bimanual[sweep]'") from exc
        return pd.DataFrame([{c: r.get(c) for c in self.columns} for r in self.rows], columns=self.columns)

    def to_csv(self, path: str | os.PathLike[str]) -> Path:
        """Writes the table as CSV (no pandas needed); returns the path."""
        import csv

        path = Path(path)
        with open(path, "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=self.columns)
            w.writeheader()
            for r in self.rows:
                w.writerow({c: "" if r.get(c) is None else r.get(c) for c in self.columns})
        return path

    def to_parquet(self, path: str | os.PathLike[str]) -> Path:
        """Writes the table as Parquet (``pip install 'bimanual[sweep]'``: pandas and pyarrow)."""
        path = Path(path)
        self.to_pandas().to_parquet(path, index=False)
        return path

    def plot(self, value: str, x: str, y: str | None = None, *, by: str | None = None, ax: Any = None):
        """Draws ``value`` against one parameter (a line per ``by`` value) or two (a heat map);
        see :func:`plot_sweep`."""
        return plot_sweep(self, value, x, y, by=by, ax=ax)

    def __repr__(self) -> str:
        failed = len(self.failed)
        stop = ", interrupted" if self.interrupted else ""
        return (f"SweepResult(runs={len(self)}/{self.runs}, failed={failed}, engine={self.engine!r}, "
                f"level={self.level!r}, params={self.params}, wall_time_s={self.wall_time_s:.3f}{stop})")


# ---------------------------------------------------------------------------------------------
# Executors


class _Serial(cf.Executor):
    """Runs each task when it is submitted, in this process."""

    def submit(self, fn, /, *args, **kwargs):
        future: cf.Future = cf.Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as exc:
            if isinstance(exc, KeyboardInterrupt):
                raise
            future.set_exception(exc)
        return future


_SPAWN_LOCK = threading.Lock()
_spawning = 0


def _without_main(name: str) -> dict[str, Any]:
    """multiprocessing's preparation data for a spawned process, less the caller's main module."""
    data = _spawn_preparation_data(name)
    data.pop("init_main_from_name", None)
    data.pop("init_main_from_path", None)
    return data


_spawn_preparation_data = multiprocessing.spawn.get_preparation_data


@contextlib.contextmanager
def _main_script_not_rerun():
    """While a worker is spawned, its preparation data leaves out the caller's main module, so
    the worker does not run the caller's script again (spawn re-imports it so that functions
    defined there unpickle; a worker here only needs ``bimanual._sweep``). A review found a
    script without ``if __name__ == "__main__":`` failing every run with BrokenProcessPool,
    and a script read from standard input failing with FileNotFoundError. The main module
    itself is not touched (a second review: hiding its ``__file__`` raced with other
    threads); sweeps started from several threads share the one replacement."""
    global _spawning
    with _SPAWN_LOCK:
        if _spawning == 0:
            multiprocessing.spawn.get_preparation_data = _without_main
        _spawning += 1
    try:
        yield
    finally:
        with _SPAWN_LOCK:
            _spawning -= 1
            if _spawning == 0:
                multiprocessing.spawn.get_preparation_data = _spawn_preparation_data


class _QuietStart(multiprocessing.context.SpawnProcess):
    """A spawned worker started with Ctrl-C ignored: one still importing bimanual when Ctrl-C
    comes (a terminal's, or `_interrupt_workers`) would print a KeyboardInterrupt traceback from
    the middle of its imports. An ignored SIGINT survives exec, and Python then leaves it
    ignored; `_worker_takes_ctrl_c` takes it back once the worker is up. The caller's main
    script is not run again in the worker (`_main_script_not_rerun`)."""

    def start(self) -> None:
        with _main_script_not_rerun():
            if threading.current_thread() is not threading.main_thread():
                return super().start()  # only the main thread may touch signal handlers
            previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
            try:
                super().start()
            finally:
                signal.signal(signal.SIGINT, previous)


class _QuietSpawn(multiprocessing.context.SpawnContext):
    Process = _QuietStart


def _worker_takes_ctrl_c() -> None:
    """A worker's initializer: Ctrl-C interrupts its runs again (they then close their logs)."""
    signal.signal(signal.SIGINT, signal.default_int_handler)


def _executor(executor: Any, max_workers: int | None) -> tuple[cf.Executor, int, Any]:
    """(executor, how many runs go at once, what to close afterwards or None)."""
    workers = max_workers or os.cpu_count() or 1
    if executor is None or executor == "process":
        # spawn, not fork: a forked child of a process with threads (a log writer, a live view)
        # can inherit a held lock.
        pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=_QuietSpawn(),
                                      initializer=_worker_takes_ctrl_c)
        return pool, workers, pool
    if executor == "serial":
        return _Serial(), 1, None
    if isinstance(executor, str) and executor.startswith(("dask://", "tcp://", "tls://")):
        try:
            from dask.distributed import Client
        except ImportError as exc:
            raise ImportError("a Dask executor needs dask.distributed: pip install 'bimanual[sweep]'") from exc
        address = "tcp://" + executor[len("dask://"):] if executor.startswith("dask://") else executor
        if address.partition("://")[2].strip() in ("", ":"):
            raise ArgumentError(f"executor: {executor!r} names no scheduler; expected dask://host:port")
        try:
            client = Client(address, timeout="20s")
        except (OSError, ValueError, TimeoutError) as exc:
            raise ArgumentError(f"executor: cannot reach the Dask scheduler at {address}: {exc}") from None
        return client.get_executor(pure=False), max(1, sum(client.nthreads().values())), client
    if hasattr(executor, "get_executor") and hasattr(executor, "nthreads"):  # a dask Client
        return executor.get_executor(pure=False), max(1, sum(executor.nthreads().values())), None
    if isinstance(executor, cf.Executor):
        n = getattr(executor, "_max_workers", None) or workers
        return executor, int(n), None
    if isinstance(executor, str):
        raise ArgumentError(f"executor: expected 'process', 'serial' or 'dask://host:port', got {executor!r}")
    raise ArgumentTypeError("executor: expected None (a local process pool), 'serial', 'dask://host:port', "
                            f"a dask.distributed.Client or a concurrent.futures.Executor, got {type(executor).__name__}")


# ---------------------------------------------------------------------------------------------
# sweep()


def sweep(
    scenario: str | os.PathLike[str] | Scenario,
    params: Mapping[str, Any],
    *,
    samples: int | None = None,
    engine: str | None = None,
    level: str | None = None,
    seed: int = 0,
    executor: Any = None,
    max_workers: int | None = None,
    run_args: Mapping[str, Any] | None = None,
    log_dir: str | os.PathLike[str] | None = None,
    overwrite: bool = False,
    progress: bool = True,
) -> SweepResult:
    """Runs ``scenario`` once per point of a design and returns one row of figures per run.

    Args:
        scenario: a built-in name, a TOML path or a :class:`Scenario`.
        params: dotted name → a list of values (a grid: every combination runs) or a
            distribution (:class:`Uniform`, :class:`LogUniform`, :class:`Normal`,
            :class:`Choice`; ``samples`` draws, the same draws at every grid point). Names are
            scenario keys (``"payload.mass_kg"``, ``"control.velocity_kp_per_s"``,
            ``"simulation.grasp_offset_right_mm"``, ``"payload.size_m[1]"``) or run arguments
            (``"run.feedforward"``, ``"run.control_rate_hz"``, ``"run.level"``).
        samples: how many random draws (random designs only).
        engine: ``"kinematic"`` (default) or ``"rapier"``, as for :func:`bimanual.run`.
        level: as for :func:`bimanual.run`; default: the scenario's own (at each point, so a
            varied ``"level"`` key is run at the level it names).
        seed: seeds the random draws: the same seed gives the same design, on any executor.
        executor: where the runs go: None (a local process pool, ``max_workers`` processes,
            default all cores), ``"serial"`` (this process), ``"dask://host:port"`` (a Dask
            scheduler), a ``dask.distributed.Client``, or any ``concurrent.futures.Executor``
            (e.g. ``client.get_executor()``). Workers must have ``bimanual`` installed and read
            the same scenario and URDF paths.
        run_args: :func:`bimanual.run` arguments fixed for every run (e.g.
            ``{"feedforward": False}``). Runs are not strict by default (``strict=False``):
            health violations are counted in the row rather than ending the run.
        log_dir: write each run's MCAP log into this folder, named by its index and parameters
            (``run00003_payload.mass_kg=20.mcap``); existing files are an error unless
            ``overwrite``.
        progress: a progress bar counting runs (on a terminal or in a notebook).

    Returns:
        A :class:`SweepResult` (``to_pandas()``, ``to_csv()``, ``to_parquet()``, ``plot()``). A
        run that fails is a row with ``status="failed"`` and its error. Ctrl-C cancels the runs
        not started, waits for those running, and returns what finished (``interrupted=True``).

    Raises:
        ScenarioError: before any run starts, a design with an unknown or misspelt key, or a
            value of the wrong type or out of range at any point of the design.
        ArgumentError: before any run starts, an unknown run argument or a bad one.
        ArgumentTypeError: before any run starts, an argument of the wrong type.
    """
    if not isinstance(scenario, Scenario):
        if not isinstance(scenario, (str, os.PathLike)):
            raise ArgumentTypeError(f"scenario: expected a name, a path or a Scenario, got {type(scenario).__name__}")
        scenario = Scenario.load(scenario)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ArgumentError(f"seed: expected a whole number ≥ 0, got {seed!r}")
    if max_workers is not None and (not _whole(max_workers) or max_workers < 1):
        raise ArgumentError(f"max_workers: expected a whole number ≥ 1, got {max_workers!r}")
    if max_workers is not None:
        max_workers = int(max_workers)
    if run_args is not None and not isinstance(run_args, Mapping):
        raise ArgumentTypeError(f"run_args: expected a dict of run() arguments, got {type(run_args).__name__}")
    for flag, value in (("overwrite", overwrite), ("progress", progress)):
        if not isinstance(value, (bool, np.bool_)):
            raise ArgumentTypeError(f"{flag}: expected True or False, got {type(value).__name__}")
    if engine is not None and not isinstance(engine, str):
        raise ArgumentTypeError(f"engine: expected 'kinematic' or 'rapier', got {type(engine).__name__}")
    if log_dir is not None and not isinstance(log_dir, (str, os.PathLike)):
        raise ArgumentTypeError(f"log_dir: expected a folder path, got {type(log_dir).__name__}")
    if overwrite and log_dir is None:
        raise ArgumentError("overwrite applies to the runs' log files: give log_dir as well")
    fixed = dict(run_args or {})
    for name in fixed:
        if name not in _RUN_ARGS:
            raise ArgumentError(f"run_args: run() has no argument {name!r} a sweep can set "
                                f"(it takes {', '.join(sorted(_RUN_ARGS))})")
    # An argument at run()'s own default (None: the scenario's; open_loop=False) sets nothing, so
    # it overrides nothing (a review: control_rate_hz=None was refused beside a varied rate).
    # strict is the exception: a sweep's default is False, run()'s True.
    fixed = {k: v for k, v in fixed.items()
             if k == "strict" or not _is_run_default(k, v)}
    # Each setting from one place only: the same run() argument given twice, or a varied
    # scenario key that a fixed run() argument would override, is refused (a review: the
    # override won silently while the table showed the varied values).
    for name, value in (("engine", engine), ("level", level)):
        if value is not None and name in fixed:
            raise ArgumentError(f"{name}: given as {name}={value!r} and in run_args ({fixed[name]!r}); give it once")
        if value is not None:
            fixed[name] = value

    names, points = _design(params, samples, seed)
    for key in names:
        if key.startswith("run."):
            if key[4:] in fixed:
                raise ArgumentError(f"params[{key!r}]: also fixed ({key[4:]}={fixed[key[4:]]!r}); vary it or fix it, not both")
            continue
        if key.startswith("control.") and key.split("[")[0][8:] in _GAINS and (fixed.get("open_loop") or "run.open_loop" in names):
            where = "run.open_loop in params" if "run.open_loop" in names else "open_loop=True"
            raise ArgumentError(f"params[{key!r}]: {where} sets every gain to zero, which overrides it; "
                                "vary one of them")
        arg = _run_arg_of(key)
        if arg is not None and (arg in fixed or f"run.{arg}" in names):
            where = f"run.{arg} in params" if f"run.{arg}" in names else f"{arg}={fixed[arg]!r}"
            raise ArgumentError(f"params[{key!r}]: the run() argument {where} overrides it at every point; "
                                f"vary one of them")
    fixed.setdefault("strict", False)
    if "run.engine" not in names:
        fixed.setdefault("engine", "kinematic")
    log_folder = None if log_dir is None else Path(log_dir)
    if log_folder is not None and not log_folder.is_dir():
        why = "is not a folder" if log_folder.exists() else "does not exist (create it first)"
        raise ArgumentError(f"log_dir: {str(log_folder)!r} {why}")

    # Every point is checked here, before anything runs: one message per mistake, naming the point.
    tasks = []
    texts: dict[tuple, tuple[str, str, str | None]] = {}
    for index, point in enumerate(points):
        scenario_values, run_values = _split(point)
        key = repr(sorted(scenario_values.items()))
        if key not in texts:
            try:
                varied = scenario.with_values(scenario_values) if scenario_values else scenario
            except BimanualError as exc:
                raise type(exc)(f"run {index} of the design ({_describe(point)}): {exc}") from None
            texts[key] = (varied.text, varied.source, varied.default_level)
        text, source, default_level = texts[key]
        log = None
        if log_folder is not None:
            log = str(log_folder / f"run{index:05d}_{_slug(point)}.mcap")
            if Path(log).exists() and not overwrite:
                raise LogExistsError(f"log_dir: {log!r} exists (pass overwrite=True, or --overwrite to bimanual sweep, to replace it)")
        args = {**fixed, **run_values}
        if "level" not in args:
            # The varied scenario's own level (its "level" key may be what the design varies).
            args["level"] = default_level or "position"
        tasks.append({"index": index, "columns": _columns(point), "text": text, "source": source,
                      "run_args": args, "log": log, "overwrite": overwrite})
    _check_run_args(tasks)

    started = time.perf_counter()
    pool, workers, owned = _executor(executor, max_workers)
    # How many runs are in flight: a process pool's queued calls cannot be cancelled, so it
    # gets exactly one per worker (Ctrl-C then leaves nothing queued); Dask and others twice
    # that, to keep workers busy between results. A million-run design is never a million
    # queued futures.
    window = workers if isinstance(pool, cf.ProcessPoolExecutor) else 2 * workers
    rows: list[dict[str, Any]] = []
    bar = _Progress(len(tasks), f"sweep {scenario.name}", progress, unit="run")
    interrupted = False
    pending: dict[cf.Future, dict[str, Any]] = {}
    queue = iter(tasks)

    def submit(count: int) -> None:
        nonlocal pool, owned
        for task in itertools.islice(queue, count):
            try:
                try:
                    pending[pool.submit(_run_point, task)] = task
                except cf.BrokenExecutor:
                    # A worker died (killed, out of memory): the runs it took down are failed
                    # rows already; a pool of our own starts again and takes this run.
                    if not (pool is owned and isinstance(pool, cf.ProcessPoolExecutor)):
                        raise
                    pool.shutdown(wait=False, cancel_futures=True)
                    pool, _, owned = _executor(executor, max_workers)
                    pending[pool.submit(_run_point, task)] = task
            except cf.BrokenExecutor as exc:
                rows.append(_failed_row(task, exc, "the executor is broken"))
                bar.update(1)
            except RuntimeError as exc:
                if not rows and not pending:
                    raise ArgumentError(f"executor: it refuses work ({exc}); is it shut down?") from None
                rows.append(_failed_row(task, exc, "the executor refused the run"))
                bar.update(1)

    try:
        submit(window)
        while pending:
            done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
            for future in done:
                task = pending.pop(future)
                if not future.cancelled() and isinstance(future.exception(), KeyboardInterrupt):
                    rows.append(_interrupted_row(task))  # the worker took the Ctrl-C first
                    raise KeyboardInterrupt
                rows.append(_row_of(future, task))
                bar.update(1)
            submit(len(done))
    except KeyboardInterrupt as exc:
        interrupted = True
        for future in pending:
            future.cancel()
        if getattr(exc, "interrupt_workers", False) and pool is owned and isinstance(pool, cf.ProcessPoolExecutor):
            _interrupt_workers(pool)
        # What is running finishes (a terminal's Ctrl-C has already interrupted local workers,
        # whose runs close their logs); a second Ctrl-C stops waiting. Dask runs are not
        # waited for.
        running = [f for f in pending if not f.cancelled()]
        if not _is_dask(pool):
            try:
                cf.wait(running)
            except KeyboardInterrupt:
                pass  # a second Ctrl-C: stop waiting, keep the rows that finished
        for future in running:
            if not future.done() or future.cancelled():
                continue
            if isinstance(future.exception(), KeyboardInterrupt):
                rows.append(_interrupted_row(pending[future]))
            else:
                rows.append(_row_of(future, pending[future]))
    finally:
        bar.close()
        if owned is not None:
            if isinstance(owned, cf.Executor):
                owned.shutdown(wait=not interrupted, cancel_futures=True)
            else:
                owned.close()
    if interrupted:
        finished = sum(r["status"] != "interrupted" for r in rows)
        print(f"bimanual: sweep interrupted; {finished} of {len(tasks)} runs finished", file=sys.stderr)
    def common(name: str) -> str | None:
        values = {t["run_args"][name] for t in tasks}
        return values.pop() if len(values) == 1 else None

    return SweepResult(rows, names, runs=len(tasks), interrupted=interrupted,
                       wall_time_s=time.perf_counter() - started, engine=common("engine"), level=common("level"))


def _describe(point: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in point.items())


#: Most distinct combinations of run() arguments set up before a sweep starts.
MAX_RUN_ARG_CHECKS = 32


def _check_run_args(tasks: list[dict[str, Any]]) -> None:
    """Sets up (does not step) the first run of each distinct combination of run() arguments
    (up to :data:`MAX_RUN_ARG_CHECKS` of them), so a bad run argument fails before any run."""
    seen: set[str] = set()
    for task in tasks:
        key = repr(sorted(task["run_args"].items()))
        if key in seen:
            continue
        if len(seen) == MAX_RUN_ARG_CHECKS:
            break
        seen.add(key)
        scenario = Scenario.from_string(task["text"], source=task["source"])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                Simulation(None, scenario, **task["run_args"])
            except BimanualError as exc:
                # Only argument mistakes stop the sweep; a run that cannot start is that run's row.
                if isinstance(exc, (ArgumentError, ArgumentTypeError)) and not isinstance(exc, ScenarioError):
                    raise type(exc)(f"run {task['index']} of the design: {exc}") from None


def _is_dask(pool: Any) -> bool:
    return type(pool).__module__.startswith("distributed")


def _row_of(future: cf.Future, task: Mapping[str, Any]) -> dict[str, Any]:
    """The row a finished future holds; a worker that died (a killed process, a broken pool)
    is a failed row too, naming what happened."""
    exc = future.exception()
    if exc is None:
        return future.result()
    if isinstance(exc, KeyboardInterrupt):
        raise exc
    return _failed_row(task, exc, "the worker failed")


def _interrupted_row(task: Mapping[str, Any]) -> dict[str, Any]:
    """The row of a run an interruption stopped midway: where its log is (a review: those logs,
    closed at their final names, had no row pointing at them)."""
    row = _failed_row(task, KeyboardInterrupt(), "interrupted")
    row.update(status="interrupted", error="interrupted (Ctrl-C or SIGTERM) before the end")
    return row


def _failed_row(task: Mapping[str, Any], exc: BaseException, what: str) -> dict[str, Any]:
    row: dict[str, Any] = {"run": task["index"], **task["columns"], **dict.fromkeys(FIGURES)}
    row.update(status="failed", error_type=type(exc).__name__, error=f"{what}: {exc}",
               error_time_s=None, wall_time_s=None, log_path=task["log"])
    return row


# ---------------------------------------------------------------------------------------------
# Study files and plots


def load_study(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Reads a study file (TOML, see ``docs/sweeps.md``) into :func:`sweep` keyword arguments.

    ``scenario`` (a built-in name or a path relative to the file), ``engine``, ``level``,
    ``seed``, ``samples``, ``[run]`` (fixed run arguments), ``[grid]`` (dotted name → list) and
    ``[random]`` (dotted name → ``{uniform = [low, high]}``, ``{log_uniform = [low, high]}``,
    ``{normal = [mean, std]}`` or ``{choice = [...]}``, each with an optional ``size``).
    """
    try:
        import tomllib
    except ImportError:  # Python 3.10
        import tomli as tomllib  # type: ignore[no-redef]
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: {exc}") from None
    for table in ("run", "grid", "random"):
        if not isinstance(data.get(table, {}), dict):
            raise ScenarioError(f"{path}: {table}: expected a table ([{table}]), got {data[table]!r}")
    known = {"scenario", "engine", "level", "seed", "samples", "run", "grid", "random"}
    for key in data:
        if key not in known:
            raise ScenarioError(f"{path}: {key}: unknown key (a study has {', '.join(sorted(known))})")
    if "scenario" not in data:
        raise ScenarioError(f"{path}: scenario: missing (a built-in name or a scenario file)")
    name = data["scenario"]
    if not isinstance(name, str):
        raise ScenarioError(f"{path}: scenario: expected a name or a path, got {name!r}")
    if name not in Scenario.builtin_names():
        name = str((path.parent / name).resolve())
    params: dict[str, Any] = {}
    for key, values in data.get("grid", {}).items():
        if not isinstance(values, list):
            # An unquoted dotted key (payload.mass_kg = [...]) is a TOML table: say so.
            hint = ""
            if isinstance(values, dict) and values:
                inner = next(iter(values))
                hint = f" (for the key {key}.{inner}, quote it: '{key}.{inner}' = [...])"
            raise ScenarioError(f"{path}: grid.{key}: expected a list of values{hint}")
        params[key] = values
    kinds = {"uniform": Uniform, "log_uniform": LogUniform, "normal": Normal}
    for key, spec in data.get("random", {}).items():
        if not isinstance(spec, dict) or len(set(spec) - {"size"}) != 1:
            raise ScenarioError(f"{path}: random.{key}: expected one of {{uniform = [low, high]}}, "
                                "{log_uniform = [low, high]}, {normal = [mean, std]}, {choice = [...]}, with an optional size")
        (kind,) = set(spec) - {"size"}
        args = spec[kind]
        if kind == "choice" and isinstance(args, list):
            params[key] = Choice(args)
        elif kind in kinds and isinstance(args, list) and len(args) == 2:
            params[key] = kinds[kind](args[0], args[1], spec.get("size"))
        else:
            raise ScenarioError(f"{path}: random.{key}: {kind} = {args!r}: expected uniform, log_uniform or normal "
                                "with two numbers, or choice with a list")
        if "size" in spec and kind == "choice":
            raise ScenarioError(f"{path}: random.{key}: choice takes no size")
    for key in set(data.get("grid", {})) & set(data.get("random", {})):
        raise ScenarioError(f"{path}: {key}: in both [grid] and [random]")
    out: dict[str, Any] = {"scenario": name, "params": params, "run_args": data.get("run", {})}
    for key in ("engine", "level", "seed", "samples"):
        if key in data:
            out[key] = data[key]
    return out


def plot_sweep(table: Any, value: str, x: str, y: str | None = None, *, by: str | None = None, ax: Any = None):
    """Draws a figure of a sweep: ``value`` (a column, e.g. ``"peak_squeeze_n"``) against
    parameter ``x`` as lines (the mean over repeated points, with their range shaded; one line
    per value of ``by``), or against ``x`` and ``y`` as a heat map of the mean (a scatter
    coloured by value when the points are not on a grid). ``table`` is a :class:`SweepResult`,
    a ``pandas.DataFrame``, or the path of a ``.parquet`` or ``.csv`` table. Failed runs are left
    out. Returns the matplotlib Axes.
    """
    import matplotlib.pyplot as plt

    frame = _frame(table)
    for name in (value, x, y, by):
        if name is not None and name not in frame.columns:
            raise ArgumentError(f"{name!r}: the table has no such column (it has {', '.join(map(str, frame.columns))})")
    if y is not None and y == x:
        raise ArgumentError(f"y: the same column as x ({x!r}); a heat map needs two parameters")
    if "status" in frame.columns:
        frame = frame[frame["status"] == "ok"]
    if frame.empty:
        raise ArgumentError("table: no run succeeded, so there is nothing to draw")
    import pandas as pd

    for name in (value, x, y):
        # Empty in every row (a kinematic sweep's wrenches; a CSV reads them as NaN, Parquet as
        # None): said, not drawn as an empty figure.
        if name is not None and frame[name].isna().all():
            physics = FIGURES[FIGURES.index("peak_squeeze_n"):FIGURES.index("violations")]
            why = " (a physics figure: the kinematic engine has none)" if name in physics else ""
            raise ArgumentError(f"{name!r}: no run has a value of it{why}")
    if not pd.api.types.is_numeric_dtype(frame[value]):
        raise ArgumentError(f"value: {value!r} is not a numeric column (its values are like {frame[value].iloc[0]!r})")
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 4.4))
    if y is None:
        groups = [(None, frame)] if by is None else list(frame.groupby(by, sort=True))
        for label, part in groups:
            stats = part.groupby(x, sort=True)[value].agg(["mean", "min", "max"])
            line, = ax.plot(stats.index, stats["mean"], marker="o", label=None if by is None else f"{by} = {label}")
            if (stats["max"] > stats["min"]).any():
                ax.fill_between(stats.index, stats["min"], stats["max"], color=line.get_color(), alpha=0.2)
        if by is not None:
            ax.legend()
        ax.set_xlabel(x)
        ax.set_ylabel(value)
    else:
        xs, ys = np.unique(frame[x]), np.unique(frame[y])
        if len(xs) * len(ys) <= 4 * len(frame) and len(xs) <= 50 and len(ys) <= 50:
            grid = frame.pivot_table(index=y, columns=x, values=value, aggfunc="mean")
            image = ax.imshow(grid.to_numpy(dtype=float), origin="lower", aspect="auto", cmap="viridis")
            ax.set_xticks(range(len(grid.columns)), [f"{v:g}" if isinstance(v, float) else str(v) for v in grid.columns])
            ax.set_yticks(range(len(grid.index)), [f"{v:g}" if isinstance(v, float) else str(v) for v in grid.index])
            if grid.size <= 100:  # small grids: the numbers in the cells
                values = grid.to_numpy(dtype=float)
                middle = np.nanmean(values)
                for (i, j), v in np.ndenumerate(values):
                    if np.isfinite(v):
                        ax.text(j, i, f"{v:.3g}", ha="center", va="center", fontsize=8,
                                color="white" if v < middle else "black")
        else:
            image = ax.scatter(frame[x], frame[y], c=frame[value], cmap="viridis", s=16)
        ax.figure.colorbar(image, ax=ax, label=value)
        ax.set_xlabel(x)
        ax.set_ylabel(y)
    return ax


def _frame(table: Any):
    import pandas as pd

    if isinstance(table, SweepResult):
        return table.to_pandas()
    if isinstance(table, pd.DataFrame):
        return table
    path = Path(table)
    if path.suffix not in (".parquet", ".csv"):
        raise ArgumentError(f"table: expected a SweepResult, a DataFrame or a .parquet/.csv path, got {str(table)!r}")
    if not path.is_file():
        raise ArgumentError(f"table: {str(path)!r} is not a file")
    try:
        return pd.read_parquet(path) if path.suffix == ".parquet" else pd.read_csv(path)
    except (OSError, ValueError) as exc:  # pyarrow's and pandas' errors for damaged files are ValueErrors
        raise ArgumentError(f"table: cannot read {str(path)!r}: {exc}") from None
