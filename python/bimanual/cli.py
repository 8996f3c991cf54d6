"""The ``bimanual`` command line."""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
from typing import TYPE_CHECKING

import numpy as np

from . import __version__
from ._core import Robot
from ._errors import BimanualError
from .logs import UnfinishedLogError

if TYPE_CHECKING:
    from ._run import RunResult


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


def _cmd_check(args: argparse.Namespace) -> int:
    from ._core import Scenario

    report = Scenario.load(args.scenario).check(arms=tuple(args.arms) if args.arms else None)
    print(f"{report['samples'] + 1} samples along the path")
    print(report["table"], end="")
    return 0 if report["feasible"] else 1


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from ._run import scenarios

    for name, description in scenarios().items():
        print(f"{name:<14} {description}")
    return 0


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that run() finishes the log the same way; main() tells
    the two apart for the exit code (143 = 128 + SIGTERM, 130 = 128 + SIGINT)."""

    #: Only this process got it (a scheduler's SIGTERM, not a terminal's Ctrl-C to the whole
    #: process group): a sweep passes it on to its own workers as Ctrl-C.
    interrupt_workers = True


def _raise_terminated(signum, frame):
    # Once: a second SIGTERM (a supervisor repeating itself) must not cut short the log's finish.
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise _Terminated()


def _cmd_run(args: argparse.Namespace) -> int:
    # Python runs signal handlers in the main thread between bytecodes, which is between two
    # chunks of the run (the Rust side releases the GIL while it steps). Only the main thread
    # may install one (main() may be called from another thread in-process).
    if threading.current_thread() is not threading.main_thread():
        return _run(args)
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        return _run(args)
    finally:
        signal.signal(signal.SIGTERM, previous)


def _run(args: argparse.Namespace) -> int:
    from ._errors import LogError

    try:
        result = _call_run(args)
    except LogError as exc:
        # The log failed (a full disk) but the run went on and finished: show what it gave
        # before the error, which main() then reports.
        if getattr(exc, "result", None) is not None:
            _print_result(exc.result)
        raise
    _print_result(result)
    if result.log_path is not None:
        print(f"log written to {result.log_path}")
    if result.violations:
        # The table above lists them; say it where scripts look, and in the exit code.
        print(f"bimanual: the run exceeded {len(result.violations)} health threshold(s) (see the table)", file=sys.stderr)
        return 1
    return 0


def _call_run(args: argparse.Namespace) -> RunResult:
    from ._run import run

    return run(
        args.scenario,
        level=args.level,
        engine=args.engine,
        feedforward=False if args.no_feedforward else None,
        control_rate_hz=args.rate,
        feedback=args.feedback,
        open_loop=args.open_loop,
        progress=_show_progress(args),
        log=args.log,
        overwrite=args.overwrite,
        log_tf_rate_hz=args.tf_rate,
        log_rate_hz=_pairs(args.log_rate, "--log-rate") if args.log_rate else None,
        log_compression=args.log_compression,
        live=args.live,
        live_host=args.live_host,
        live_port=args.live_port,
        realtime=args.realtime,
        strict=not args.no_strict,
        health=_pairs(args.health, "--health") if args.health else None,
        record=args.record,
        record_rate_hz=args.record_rate,
        arms=tuple(args.arms) if args.arms else None,
    )


def _print_result(result: RunResult) -> None:
    """The run's settings line and summary table."""
    extra = ", open loop" if result.open_loop else ""
    if result.physics is not None:
        p = result.physics
        weld = "weld solved directly" if p.get("direct_weld_solve") else f"{p['pgs_iterations']} PGS"
        extra += (f", physics {p['physics_rate_hz']:g} Hz × {p['substeps']} substep(s), {weld}, "
                  f"feed-forward {'on' if p['feedforward'] else 'off'}, {result.feedback} feedback")
    print(f"{result.scenario}: {result.level} level, {result.engine} engine, {result.control_rate_hz:g} Hz, "
          f"{(result.summary().samples - 1) / result.control_rate_hz:g} s{extra}")
    print(result.summary())


