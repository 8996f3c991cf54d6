"""Soak benchmark (not a test): one simulated hour on the Rapier engine at 1 kHz with an MCAP
log, keeping only the summary in memory. Prints resident memory (RSS) over time, wall and CPU
time, and the log's size.

    python benches/soak.py [--hours 1] [--record summary|decimated] [--engine rapier|kinematic]

Linux only (reads /proc/self/status). The log goes to a temporary directory and is deleted.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import threading
import time
from pathlib import Path

import bimanual


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--record", default="summary", choices=["summary", "decimated"])
    ap.add_argument("--engine", default="rapier", choices=["rapier", "kinematic"])
    args = ap.parse_args()
    duration = 3600.0 * args.hours
    text = bimanual.Scenario.load("paper-rmrc").text.replace("duration_s = 10.0", f"duration_s = {duration}")
    scenario = bimanual.Scenario.from_string(text, source=f"soak-{args.hours}h.toml")
    samples: list[tuple[float, float]] = []
    done = threading.Event()
    t0 = time.perf_counter()

    def watch() -> None:
        while not done.is_set():
            samples.append((time.perf_counter() - t0, rss_mb()))
            done.wait(1.0)

    before = rss_mb()
    watcher = threading.Thread(target=watch, daemon=True)
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "soak.mcap"
        cpu0 = os.times()
        watcher.start()
        result = bimanual.run(scenario, level="velocity", engine=args.engine, log=log, progress=False,
                              record=args.record, record_rate_hz=10.0 if args.record == "decimated" else None)
        done.set()
        watcher.join()
        cpu1 = os.times()
        wall = time.perf_counter() - t0
        size_mb = log.stat().st_size / 1e6
    cpu = (cpu1.user - cpu0.user) + (cpu1.system - cpu0.system)
    print(f"{args.hours:g} h simulated at 1 kHz on {args.engine}, record={args.record}, with a log")
    print(f"wall {wall:.1f} s, CPU {cpu:.1f} s (user + system, both threads), "
          f"{wall / (duration * 1000) * 1e6:.1f} µs wall per control period")
    print(f"log {size_mb:.0f} MB ({size_mb / duration:.2f} MB per simulated second)")
    print(f"RSS before the run {before:.0f} MB; during: ", end="")
    peak = max(r for _, r in samples)
    step = max(1, len(samples) // 10)
    print(", ".join(f"{t:.0f} s {r:.0f} MB" for t, r in samples[::step]) + f"; peak {peak:.0f} MB")
    print(f"summary: max |e| {max(result.summary().max_position_error_mm):.3g} mm, "
          f"{result.summary().samples} samples, violations {len(result.violations)}")


if __name__ == "__main__":
    main()
