"""Measures how the Rapier settings trade accuracy for time, for docs/physics.md.

    python scripts/physics_settings.py

For each (substeps, solver passes per substep) it runs the three paper scenarios at the three
levels with feed-forward and reports the worst payload errors, squeeze and weld opening, and the
wall time per 1 ms control step (best of the nine runs, whole run including control and
recording). The weld is solved directly, so one pass per substep closes it; Gauss–Seidel at
other iteration counts is compared in Rust:
`cargo run --release -p bimanual-sim --example weld_solve_compare`.
"""

from __future__ import annotations

import time

import bimanual

CONFIGS = [(1, 1), (1, 2), (2, 1), (4, 1)]


def main() -> None:
    print("| substeps | passes | max \\|e\\| (mm) | max Euler error (deg) | peak squeeze (N) | max weld opening (µm) | µs per step |")
    print("|---|---|---|---|---|---|---|")
    for sub, pgs in CONFIGS:
        worst = [0.0, 0.0, 0.0, 0.0]
        best_t = float("inf")
        for s in bimanual.Scenario.builtin_names():
            for lv in ("position", "velocity", "acceleration"):
                t = time.perf_counter()
                r = bimanual.run(s, level=lv, engine="rapier", substeps=sub, pgs_iterations=pgs, progress=False)
                best_t = min(best_t, (time.perf_counter() - t) / (len(r) - 1))
                m = r.summary()
                worst = [max(worst[0], max(m.max_position_error_mm)),
                         max(worst[1], max(m.max_euler_xyz_error_deg), max(m.max_euler_zyx_error_deg)),
                         max(worst[2], m.internal["peak_squeeze_n"]),
                         max(worst[3], m.internal["max_weld_error_m"] * 1e6)]
        print(f"| {sub} | {pgs} | {worst[0]:.4f} | {worst[1]:.4f} | {worst[2]:.4f} | {worst[3]:.4f} | {best_t * 1e6:.1f} |")


if __name__ == "__main__":
    main()
