"""Regenerates the tables of docs/results.md: every built-in scenario at every level.

    python scripts/results.py > docs/results-tables.md
"""

from __future__ import annotations

import sys

import bimanual

LEVELS = [("position", "RMPC"), ("velocity", "RMRC"), ("acceleration", "RMAC")]


def fmt(v: float) -> str:
    if v == 0:
        return "0"
    return f"{v:.4f}" if 1e-3 <= abs(v) < 1e4 else f"{v:.2e}"


def table(engine: str, open_loop: bool = False, levels=LEVELS, **kwargs) -> str:
    rows = ["| scenario | level | max \\|e\\| x / y / z (mm) | max \\|Δ x-y-z Euler\\| (deg) | mean \\|e\\| (mm) | closed-chain residual (mm) | limited steps L / R |",
            "|---|---|---|---|---|---|---|"]
    for name in bimanual.Scenario.builtin_names():
        for level, acr in levels:
            s = bimanual.run(name, level=level, engine=engine, open_loop=open_loop, progress=False, **kwargs).summary()
            lim = [a + b for a, b in zip(s.velocity_saturated_steps, s.position_saturated_steps)]
            rows.append(
                f"| {name} | {acr} | {' / '.join(fmt(v) for v in s.max_position_error_mm)} | "
                f"{' / '.join(fmt(v) for v in s.max_euler_xyz_error_deg)} | {fmt(s.mean_position_error_mm)} | "
                f"{fmt(s.max_residual_mm)} | {lim[0]} / {lim[1]} |"
            )
    return "\n".join(rows)


def main() -> None:
    out = sys.stdout
    out.write("### Kinematic engine, default gains\n\n" + table("kinematic") + "\n\n")
    out.write("### Kinematic engine, open loop (the paper's pure resolution, Euler integration)\n\n"
              + table("kinematic", open_loop=True, levels=LEVELS[1:]) + "\n")


if __name__ == "__main__":
    main()
