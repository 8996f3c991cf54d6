"""Reading bimanual's MCAP logs back: arrays, the run summary, and the paper-style figures, and
recovering the log of a run that was killed.

:func:`read_log` and :func:`recover` are written in Rust and need no optional package (logs of
bimanual 0.1, whose messages were JSON, are read with the ``mcap`` package); :func:`info` needs
``mcap`` and :func:`plot` matplotlib (``pip install 'bimanual[plot]'``).

>>> log = read_log("run.mcap")                  # doctest: +SKIP
>>> log.q.shape, log.wrench_sensor.shape        # (K, 2, 7), (K, 2, 6)  # doctest: +SKIP
>>> print(info("run.mcap"))                     # summary table and topics  # doctest: +SKIP
>>> plot("run.mcap", "figs/")                   # PNG figures like the paper's  # doctest: +SKIP
>>> recover(".run.mcap.123-456.partial", "run.mcap")  # after a SIGKILL  # doctest: +SKIP

Every failure to read a file is a :class:`~bimanual.LogError` whose message names the file.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shlex
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._errors import LogError

__all__ = ["LogData", "TopicInfo", "Recovered", "UnfinishedLogError", "LOG_TOPICS", "read_log", "info", "plot", "recover"]

#: Log times are this (ns since the Unix epoch) plus simulation time.
LOG_EPOCH_NS = 1_767_225_600_000_000_000

#: Every MCAP file starts with these bytes, and a finished one also ends with them.
MCAP_MAGIC = b"\x89MCAP0\r\n"


class UnfinishedLogError(LogError):
    """The file is the log of a run that was killed before the log was finished (no summary, no
    end magic), or the temporary file of one still being written; :func:`recover` turns what it
    holds into a complete log."""


def _mcap():
    try:
        from mcap.decoder import DecoderFactory
        from mcap.reader import make_reader
    except ImportError as exc:
        raise ImportError("reading logs needs the mcap package: pip install 'bimanual[plot]' (or pip install mcap)") from exc
    return make_reader, DecoderFactory


def _regular_file(path: Path) -> None:
    """A LogError unless ``path`` is a regular file where it exists: opening a FIFO or a device
    to read waits for a writer that may never come."""
    try:
        mode = path.stat().st_mode
    except OSError:
        return  # opening it says what is wrong
    if not stat.S_ISREG(mode):
        raise LogError(f"'{path}' is not a regular file (a pipe, socket or device); a log is a file")


def _as_path(value: Any, name: str) -> Path:
    """``value`` as a Path (str, bytes or os.PathLike, as :func:`bimanual.run` takes ``log=``),
    or an ArgumentTypeError naming the argument."""
    from ._errors import ArgumentTypeError

    if isinstance(value, (str, bytes, os.PathLike)):
        try:
            return Path(os.fsdecode(value))
        except TypeError:  # a PathLike whose __fspath__ returns something else
            pass
    raise ArgumentTypeError(f"{name}: expected a path (str or os.PathLike), got {type(value).__name__}")


def _check_log_file(path: str | os.PathLike[str]) -> Path:
    """The path of a finished MCAP file, or a LogError saying why it is not one. Reads only the
    first and last 8 bytes, so it works without the mcap package and on huge files."""
    path = _as_path(path, "path")
    if path.is_dir():
        raise LogError(f"'{path}' is a directory, not a log file")
    _regular_file(path)
    try:
        with open(path, "rb") as f:
            head = f.read(len(MCAP_MAGIC))
            size = f.seek(0, os.SEEK_END)
            f.seek(max(0, size - len(MCAP_MAGIC)))
            tail = f.read() if size >= 2 * len(MCAP_MAGIC) else b""
    except OSError as exc:
        raise LogError(f"cannot open log '{path}': {exc.strerror or exc}") from exc
    writer = _writer_of_partial(path)
    if head != MCAP_MAGIC:
        if writer is not None and size < 4096:
            # The writer buffers its first records: a log that has just opened is still empty.
            then = ("there is nothing to recover" if writer == _KILLED
                    else "read the log when its run has finished")
            raise UnfinishedLogError(f"'{path}' is the temporary file of an unfinished log ({writer}) and holds "
                                     f"no complete record yet; {then}")
        what = "is empty" if size == 0 else "does not start with the MCAP magic bytes"
        raise LogError(f"'{path}' is not an MCAP file (it {what})")
    if tail != MCAP_MAGIC:
        raise UnfinishedLogError(f"{path} is an unfinished log ({writer or _KILLED}); recover it with: "
                                 f"bimanual recover {shlex.quote(str(path))} -o OUT.mcap")
    return path


_PARTIAL = re.compile(r"^\..+\.(\d+)-\d+\.partial$")
_KILLED = "the run was killed"


def _writer_of_partial(path: Path) -> str | None:
    """For a log's temporary file (``.NAME.<pid>-<ns>.partial``, moved into place when the log
    is finished), whether the process writing it still runs on this machine, in words; None
    for any other file."""
    match = _PARTIAL.match(path.name)
    if match is None:
        return None
    pid = int(match.group(1))
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return _KILLED
    except (PermissionError, OverflowError, OSError):
        pass  # it exists (another user's), or cannot be asked
    return f"still being written by process {pid}, or its run was killed"


@contextlib.contextmanager
def _reading(path: Path):
    """Turns whatever the mcap package raises on a damaged file (its own exceptions, struct,
    zstd, JSON or key errors) into one LogError naming the file."""
    try:
        yield
    except LogError:
        raise
    except Exception as exc:
        raise LogError(f"cannot read log '{path}' ({type(exc).__name__}: {exc})") from exc


@dataclass(frozen=True)
class TopicInfo:
    topic: str
    schema: str
    schema_encoding: str
    message_encoding: str
    count: int


@dataclass(repr=False)
class LogData:
    """A log's contents as arrays (SI units; times in s since the start of the run)."""

    path: Path
    #: ``bimanual.run`` (settings) and ``bimanual.result`` (status, summary) metadata.
    run: dict[str, str]
    result: dict[str, str]
    topics: list[TopicInfo]
    urdf: str
    arm_names: list[str]
    joint_names: list[str]
    time_s: np.ndarray
    #: (K, 2, 7) joint angles (rad), velocities (rad/s; NaN where a loop logged none), efforts
    #: (N·m; NaN without physics).
    q: np.ndarray
    qd: np.ndarray
    effort: np.ndarray
    #: (P, 4, 4) desired and actual torso_from_payload, at ``payload_time_s`` (P of them).
    payload_desired: np.ndarray
    payload_actual: np.ndarray
    #: (P, 3) position error (mm) and (P, 3) x-y-z Euler error (deg), at ``payload_time_s``.
    error_mm: np.ndarray
    error_euler_xyz_deg: np.ndarray
    #: (W, 2, 6) wrist [f; τ] in sensor and torso axes at ``wrench_time_s``, or None without
    #: physics.
    wrench_sensor: np.ndarray | None = None
    wrench_torso: np.ndarray | None = None
    #: (W, 3) squeeze, internal force and moment at ``wrench_time_s``, or None without physics.
    internal: np.ndarray | None = None
    #: /tf message times (s) and the number of transforms in each.
    tf_time_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: Times (s) of the payload topics (``payload_*``, ``error_*``) and of the wrench topics
    #: (``wrench_*``, ``internal``), which may be logged at their own rates (``log_rate_hz``).
    #: At the default rates ``wrench_time_s`` equals ``time_s`` (every control step) and
    #: ``payload_time_s`` is every 10th of a 1 kHz run's times (100 Hz) and its last.
    payload_time_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    wrench_time_s: np.ndarray | None = None

    def __repr__(self) -> str:
        return (f"LogData(path={str(self.path)!r}, scenario={self.run.get('scenario')!r}, level={self.run.get('level')!r}, "
                f"engine={self.run.get('engine')!r}, samples={len(self.time_s)}, status={self.result.get('status')!r})")

    @property
    def summary(self) -> dict[str, Any]:
        """The run's summary values, as written at the end of the run."""
        return json.loads(self.result.get("summary", "{}"))


