"""What MCAP logging costs: whole paper-rmac runs on the Rapier engine with and without a log,
best of seven each, and the file size per simulated second.

    python benches/bench_logging.py
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import bimanual


def best(level: str, log: Path | None, n: int = 7) -> float:
    t_best = float("inf")
    for _ in range(n):
        if log is not None and log.exists():
            log.unlink()
        t = time.perf_counter()
        bimanual.run("paper-rmac", level=level, engine="rapier", log=log, progress=False)
        t_best = min(t_best, time.perf_counter() - t)
    return t_best


def main() -> None:
    with tempfile.TemporaryDirectory() as d:
        log = Path(d) / "bench.mcap"
        print(f"{'level':<14} {'no log (s)':>11} {'with log (s)':>13} {'extra':>7} {'MB per simulated s':>19}")
        for level in ("position", "velocity", "acceleration"):
            a, b = best(level, None), best(level, log)
            size = os.path.getsize(log) / 1e6 / 10.0
            print(f"{level:<14} {a:>11.3f} {b:>13.3f} {100 * (b / a - 1):>6.1f}% {size:>19.2f}")


if __name__ == "__main__":
    main()
