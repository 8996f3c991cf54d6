"""The ``bimanual`` command line."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from . import __version__
from ._core import Robot
from ._errors import BimanualError


def _cmd_humanoid(args: argparse.Namespace) -> int:
    robot = Robot.humanoid()
    print(f"{robot.name}: arms {', '.join(robot.arm_names)}, poses in frame '{robot.root_frame}'")
    for name in robot.arm_names:
        arm = robot.arm(name)
        q = np.zeros(arm.dof)
        p = arm.fk(q)[:3, 3]
        print(f"\narm '{name}': {arm.dof} joints, {arm.base_frame} -> {arm.tool_frame}")
        print(f"  {'joint':<10} {'lower deg':>10} {'upper deg':>10} {'vel rad/s':>10} {'effort N·m':>11}")
        for j, (lo, hi), v, e in zip(arm.joint_names, arm.limits, arm.velocity_limits, arm.effort_limits):
            print(f"  {j:<10} {np.degrees(lo):>10.1f} {np.degrees(hi):>10.1f} {v:>10.2f} {e:>11.1f}")
        print(f"  tool at q = 0: ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m; singular values of J: "
              + ", ".join(f"{s:.3f}" for s in arm.singular_values(q)))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bimanual", description="Coordinated dual-arm manipulation.")
    parser.add_argument("--version", action="version", version=f"bimanual {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("humanoid", help="print the bundled humanoid model")
    p.set_defaults(func=_cmd_humanoid)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except BimanualError as e:
        print(f"bimanual: {type(e).__name__}: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("bimanual: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