#: The topics :func:`read_log` decodes (besides ``/wrench/<arm>`` for each arm).
LOG_TOPICS = ("/joint_states", "/payload/desired", "/payload/actual", "/tracking_error", "/internal_force", "/tf")


def _in_time_order(path: Path, d: dict) -> None:
    """Puts each topic's messages into log-time order (bimanual writes them so; another MCAP
    writer need not), in place, and checks that the topics read side by side (the payload's
    three, the arms' wrenches) have the same message times."""
    def order(entry):
        t, *arrays = entry
        if len(t) > 1 and np.any(np.diff(t) < 0):
            i = np.argsort(t, kind="stable")
            return (t[i], *(a[i] for a in arrays))
        return entry

    for key in ("position", "velocity", "effort", "payload_desired", "payload_actual", "tracking_error", "tf",
                "internal"):
        if key in d:
            d[key] = order(d[key])
    d["wrench"] = {arm: order(entry) for arm, entry in d["wrench"].items()}
    side_by_side = [("/payload/desired", d["payload_desired"][0]), ("/payload/actual", d["payload_actual"][0]),
                    ("/tracking_error", d["tracking_error"][0])]
    side_by_side += [(f"/wrench/{arm}", entry[0]) for arm, entry in d["wrench"].items()]
    for group in (side_by_side[:3], side_by_side[3:]):
        read = [(name, t) for name, t in group if len(t)]
        for name, t in read[1:]:
            if not np.array_equal(t, read[0][1]):
                raise LogError(f"'{path}': {read[0][0]} and {name} have different message times "
                               f"({len(read[0][1])} and {len(t)} messages); bimanual writes them in step")


