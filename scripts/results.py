"""Regenerates the tables of docs/results.md: every built-in scenario at every level.

    python scripts/results.py
"""

from __future__ import annotations

import sys

import bimanual

LEVELS = [("position", "RMPC"), ("velocity", "RMRC"), ("acceleration", "RMAC")]

#: The paper's reported maximum position errors per axis (mm), each case at its own level.
PAPER = {"paper-rmpc": ("RMPC", (0.005, 0.017, 4.566)), "paper-rmrc": ("RMRC", (0.512, 0.217, 5.560)),
         "paper-rmac": ("RMAC", (0.528, 0.483, 4.567))}


def fmt(v: float) -> str:
    if v == 0:
        return "0"
    return f"{v:.4f}" if 1e-3 <= abs(v) < 1e4 else f"{v:.2e}"


def kinematic_table(open_loop: bool = False, levels=LEVELS) -> str:
    rows = ["| scenario | level | max \\|e\\| x / y / z (mm) | max \\|Δ x-y-z Euler\\| (deg) | mean \\|e\\| (mm) | closed-chain residual (mm) | limited steps L / R |",
            "|---|---|---|---|---|---|---|"]
    for name in bimanual.Scenario.builtin_names():
        for level, acr in levels:
            s = bimanual.run(name, level=level, open_loop=open_loop, progress=False).summary()
            lim = [a + b for a, b in zip(s.velocity_saturated_steps, s.position_saturated_steps)]
            rows.append(f"| {name} | {acr} | {' / '.join(fmt(v) for v in s.max_position_error_mm)} | "
                        f"{' / '.join(fmt(v) for v in s.max_euler_xyz_error_deg)} | {fmt(s.mean_position_error_mm)} | "
                        f"{fmt(s.max_residual_mm)} | {lim[0]} / {lim[1]} |")
    return "\n".join(rows)


def rapier_table(feedforward: bool, feedback: str = "commanded") -> str:
    rows = ["| scenario | level | max \\|e\\| x / y / z (mm) | max \\|Δ x-y-z Euler\\| (deg) | max \\|Δ z-y-x Euler\\| (deg) | mean \\|e\\| (mm) | squeeze peak / RMS (N) | internal force peak / RMS (N) |",
            "|---|---|---|---|---|---|---|---|"]
    for name in bimanual.Scenario.builtin_names():
        acr0, paper = PAPER[name]
        rows.append(f"| {name} | paper ({acr0}) | {' / '.join(f'{v:.3f}' for v in paper)} | | | | | |")
        for level, acr in LEVELS:
            s = bimanual.run(name, level=level, engine="rapier", feedforward=feedforward, feedback=feedback, progress=False).summary()
            i = s.internal
            rows.append(f"| {name} | {acr} | {' / '.join(fmt(v) for v in s.max_position_error_mm)} | "
                        f"{' / '.join(fmt(v) for v in s.max_euler_xyz_error_deg)} | {' / '.join(fmt(v) for v in s.max_euler_zyx_error_deg)} | "
                        f"{fmt(s.mean_position_error_mm)} | {fmt(i['peak_squeeze_n'])} / {fmt(i['rms_squeeze_n'])} | "
                        f"{fmt(i['peak_internal_force_n'])} / {fmt(i['rms_internal_force_n'])} |")
    return "\n".join(rows)


def main() -> None:
    w = sys.stdout.write
    w("### Kinematic engine, default gains\n\n" + kinematic_table() + "\n\n")
    w("### Kinematic engine, open loop\n\n" + kinematic_table(open_loop=True, levels=LEVELS[1:]) + "\n\n")
    w("### Rapier, with feed-forward\n\n" + rapier_table(True) + "\n\n")
    w("### Rapier, without feed-forward\n\n" + rapier_table(False) + "\n\n")
    w("### Rapier, with feed-forward, measured-state feedback\n\n" + rapier_table(True, "measured") + "\n")


if __name__ == "__main__":
    main()
