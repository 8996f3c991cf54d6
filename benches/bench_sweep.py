"""Sweep throughput: runs per second, serial vs a local process pool vs a Dask LocalCluster,
on the same machine in the same run, with the scaling efficiency and the per-run overhead
each executor adds.

    python benches/bench_sweep.py [--workers 2] [--kinematic-runs 200] [--rapier-runs 40]

- runs/s: runs divided by the sweep's wall time (design validation included).
- efficiency: (runs/s) / (serial runs/s × workers).
- overhead per run: (wall time × workers − Σ run wall times) / runs: what the executor costs
  a run beyond the run itself (process start, pickling, scheduling, idle workers at the end).
- "by hand": the same runs split over plain processes with no executor, the most this machine
  gives in parallel (its cores may not scale linearly): the named peer for the executors.
"""

from __future__ import annotations

import argparse
import os
import time

import bimanual

# 1 s of the paper's RMRC case per run: a kinematic run is a few ms, a Rapier one ~0.1 s.
SHORT = {"trajectory.duration_s": 1.0}


# A random design over the payload mass and the RMRC gain.
PARAMS = {"payload.mass_kg": bimanual.Uniform(5.0, 20.0), "control.velocity_kp_per_s": bimanual.LogUniform(10, 100)}


def measure(label: str, scenario, params, samples, engine, executor, workers) -> dict:
    started = time.perf_counter()
    r = bimanual.sweep(scenario, params, samples=samples, engine=engine, executor=executor,
                       max_workers=workers, progress=False)
    wall = time.perf_counter() - started
    assert not r.failed, r.failed[:1]
    busy = sum(row["wall_time_s"] for row in r.rows)
    return {"label": label, "runs": len(r), "wall_s": wall, "busy_s": busy, "workers": workers}


def ceiling(engine: str, n: int, workers: int) -> dict:
    """The machine's own parallel rate: the same design split into `workers` plain Python
    processes started by hand, each running its share serially (no executor at all). Import
    and start-up are counted, as a pool's are."""
    import subprocess
    import sys

    code = (
        "import bimanual, sys, json\n"
        "s = bimanual.Scenario.load('paper-rmrc').with_values({'trajectory.duration_s': 1.0})\n"
        "p = {'payload.mass_kg': bimanual.Uniform(5.0, 20.0), 'control.velocity_kp_per_s': bimanual.LogUniform(10, 100)}\n"
        "r = bimanual.sweep(s, p, samples=int(sys.argv[1]), seed=int(sys.argv[2]), engine=sys.argv[3], "
        "executor='serial', progress=False)\n"
        "print(json.dumps(sum(row['wall_time_s'] for row in r.rows)))\n"
    )
    shares = [n // workers + (1 if i < n % workers else 0) for i in range(workers)]
    started = time.perf_counter()
    procs = [subprocess.Popen([sys.executable, "-c", code, str(k), str(i), engine], stdout=subprocess.PIPE, text=True)
             for i, k in enumerate(shares)]
    busy = sum(float(p.communicate()[0]) for p in procs)
    return {"label": f"by hand ({workers} processes)", "runs": n, "wall_s": time.perf_counter() - started,
            "busy_s": busy, "workers": workers}


def report(engine: str, rows: list[dict]) -> None:
    serial = rows[0]["runs"] / rows[0]["wall_s"]
    print(f"\n{engine}: {rows[0]['runs']} runs")
    print(f"  {'executor':<28} {'runs/s':>8} {'x serial':>9} {'efficiency':>11} {'overhead/run':>13}")
    for row in rows:
        rate = row["runs"] / row["wall_s"]
        eff = rate / (serial * row["workers"])
        over = (row["wall_s"] * row["workers"] - row["busy_s"]) / row["runs"]
        print(f"  {row['label']:<28} {rate:>8.1f} {rate / serial:>8.2f}x {100 * eff:>10.0f}% {1e3 * over:>10.1f} ms")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--kinematic-runs", type=int, default=200)
    ap.add_argument("--rapier-runs", type=int, default=40)
    args = ap.parse_args()
    from dask.distributed import Client, LocalCluster

    scenario = bimanual.Scenario.load("paper-rmrc").with_values(SHORT)
    print(f"bimanual {bimanual.__version__}, {os.cpu_count()} cores, {args.workers} workers")
    cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(cluster)
    try:
        for engine, n in (("kinematic", args.kinematic_runs), ("rapier", args.rapier_runs)):
            # The process pool's start (spawning workers, importing bimanual) is counted: a user
            # pays it every sweep. The Dask cluster's workers are up before the clock starts.
            rows = [
                measure("serial (this process)", scenario, PARAMS, n, engine, "serial", 1),
                measure(f"process pool ({args.workers})", scenario, PARAMS, n, engine, None, args.workers),
                measure(f"Dask LocalCluster ({args.workers})", scenario, PARAMS, n, engine, client, args.workers),
                ceiling(engine, n, args.workers),
            ]
            report(engine, rows)
    finally:
        client.close()
        cluster.close()


if __name__ == "__main__":
    main()