def _quat_pose(rows: np.ndarray) -> np.ndarray:
    """(K, 7) position + quaternion (x, y, z, w) rows as (K, 4, 4) transforms."""
    K = rows.shape[0]
    x, y, z, w = rows[:, 3], rows[:, 4], rows[:, 5], rows[:, 6]
    T = np.zeros((K, 4, 4))
    T[:, 0, 0] = 1 - 2 * (y * y + z * z)
    T[:, 0, 1] = 2 * (x * y - z * w)
    T[:, 0, 2] = 2 * (x * z + y * w)
    T[:, 1, 0] = 2 * (x * y + z * w)
    T[:, 1, 1] = 1 - 2 * (x * x + z * z)
    T[:, 1, 2] = 2 * (y * z - x * w)
    T[:, 2, 0] = 2 * (x * z - y * w)
    T[:, 2, 1] = 2 * (y * z + x * w)
    T[:, 2, 2] = 1 - 2 * (x * x + y * y)
    T[:, :3, 3] = rows[:, :3]
    T[:, 3, 3] = 1.0
    return T


def read_log(path: str | os.PathLike[str], *, topics: list[str] | None = None) -> LogData:
    """Reads a bimanual MCAP log into arrays, in bulk (a 120 s log in about a second).

    ``topics`` limits what is decoded (names from :data:`LOG_TOPICS`, wrenches as
    ``/wrench/left``..., where any one arm's reads every arm's, as the wrench arrays hold all
    arms); the fields of topics left out are empty. ``/joint_states`` is always
    read, since its times are ``time_s``. Asking for a topic the log does not have (a
    kinematic-engine run's wrenches) raises :class:`ArgumentError`."""
    from ._core import read_log as _read

    from ._errors import ArgumentError, ArgumentTypeError

    path = _check_log_file(path)
    if topics is not None:
        if isinstance(topics, (str, bytes)) or not hasattr(topics, "__iter__"):
            raise ArgumentTypeError(f"topics: expected a list of topic names, got {topics!r}")
        topics = list(topics)  # once: an iterator would be used up by the checks
        if not all(isinstance(t, str) for t in topics):
            raise ArgumentTypeError(f"topics: expected a list of topic names, got {topics!r}")
        bad = [t for t in topics if t not in LOG_TOPICS and not t.startswith("/wrench/")]
        if bad:
            raise ArgumentError(f"topics: {', '.join(map(repr, bad))} is not a topic read_log decodes "
                                f"(expected {', '.join(LOG_TOPICS)} or /wrench/<arm>)")
    wanted = None if topics is None else sorted(set(topics) | {"/joint_states"})
    d = _read(os.fspath(path), wanted)
    if d["legacy_json"]:
        return _read_json_log(path)
    meta = d["metadata"]
    if "bimanual.run" not in meta:
        raise LogError(f"'{path}' is not a bimanual log (no bimanual.run metadata)")
    _in_time_order(path, d)
    time_s, q = d["position"]
    run_meta = meta["bimanual.run"]
    counts = [len(names) for names in json.loads(run_meta.get("joint_names", "[]"))]
    joint_names = list(d["joint_names"])
    if len(time_s) == 0:
        # A run or loop that ended before its first sample: K = 0 rows, shaped by the metadata.
        if not counts:
            raise LogError(f"'{path}' has no /joint_states messages and no joint names in its metadata")
        q = np.zeros((0, sum(counts)))
        joint_names = [n for names in json.loads(run_meta["joint_names"]) for n in names]
    arms = json.loads(run_meta["arm_names"]) if "arm_names" in run_meta else ["left", "right"]
    unknown = [t for t in topics or () if t.startswith("/wrench/") and t[len("/wrench/"):] not in arms]
    if unknown:
        raise ArgumentError(f"topics: {', '.join(map(repr, unknown))}: this log's arms are "
                            f"{', '.join(arms)} (/wrench/<arm>; any one reads every arm's wrenches)")
    topic_infos = [TopicInfo(*t) for t in d["topics"]]
    logged = {t.topic for t in topic_infos}
    missing = [t for t in topics or () if t not in logged]
    if missing:
        why = " (a kinematic-engine run logs no wrenches or internal force)" if run_meta.get("engine") == "kinematic" else ""
        raise ArgumentError(f"topics: '{path}' has no {', '.join(missing)} topic{why}; it has "
                            f"{', '.join(sorted(logged))}")
    K = len(time_s)
    # Per-arm joint counts from the metadata where the log has them (an even total such as 6 + 8
    # would split evenly and mix the arms' joints).
    if q.shape[1] % len(arms) or len(set(counts)) > 1:
        joints = f"{' and '.join(map(str, counts))} joints" if len(set(counts)) > 1 else f"{q.shape[1]} joints in all"
        raise LogError(f"'{path}': its arms have different joint counts ({joints}); "
                       "LogData holds (K, 2, n) arrays of equal arms only")
    per_arm = lambda a: a.reshape(K, len(arms), q.shape[1] // len(arms))  # noqa: E731
    payload_t, desired = d["payload_desired"]
    _, actual = d["payload_actual"]
    _, err = d["tracking_error"]
    out = LogData(
        path=path, run=run_meta, result=meta.get("bimanual.result", {}), topics=topic_infos, urdf=d["urdf"],
        arm_names=arms, joint_names=joint_names, time_s=time_s, q=per_arm(q),
        qd=per_arm(d["velocity"][1]), effort=per_arm(d["effort"][1]),
        payload_desired=_quat_pose(desired), payload_actual=_quat_pose(actual),
        error_mm=err[:, :3], error_euler_xyz_deg=err[:, 3:], tf_time_s=d["tf"][0],
        payload_time_s=payload_t,
    )
    wrench = d["wrench"]
    if arms and all(a in wrench for a in arms):
        w = np.stack([wrench[a][1] for a in arms], axis=1)  # (K, 2, 12)
        out.wrench_sensor, out.wrench_torso = w[:, :, :6], w[:, :, 6:]
        out.wrench_time_s = wrench[arms[0]][0]
    internal_t, internal = d["internal"]
    if len(internal_t):
        out.internal = internal
        if out.wrench_time_s is None:
            out.wrench_time_s = internal_t
    return out


def _read_json_log(path: Path) -> LogData:
    """Reads a log of bimanual 0.1 (JSON messages) with the ``mcap`` package."""
    make_reader, DecoderFactory = _mcap()

    class _Json(DecoderFactory):
        def decoder_for(self, message_encoding, schema):
            return json.loads if message_encoding == "json" else None

    with _reading(path), open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[_Json()])
        summary = reader.get_summary()
        if summary is None:
            raise LogError(f"'{path}' has no MCAP summary section")
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        counts = summary.statistics.channel_message_counts if summary.statistics else {}
        topics = []
        for cid, ch in sorted(summary.channels.items()):
            sch = summary.schemas.get(ch.schema_id)
            topics.append(TopicInfo(ch.topic, sch.name if sch else "", sch.encoding if sch else "", ch.message_encoding, counts.get(cid, 0)))
        data: dict[str, list] = {}
        urdf = ""
        for schema, channel, message in reader.iter_messages():
            if channel.topic == "/robot_description":
                n = int.from_bytes(message.data[:4], "little")
                urdf = message.data[4:4 + n].decode("utf-8")
                continue
            data.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
    if "bimanual.run" not in meta:
        raise LogError(f"'{path}' is not a bimanual log (no bimanual.run metadata)")
    js = data.get("/joint_states", [])
    if not js:
        raise LogError(f"'{path}' has no /joint_states messages")
    with _reading(path):
        return _arrays(path, meta, topics, urdf, data, js)