def _show_progress(args: argparse.Namespace) -> bool:
    """A progress bar on a terminal only: in a CI log or a file its redraws are noise."""
    return not args.no_progress and sys.stderr.isatty()


def _pairs(items: list[tuple[str, object]], flag: str) -> dict[str, object]:
    """The ``KEY=VALUE`` items of a repeatable flag as a dict; a key given twice is an error
    (argparse's ``append`` would keep the last one silently)."""
    out: dict[str, object] = {}
    for key, value in items:
        if key in out:
            from ._errors import ArgumentError

            raise ArgumentError(f"{flag}: {key} is given twice ({out[key]} and {value}); give it once")
        out[key] = value
    return out


def _health_item(text: str) -> tuple[str, float]:
    """``KEY=VALUE`` for ``--health``."""
    key, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE (e.g. max_tracking_error_m=0.05), got {text!r}")
    try:
        return key.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{key}: expected a number, got {value!r}") from None


def _rate_item(text: str) -> tuple[str, float | None]:
    """``GROUP=HZ`` (or ``GROUP=full``, every control step) for ``--log-rate``."""
    key, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected GROUP=HZ (e.g. joints=100), got {text!r}")
    if value.strip() == "full":
        return key.strip(), None
    try:
        return key.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{key}: expected a number of Hz or 'full', got {value!r}") from None


def _cmd_recover(args: argparse.Namespace) -> int:
    from .logs import recover

    print(recover(args.partial, args.output, overwrite=args.overwrite))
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

    import json

    from ._files import write_text_atomically
    from .layout import foxglove_layout

    text = json.dumps(foxglove_layout(args.log, engine=args.engine), indent=2, ensure_ascii=False) + "\n"
    if args.output == "-":
        sys.stdout.write(text)
        return 0
    out = Path(args.output)
    if not _writable(out, args.overwrite):
        return 2
    try:
        write_text_atomically(out, text)
    except OSError as exc:
        print(f"bimanual: cannot write {out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    fits = f"the robot of {args.log}" if args.log else f"{args.engine or 'rapier'}-engine logs of the humanoid"
    print(f"wrote {out} (for {fits}): in Foxglove, Layouts → Import from file…")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ._sweep import load_study, sweep

    out = Path(args.output)
    if out.suffix not in (".parquet", ".csv"):
        print(f"bimanual: -o {out}: expected a .parquet or .csv file", file=sys.stderr)
        return 2
    if out.suffix == ".parquet":
        # Said before the runs, not after hours of them (a review: the table was lost).
        import importlib

        missing = []
        for module in ("pandas", "pyarrow"):
            try:
                importlib.import_module(module)
            except ImportError:
                missing.append(module)
        if missing:
            print(f"bimanual: -o {out}: a .parquet table needs {' and '.join(missing)}: "
                  f"pip install 'bimanual[sweep]', or write a .csv", file=sys.stderr)
            return 2
    if not _writable(out, args.overwrite):
        return 2
    study = load_study(args.study)
    executor = args.executor if args.executor != "process" else None
    terminated = []

    def on_sigterm(signum, frame):
        terminated.append(signum)
        _raise_terminated(signum, frame)

    # SIGTERM (a batch scheduler's time limit) ends the sweep as Ctrl-C does: the runs in flight
    # stop and close their logs, and the finished rows are written.
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, on_sigterm) if main_thread else None
    try:
        # --overwrite replaces the table (checked above) and, with --log-dir, the logs.
        result = sweep(**study, executor=executor, max_workers=args.workers, log_dir=args.log_dir,
                       overwrite=args.overwrite and args.log_dir is not None, progress=_show_progress(args))
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
    try:
        (result.to_parquet if out.suffix == ".parquet" else result.to_csv)(out)
    except (OSError, ImportError) as exc:
        # The runs are done: keep their table somewhere rather than lose it.
        import tempfile

        fallback = Path(tempfile.mkdtemp(prefix="bimanual-sweep-")) / "results.csv"
        result.to_csv(fallback)
        why = getattr(exc, "strerror", None) or exc
        print(f"bimanual: cannot write {out} ({why}); the table is in {fallback}", file=sys.stderr)
        return 2
    failed = len(result.failed)
    stopped = sum(row["status"] == "interrupted" for row in result)
    interrupted = f", {stopped} interrupted" if stopped else ""
    print(f"{len(result) - stopped} of {result.runs} runs in {result.wall_time_s:.1f} s, {failed} failed{interrupted}; "
          f"table written to {out}")
    for row in result.failed[:5]:
        print(f"  run {row['run']}: {row['error_type']}: {_one_line(row['error'])}", file=sys.stderr)
    if result.interrupted:
        return 143 if terminated else 130
    return 1 if failed else 0


