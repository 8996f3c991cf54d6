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


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from ._run import scenarios

    for name, description in scenarios().items():
        print(f"{name:<14} {description}")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from ._run import run

    result = run(
        args.scenario,
        level=args.level,
        engine=args.engine,
        feedforward=False if args.no_feedforward else None,
        control_rate_hz=args.rate,
        feedback=args.feedback,
        open_loop=args.open_loop,
        progress=not args.no_progress,
        log=args.log,
        overwrite=args.overwrite,
        log_tf_rate_hz=args.tf_rate,
    )
    extra = ", open loop" if result.open_loop else ""
    if result.physics is not None:
        p = result.physics
        extra += (f", physics {p['physics_rate_hz']:g} Hz × {p['substeps']} substep(s), {p['pgs_iterations']} PGS, "
                  f"feed-forward {'on' if p['feedforward'] else 'off'}, {result.feedback} feedback")
    print(f"{result.scenario}: {result.level} level, {result.engine} engine, {result.control_rate_hz:g} Hz, "
          f"{result.time_s[-1]:g} s{extra}")
    print(result.summary())
    if result.log_path is not None:
        print(f"log written to {result.log_path}")
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    from .logs import info

    print(info(args.log))
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    from .logs import plot

    for path in plot(args.log, args.output):
        print(path)
    return 0


def _cmd_layout(args: argparse.Namespace) -> int:
    from pathlib import Path

    from . import assets

    out = Path(args.output)
    if out.exists() and not args.overwrite:
        print(f"bimanual: {out} exists; pass --overwrite to replace it", file=sys.stderr)
        return 2
    out.write_text(assets.text("foxglove/bimanual-layout.json"))
    print(f"wrote {out}: in Foxglove, Layouts → Import from file…")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bimanual", description="Coordinated dual-arm manipulation.")
    parser.add_argument("--version", action="version", version=f"bimanual {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("humanoid", help="print the bundled humanoid model")
    p.set_defaults(func=_cmd_humanoid)
    p = sub.add_parser("scenarios", help="list the built-in scenarios")
    p.set_defaults(func=_cmd_scenarios)
    p = sub.add_parser("run", help="run a scenario and print the paper's error table")
    p.add_argument("scenario", help="built-in name (see `bimanual scenarios`) or a TOML file")
    p.add_argument("--level", help="position | velocity | acceleration (or RMPC | RMRC | RMAC); default: the scenario's")
    p.add_argument("--engine", default="kinematic", choices=["kinematic", "rapier"],
                   help="kinematic (ideal joints, default) or rapier (physics co-simulation)")
    p.add_argument("--no-feedforward", action="store_true", help="rapier: no gravity compensation or load sharing")
    p.add_argument("--feedback", choices=["commanded", "measured"], help="joint state RMRC/RMAC feed back (default commanded)")
    p.add_argument("--rate", type=float, metavar="HZ", help="control rate, overriding the scenario's")
    p.add_argument("--open-loop", action="store_true", help="no feedback: the paper's pure resolution")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--log", metavar="FILE.mcap", help="write an MCAP log of the run (opens in Foxglove)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing log file")
    p.add_argument("--tf-rate", type=float, default=50.0, metavar="HZ", help="rate of /tf and /scene in the log (default 50)")
    p.set_defaults(func=_cmd_run)
    p = sub.add_parser("info", help="print a log's summary table and topics")
    p.add_argument("log", help="an MCAP file written by bimanual")
    p.set_defaults(func=_cmd_info)
    p = sub.add_parser("plot", help="write PNG figures like the paper's from a log")
    p.add_argument("log", help="an MCAP file written by bimanual")
    p.add_argument("-o", "--output", default="figs", help="directory for the PNG files (default figs/)")
    p.set_defaults(func=_cmd_plot)
    p = sub.add_parser("layout", help="write the Foxglove layout for bimanual logs")
    p.add_argument("-o", "--output", default="bimanual-layout.json", help="file to write (default bimanual-layout.json)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing file")
    p.set_defaults(func=_cmd_layout)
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