def _arrays(path: Path, meta: dict, topics: list[TopicInfo], urdf: str, data: dict, js: list) -> LogData:
    names = [j["name"] for j in js[0][1]["joints"]]
    run_meta = meta["bimanual.run"]
    arms = json.loads(run_meta["arm_names"]) if "arm_names" in run_meta else ["left", "right"]
    K = len(js)
    time_s = np.array([(t - LOG_EPOCH_NS) * 1e-9 for t, _ in js])
    arr = lambda key: np.array([[j.get(key, np.nan) for j in m["joints"]] for _, m in js], dtype=float).reshape(K, len(arms), -1)  # noqa: E731
    poses = lambda topic: _quat_pose(np.array(  # noqa: E731
        [[m["pose"]["position"][k] for k in "xyz"] + [m["pose"]["orientation"][k] for k in "xyzw"]
         for _, m in data.get(topic, [])], dtype=float).reshape(-1, 7))
    err = data.get("/tracking_error", [])
    out = LogData(
        path=path, run=run_meta, result=meta.get("bimanual.result", {}), topics=topics, urdf=urdf,
        arm_names=arms, joint_names=names, time_s=time_s, q=arr("position"), qd=arr("velocity"), effort=arr("effort"),
        payload_desired=poses("/payload/desired"), payload_actual=poses("/payload/actual"),
        error_mm=np.array([[m["position_mm"][k] for k in "xyz"] for _, m in err]),
        error_euler_xyz_deg=np.array([[m["euler_xyz_deg"][k] for k in "xyz"] for _, m in err]),
        tf_time_s=np.array([(t - LOG_EPOCH_NS) * 1e-9 for t, _ in data.get("/tf", [])]),
        payload_time_s=time_s,
    )
    if all(f"/wrench/{a}" in data for a in arms):
        w = lambda key: np.stack([np.array([[m[key][0][k] for k in "xyz"] + [m[key][1][k] for k in "xyz"]  # noqa: E731
                                             for _, m in [(t, {key: (mm[key[0]], mm[key[1]])}) for t, mm in data[f"/wrench/{a}"]]])
                                   for a in arms], axis=1)
        out.wrench_sensor = w(("force", "torque"))
        out.wrench_torso = w(("force_in_torso", "torque_in_torso"))
        out.wrench_time_s = time_s
    if "/internal_force" in data:
        out.internal = np.array([[m["squeeze_n"], m["internal_force_n"], m["internal_moment_nm"]] for _, m in data["/internal_force"]])
    return out