def _cmd_plot_sweep(args: argparse.Namespace) -> int:
    try:
        import matplotlib
        import matplotlib.figure
    except ImportError:
        print("bimanual: plot-sweep needs matplotlib: pip install 'bimanual[plot]'", file=sys.stderr)
        return 2

    matplotlib.use("Agg")
    from pathlib import Path

    from ._sweep import plot_sweep

    out = Path(args.output)
    formats = {f".{e}" for e in matplotlib.figure.Figure().canvas.get_supported_filetypes()}
    if out.suffix.lower() not in formats:
        print(f"bimanual: -o {out}: expected an image file ({', '.join(sorted(formats))})", file=sys.stderr)
        return 2
    if not _writable(out, args.overwrite):
        return 2
    ax = plot_sweep(args.table, args.value, args.x, args.y, by=args.by)
    ax.figure.tight_layout()
    try:
        ax.figure.savefig(out, dpi=120)
    except OSError as exc:
        print(f"bimanual: cannot write {out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    print(out)
    return 0


def _writable(out, overwrite: bool) -> bool:
    """An output path a command may write: its folder exists, it is not a folder, and it is
    new unless ``overwrite``, and not a symbolic link (writing through one would replace a file
    elsewhere). Checked before the work, not after it."""
    if out.is_symlink():
        kind = "a symbolic link" if out.exists() else "a dangling symbolic link"
        print(f"bimanual: {out} is {kind} (to {os.readlink(out)}); only regular files are replaced",
              file=sys.stderr)
        return False
    if out.is_dir():
        print(f"bimanual: {out} is a directory; give a file name", file=sys.stderr)
        return False
    if not out.parent.is_dir():
        print(f"bimanual: {out.parent} does not exist", file=sys.stderr)
        return False
    if out.exists() and not overwrite:
        print(f"bimanual: {out} exists; pass --overwrite to replace it", file=sys.stderr)
        return False
    return True


class _StoreOnce(argparse.Action):
    """A single-valued option given twice is an error: argparse's own ``store`` keeps the last
    one silently (``--log a.mcap --log b.mcap`` wrote only b.mcap)."""

    def __call__(self, parser, namespace, values, option_string=None):
        given = namespace.__dict__.setdefault("_given_once", {})
        if self.dest in given:
            parser.error(f"{option_string} is given twice ({given[self.dest]!r} and {values!r}); give it once")
        given[self.dest] = values
        setattr(namespace, self.dest, values)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bimanual", description="Coordinated dual-arm manipulation.")
    parser.add_argument("--version", action="version", version=f"bimanual {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    add_parser = sub.add_parser

    def once_only(*args, **kwargs) -> argparse.ArgumentParser:
        p = add_parser(*args, **kwargs)
        p.register("action", None, _StoreOnce)  # the default action: single-valued options
        p.register("action", "store", _StoreOnce)
        return p

    sub.add_parser = once_only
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
    p.add_argument("--no-progress", action="store_true", help="no progress bar (there is none unless standard error is a terminal)")
    p.add_argument("--log", metavar="FILE.mcap", help="write an MCAP log of the run (opens in Foxglove)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing log file")
    p.add_argument("--tf-rate", type=float, metavar="HZ", help="rate of /tf and /scene in the log (default 50; "
                                                               "the same as --log-rate tf=HZ)")
    p.add_argument("--log-rate", type=_rate_item, action="append", metavar="GROUP=HZ",
                   help="rate of a topic group in the log and the live view: joints, wrenches (default: every control "
                        "step, also GROUP=full), payload (default 100) or tf (default 50); repeatable")
    p.add_argument("--log-compression", choices=["zstd", "lz4", "none"], default="zstd",
                   help="the log's chunk compression: zstd (smallest, default), lz4 or none (the least CPU, "
                        "1.8 times the bytes)")
    p.add_argument("--live", action="store_true",
                   help="serve the run live to the Foxglove app (ws://127.0.0.1:8765; Open connection → Foxglove WebSocket)")
    p.add_argument("--live-host", metavar="HOST", help="interface the live view binds (default 127.0.0.1, this machine only)")
    p.add_argument("--live-port", type=int, metavar="PORT", help="port of the live view (default 8765; 0 picks a free one)")
    p.add_argument("--realtime", action="store_true", help="with --live: pace the run to the wall clock")
    p.add_argument("--no-strict", action="store_true",
                   help="keep running past a health threshold; print the violations and exit 1")
    p.add_argument("--health", type=_health_item, action="append", metavar="KEY=VALUE",
                   help="a health threshold, e.g. max_tracking_error_m=0.05 (SI units; repeatable)")
    p.add_argument("--record", choices=["full", "decimated", "summary"], default="full",
                   help="what the run keeps in memory (the summary always sees every step)")
    p.add_argument("--record-rate", type=float, metavar="HZ", help="samples per second kept with --record decimated")
    p.add_argument("--arms", nargs=2, metavar=("LEFT", "RIGHT"),
                   help="the arms holding the payload's left and right side (default: the scenario's, else left right)")
    p.set_defaults(func=_cmd_run)
    p = sub.add_parser("check", help="IK along both hands' paths before a run: joint margins, sigma_min, reach "
                                     "(exit 1 if a hand leaves reach)")
    p.add_argument("scenario", help="built-in name or a TOML file (its [robot] table names the robot)")
    p.add_argument("--arms", nargs=2, metavar=("LEFT", "RIGHT"), help="the arms holding the left and right side")
    p.set_defaults(func=_cmd_check)
    p = sub.add_parser("info", help="print a log's summary table and topics")
    p.add_argument("log", help="an MCAP file written by bimanual")
    p.set_defaults(func=_cmd_info)
    p = sub.add_parser("plot", help="write PNG figures like the paper's from a log")
    p.add_argument("log", help="an MCAP file written by bimanual")
    p.add_argument("-o", "--output", default="figs", help="directory for the PNG files (default figs/)")
    p.set_defaults(func=_cmd_plot)
    p = sub.add_parser("recover", help="turn the .partial file of a killed run into a complete log (zstd chunks)")
    p.add_argument("partial", help="the unfinished log (.<name>.<pid>-<time>.partial next to the --log target)")
    p.add_argument("-o", "--output", required=True, metavar="OUT.mcap", help="the complete log to write")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    p.set_defaults(func=_cmd_recover)
    p = sub.add_parser("sweep", help="run a study (a grid or random design over scenario keys) into a table")
    p.add_argument("study", help="a study file (TOML: scenario, engine, [grid], [random], [run]; see docs/sweeps.md)")
    p.add_argument("-o", "--output", required=True, metavar="TABLE", help="results table: .parquet or .csv")
    p.add_argument("--executor", default="process", metavar="WHERE",
                   help="process (a local process pool, default), serial, or dask://HOST:PORT (a Dask scheduler)")
    p.add_argument("--workers", type=int, metavar="N", help="processes of the local pool (default: all cores)")
    p.add_argument("--log-dir", metavar="DIR", help="write each run's MCAP log into this folder")
    p.add_argument("--overwrite", action="store_true", help="replace an existing table or logs")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (there is none unless standard error is a terminal)")
    p.set_defaults(func=_cmd_sweep)
    p = sub.add_parser("plot-sweep", help="draw a figure (line plot or heat map) from a sweep's table")
    p.add_argument("table", help="a .parquet or .csv table written by `bimanual sweep`")
    p.add_argument("--value", required=True, help="the column to draw, e.g. peak_squeeze_n or max_position_error_mm")
    p.add_argument("--x", required=True, help="the parameter on the x axis (a column, e.g. payload.mass_kg)")
    p.add_argument("--y", help="a second parameter: draws a heat map")
    p.add_argument("--by", help="one line per value of this parameter (line plots)")
    p.add_argument("-o", "--output", default="sweep.png", help="image file to write (default sweep.png)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing image")
    p.set_defaults(func=_cmd_plot_sweep)
    p = sub.add_parser("layout", help="write the Foxglove layout for bimanual logs")
    p.add_argument("-o", "--output", default="bimanual-layout.json",
                   help="file to write (default bimanual-layout.json; - for standard output)")
    p.add_argument("--engine", default=None, choices=["rapier", "kinematic"],
                   help="the engine of the logs it shows: rapier (default; with wrist wrenches and internal force) or "
                        "kinematic; with --log, the log's")
    p.add_argument("--log", default=None,
                   help="fit the layout to this log's robot (its arms, joints and root frame) and engine; without it "
                        "the layout is the humanoid's")
    p.add_argument("--overwrite", action="store_true", help="replace an existing file")
    p.set_defaults(func=_cmd_layout)
    return parser


def _interrupted(exc: KeyboardInterrupt) -> str:
    """One line: what stopped the run and where its log went (run() says so on the exception:
    a ``log_path`` attribute if it sets one, else its note)."""
    what = "terminated by SIGTERM" if isinstance(exc, _Terminated) else "interrupted"
    path = getattr(exc, "log_path", None)
    notes = [n for n in getattr(exc, "__notes__", []) if "log" in n]
    if notes:
        return f"bimanual: {what}: {notes[-1].removeprefix('bimanual: ')}"
    if path is not None:
        return f"bimanual: {what}; the log so far is in '{path}'"
    return f"bimanual: {what}"


# `bimanual run`'s flags by the `run()` argument they set, for errors that name the argument.
_RUN_FLAGS = {"control_rate_hz": "--rate", "log_tf_rate_hz": "--tf-rate", "log_rate_hz": "--log-rate",
              "record_rate_hz": "--record-rate", "live_port": "--live-port", "live_host": "--live-host",
              "log_compression": "--log-compression", "health": "--health", "feedback": "--feedback",
              "level": "--level", "record": "--record"}


def _with_flag(message: str, argv: list[str]) -> str:
    """An error that starts with a `run()` argument's name (``control_rate_hz: must be
    positive``) names the flag as well (``control_rate_hz (--rate): ...``) when that flag was
    typed (a review: a rate from the scenario file was blamed on --rate)."""
    name = message.split(":", 1)[0].split("[", 1)[0].split(" ", 1)[0]
    flag = _RUN_FLAGS.get(name)
    # argparse takes an unambiguous prefix (--ra for --rate) as the flag.
    typed = flag is not None and any(
        a.startswith("--") and len(a.split("=", 1)[0]) > 2 and flag.startswith(a.split("=", 1)[0]) for a in argv
    )
    if not typed or flag in message:
        return message
    return f"{name} ({flag}){message[len(name):]}"


def _one_line(text: object) -> str:
    """Error text with control characters escaped, so a name read from a file (a scenario
    name with a newline or a terminal escape) cannot forge more lines."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ANN001
    """Warnings as one line for a terminal (not Python's source location and line)."""
    print(f"bimanual: {category.__name__}: {_one_line(message)}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    import warnings

    warnings.showwarning = _show_warning
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except UnfinishedLogError as e:
        print(f"bimanual: {_one_line(e)}", file=sys.stderr)
        return 2
    except BimanualError as e:
        message = _with_flag(str(e), argv) if args.func is _cmd_run else str(e)
        print(f"bimanual: {type(e).__name__}: {_one_line(message)}", file=sys.stderr)
        return 2
    except ImportError as e:  # an optional dependency: the message names the extra to install
        print(f"bimanual: {_one_line(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:
        print(_interrupted(e), file=sys.stderr)
        return 143 if isinstance(e, _Terminated) else 130
    except BrokenPipeError:  # `bimanual info run.mcap | head`: not an error worth a traceback
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    sys.exit(main())
