"""What logging costs: CPU time (all threads: the run and the log writer) and wall time of a run
without a log, with one at the default rates, with every group at full rate, with reduced rates
and with a live view nobody watches; bytes per
simulated second; and how long ``read_log`` takes on 10 s and 120 s logs.

    python benches/bench_logging.py                 # this build
    python benches/bench_logging.py --seconds 20    # shorter runs

Every mode runs once per round, ``--repeat`` rounds one after another (so that a slow spell of a
shared machine falls on every mode); every figure is the mode's best round, and the overheads
are ratios against the run without a log in the same invocation, the CPU one also as the median
of the rounds' own ratios ("median"). Run it with an older install's
interpreter to compare releases (options the older one lacks are skipped)."""

from __future__ import annotations

import argparse
import inspect
import os
import tempfile
import time
from pathlib import Path

import bimanual
from bimanual.logs import read_log

LOW_RATES = {"joints": 100, "wrenches": 100, "payload": 100, "tf": 10}
# Every group but the 3D view at the control rate (until 2026-12-25 the default logged the payload
# topics at full rate too; the default now: joints and wrenches at full rate, payload 100 Hz).
FULL_RATES = {"joints": None, "wrenches": None, "payload": None, "tf": 50}


def scenario(seconds: float) -> bimanual.Scenario:
    text = bimanual.Scenario.load("paper-rmac").text.replace("duration_s = 10.0", f"duration_s = {seconds}")
    return bimanual.Scenario.from_string(text)


def timed(fn, repeat: int) -> tuple[float, float, float]:
    """Best (CPU s, user CPU s, wall s) of ``repeat`` calls. CPU is the whole process, every
    thread, user and system (the kernel's share of writing the file is system time); user CPU
    is the user-space part alone."""
    best_cpu = best_user = best_wall = float("inf")
    for _ in range(repeat):
        u0, c0, w0 = os.times().user, time.process_time(), time.perf_counter()
        fn()
        best_cpu = min(best_cpu, time.process_time() - c0)
        best_user = min(best_user, os.times().user - u0)
        best_wall = min(best_wall, time.perf_counter() - w0)
    return best_cpu, best_user, best_wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="simulated seconds per run (default 60)")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--engine", choices=("kinematic", "rapier"), action="append",
                    help="only this engine (repeatable; default both)")
    args = ap.parse_args()
    params = inspect.signature(bimanual.run).parameters
    new = "log_rate_hz" in params and "live" in params
    sc = scenario(args.seconds)
    # The logs are hundreds of MB; they go when the benchmark ends, however it ends.
    with tempfile.TemporaryDirectory(prefix="bimanual-bench-log-") as tmp:
        bench(args, sc, new, params, Path(tmp))


def bench(args, sc, new, params, tmp: Path) -> None:
    print(f"bimanual {bimanual.__version__}, {args.seconds:g} s simulated (paper-rmac motion), "
          f"best of {args.repeat} interleaved rounds")
    print(f"{'engine':<10} {'logging':<22} {'CPU s':>7} {'wall s':>7} {'CPU +%':>7} {'median':>7} {'user +%':>7} "
          f"{'wall +%':>7} {'kB/sim-s':>9}")
    for engine in args.engine or ("kinematic", "rapier"):
        base = dict(level="acceleration", engine=engine, record="summary", progress=False)
        modes = [("none", {})]
        modes.append(("file, default rates", {"log": tmp / "default.mcap"}))
        if new:
            modes.append(("file, all at full rate", {"log": tmp / "full.mcap", "log_rate_hz": FULL_RATES}))
            modes.append(("file, 100 Hz / tf 10", {"log": tmp / "low.mcap", "log_rate_hz": LOW_RATES}))
        if "log_compression" in params:
            modes.append(("file, default, lz4", {"log": tmp / "lz4.mcap", "log_compression": "lz4"}))
            modes.append(("file, default, none", {"log": tmp / "none.mcap", "log_compression": "none"}))
        if new:
            modes.append(("live, nobody watching", {"live": True, "live_port": 0}))
            modes.append(("file + live", {"log": tmp / "both.mcap", "live": True, "live_port": 0}))
        # Every mode once per round, the rounds one after another, so that a slow spell of a
        # shared machine falls on all of them; each figure is the mode's best round, and the
        # CPU overhead is also given as the median of the rounds' own ratios.
        rounds: dict[str, list[tuple[float, float, float]]] = {name: [] for name, _ in modes}
        for _ in range(args.repeat):
            for name, extra in modes:
                def go(extra=extra):
                    bimanual.run(sc, overwrite=True, **base, **extra) if "log" in extra else bimanual.run(sc, **base, **extra)
                rounds[name].append(timed(go, 1))
        ref = tuple(min(r[i] for r in rounds["none"]) for i in range(3))
        for name, extra in modes:
            cpu, user, wall = (min(r[i] for r in rounds[name]) for i in range(3))
            paired = sorted(r[0] / b[0] for r, b in zip(rounds[name], rounds["none"]))
            median = 100 * (paired[len(paired) // 2] - 1)
            size = os.path.getsize(extra["log"]) / 1e3 / args.seconds if "log" in extra else float("nan")
            print(f"{engine:<10} {name:<22} {cpu:>7.2f} {wall:>7.2f} {100 * (cpu / ref[0] - 1):>7.1f} "
                  f"{median:>7.1f} {100 * (user / ref[1] - 1):>7.1f} {100 * (wall / ref[2] - 1):>7.1f} {size:>9.1f}")
    print()
    print(f"{'read_log':<28} {'MB':>6} {'s':>7}")
    for seconds in (10.0, 120.0):
        path = tmp / f"read{seconds:g}.mcap"
        bimanual.run(scenario(seconds), level="acceleration", engine="rapier", record="summary", progress=False,
                     log=path, overwrite=True)
        _, _, wall = timed(lambda path=path: read_log(path), args.repeat)
        print(f"{f'rapier, {seconds:g} s simulated':<28} {os.path.getsize(path) / 1e6:>6.2f} {wall:>7.2f}")


if __name__ == "__main__":
    main()