def info(path: str | os.PathLike[str]) -> str:
    """The run's settings, summary table and topics, as text."""
    from ._core import check_log

    make_reader, _ = _mcap()
    path = _check_log_file(path)
    check_log(path)  # the mcap package checks no CRC of what is shown here
    with _reading(path), open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            raise LogError(f"'{path}' has no MCAP summary section")
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    run, result = meta.get("bimanual.run", {}), meta.get("bimanual.result", {})
    st = summary.statistics
    if run:
        lines = [f"{path}: {run.get('package', '?')}",
                 f"scenario {run.get('scenario', '?')}, {run.get('level', '?')} level, {run.get('engine', '?')} "
                 f"engine, {run.get('control_rate_hz', '?')} Hz, status: {result.get('status', 'unknown')}"]
    else:  # another writer's MCAP: what it holds, without a run's settings it does not have
        lines = [f"{path}: an MCAP file, but not a bimanual log (no bimanual.run metadata)"]
    if "log_stopped" in result:
        # The run (or loop) went on after the log stopped: say so, and how much the file holds.
        lines.append(f"the log stopped {result['log_stopped']}; it holds {result.get('samples_logged', '?')} of "
                     f"{result.get('samples', '?')} samples")
    if st:
        dur = (st.message_end_time - st.message_start_time) * 1e-9
        kinds = sorted({c.compression or "none" for c in summary.chunk_indexes}) or ["none"]
        lines.append(f"{st.message_count} messages over {dur:.3f} s, {st.chunk_count} chunks "
                     f"({', '.join(kinds)}), {path.stat().st_size / 1e6:.2f} MB")
    if "bimanual.recovery" in meta:
        rec = meta["bimanual.recovery"]
        skipped = rec.get("bad_chunks", "0")
        lines.append(f"recovered from {rec.get('source', '?')}: {rec.get('chunks', '?')} complete chunk(s), "
                     f"{rec.get('dropped_bytes', '?')} bytes of torn tail dropped"
                     + (f", {skipped} damaged chunk(s) skipped (their messages are missing)" if skipped != "0" else ""))
    if "summary_table" in result:
        lines += ["", result["summary_table"].rstrip()]
    lines += ["", f"{'topic':<22} {'schema':<26} {'encoding':<9} {'messages':>9}"]
    counts = st.channel_message_counts if st else {}
    for cid, ch in sorted(summary.channels.items()):
        sch = summary.schemas.get(ch.schema_id)
        lines.append(f"{ch.topic:<22} {(sch.name if sch else ''):<26} {ch.message_encoding:<9} {counts.get(cid, 0):>9}")
    return "\n".join(lines)


