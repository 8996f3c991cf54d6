"""A worked study (docs/sweeps.md): how much does a misplaced grasp squeeze the payload, and
does the payload's mass or the feed-forward change that?

The right hand holds the payload up to 1 mm off the grasp the controller assumes, along the line
between the hands; the paper's RMRC motion runs on the Rapier engine for payloads of 5, 10 and
20 kg, without and with feed-forward. Each run sends back its peak squeeze; the figure is a heat
map per feed-forward setting.

    python examples/sweep_study.py [--executor dask://host:port] [-o sweep_squeeze.png]
"""

from __future__ import annotations

import argparse

import bimanual

OFFSETS_MM = [-1.0, -0.5, 0.0, 0.5, 1.0]
MASSES_KG = [5.0, 10.0, 20.0]


def study(duration_s: float = 10.0, offsets_mm=OFFSETS_MM, masses_kg=MASSES_KG, executor=None,
          progress: bool = True) -> bimanual.SweepResult:
    scenario = bimanual.Scenario.load("paper-rmrc").with_values({"trajectory.duration_s": duration_s})
    return bimanual.sweep(
        scenario,
        {
            "run.feedforward": [False, True],
            "payload.mass_kg": masses_kg,
            "simulation.grasp_offset_right_mm": [[0.0, d, 0.0] for d in offsets_mm],
        },
        engine="rapier",
        executor=executor,
        progress=progress,
    )


def figure(result: bimanual.SweepResult, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frame = result.to_pandas()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, ff in zip(axes, (False, True)):
        part = frame[frame["run.feedforward"] == ff]
        bimanual.plot_sweep(part, "peak_squeeze_n", "simulation.grasp_offset_right_mm[1]", "payload.mass_kg", ax=ax)
        ax.set_title(f"peak |squeeze| (N), feed-forward {'on' if ff else 'off'}")
        ax.set_xlabel("right grasp offset along y (mm)")
        ax.set_ylabel("payload mass (kg)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--executor", default=None, help="dask://host:port, serial, or the local process pool (default)")
    ap.add_argument("-o", "--output", default="sweep_squeeze.png")
    args = ap.parse_args()
    result = study(executor=args.executor)
    print(result)
    frame = result.to_pandas()
    print(frame.pivot_table(index=["run.feedforward", "payload.mass_kg"],
                            columns="simulation.grasp_offset_right_mm[1]", values="peak_squeeze_n").round(2))
    figure(result, args.output)
    print(f"figure written to {args.output}")


if __name__ == "__main__":
    main()