def plot(path: str | os.PathLike[str], out_dir: str | os.PathLike[str], *, dpi: int = 120) -> list[Path]:
    """Writes PNG figures like the paper's from a log: joint angles of each arm, end force and
    torque of each arm (sensor frame; physics logs), and the payload errors, replacing figures of
    the same names in ``out_dir``. Returns the files."""
    try:
        import matplotlib
    except ImportError as exc:
        raise ImportError("plotting needs matplotlib: pip install 'bimanual[plot]'") from exc

    from ._errors import ArgumentError, ArgumentTypeError

    if isinstance(dpi, bool) or not isinstance(dpi, (int, np.integer)):
        raise ArgumentTypeError(f"dpi: expected a whole number of dots per inch, got {dpi!r}")
    if not 10 <= dpi <= 1200:
        raise ArgumentError(f"dpi: expected 10 to 1200 dots per inch, got {dpi}")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = _as_path(out_dir, "out_dir")
    if out.exists() and not out.is_dir():
        raise LogError(f"cannot write figures to '{out}': it exists and is not a directory")
    log = read_log(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LogError(f"cannot create the figure directory '{out}': {exc.strerror or exc}") from exc
    title = f"{log.run.get('scenario', '')}, {log.run.get('level', '')} level, {log.run.get('engine', '')} engine"
    written = []
    for i, arm in enumerate(log.arm_names):
        fig, ax = plt.subplots(figsize=(7, 4))
        for j in range(log.q.shape[2]):
            ax.plot(log.time_s, np.degrees(log.q[:, i, j]), label=f"joint {j + 1}")
        ax.set(xlabel="time (s)", ylabel="joint angle (deg)", title=f"Joint angles of the {arm} arm")
        fig.suptitle(title, fontsize=9, color="0.35")
        ax.grid(alpha=0.3)
        ax.legend(ncol=4, fontsize=8)
        written.append(_save(fig, out / f"joint_angles_{arm}.png", dpi))
        if log.wrench_sensor is not None:
            fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
            for k, ax_name in enumerate("xyz"):
                a1.plot(log.wrench_time_s, log.wrench_sensor[:, i, k], label=f"F{ax_name}")
                a2.plot(log.wrench_time_s, log.wrench_sensor[:, i, 3 + k], label=f"T{ax_name}")
            a1.set(ylabel="force (N)", title=f"End force/torque of the {arm} arm (sensor frame)")
            fig.suptitle(title, fontsize=9, color="0.35")
            a2.set(xlabel="time (s)", ylabel="torque (N·m)")
            for a in (a1, a2):
                a.grid(alpha=0.3)
                a.legend(fontsize=8)
            written.append(_save(fig, out / f"end_wrench_{arm}.png", dpi))
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for k, ax_name in enumerate("xyz"):
        a1.plot(log.payload_time_s, log.error_mm[:, k], label=ax_name)
        a2.plot(log.payload_time_s, log.error_euler_xyz_deg[:, k], label=ax_name)
    a1.set(ylabel="position error (mm)", title="Payload error, desired − actual (torso frame)")
    fig.suptitle(title, fontsize=9, color="0.35")
    a2.set(xlabel="time (s)", ylabel="x-y-z Euler error (deg)")
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    written.append(_save(fig, out / "payload_error.png", dpi))
    if log.internal is not None:
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.plot(log.wrench_time_s, log.internal[:, 0], label="squeeze (N)")
        ax.plot(log.wrench_time_s, log.internal[:, 1], label="|internal force| (N)")
        ax.plot(log.wrench_time_s, log.internal[:, 2], label="|internal moment| (N·m)")
        ax.set(xlabel="time (s)", title="Internal force on the payload")
        fig.suptitle(title, fontsize=9, color="0.35")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        written.append(_save(fig, out / "internal_force.png", dpi))
    return written


def _save(fig, path: Path, dpi: int) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    # Written beside and then moved over the target, so a full disk never leaves a truncated
    # figure under its name (or replaces a good one with it).
    temp = path.with_name(f".{path.name}.{os.getpid()}.partial")
    try:
        fig.savefig(temp, dpi=dpi, format="png")
        os.replace(temp, path)
    except OSError as exc:
        temp.unlink(missing_ok=True)
        raise LogError(f"cannot write figure '{path}': {exc.strerror or exc}") from exc
    finally:
        plt.close(fig)
    return path


@dataclass(frozen=True)
class Recovered:
    """What :func:`recover` wrote (times in s of simulation time)."""

    path: Path
    source: Path
    messages: int
    #: Complete chunks kept, and damaged ones skipped.
    chunks: int
    bad_chunks: int
    start_s: float
    end_s: float
    #: Bytes of the torn tail (the chunk being written when the run died) that were dropped.
    dropped_bytes: int
    #: The source was already a finished log (then nothing was lost).
    was_complete: bool
    #: The source's data section CRC did not match although every chunk's did: one of its
    #: metadata, schema or channel records is damaged, and was copied as it is.
    damaged_outside_chunks: bool = False

    def __str__(self) -> str:
        lost = ("the source was complete" if self.was_complete
                else f"dropped the unfinished last {self.dropped_bytes} bytes")
        bad = f", skipped {self.bad_chunks} damaged chunks" if self.bad_chunks else ""
        if self.damaged_outside_chunks:
            bad += (", but a metadata, schema or channel record of the source is damaged (its data CRC does not "
                    "match): values copied from it may be wrong")
        return (f"recovered {self.messages} messages, t = {self.start_s:.3f} to {self.end_s:.3f} s, "
                f"from {self.chunks} chunk(s) of {self.source} into {self.path} ({lost}{bad})")


def recover(path: str | os.PathLike[str], output: str | os.PathLike[str], *, overwrite: bool = False) -> Recovered:
    """Turns an unfinished log (the ``.<name>.<pid>-<time>.partial`` file a killed run leaves next
    to its target) into a complete, indexed MCAP at ``output``: the header, schemas, channels,
    metadata and every complete chunk's messages are kept (rewritten in zstd chunks, whatever the
    source's compression), the torn tail is dropped, and a
    ``bimanual.recovery`` record (plus a ``bimanual.result`` whose status starts with "recovered
    from a partial log") says so. ``output`` is never replaced unless ``overwrite``.
    Needs no optional package; raises :class:`~bimanual.LogError` (``LogExistsError`` for an
    existing output)."""
    from ._core import recover_log

    source = _as_path(path, "path")
    d = recover_log(os.fspath(source), os.fspath(_as_path(output, "output")), overwrite)
    return Recovered(path=Path(d["output"]), source=source, messages=d["messages"], chunks=d["chunks"],
                     bad_chunks=d["bad_chunks"], start_s=d["start_s"], end_s=d["end_s"],
                     dropped_bytes=d["dropped_bytes"], was_complete=d["was_complete"],
                     damaged_outside_chunks=d["damaged_outside_chunks"])
