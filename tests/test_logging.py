"""MCAP logs read back with the Python mcap package and mcap-protobuf-support (independently of
bimanual's own reader): topics, schemas, counts, times, the URDF, the /tf tree, values against
the RunResult, interruption, overwriting, figures; and bad inputs: one-line CLI errors, LogError
from the readers, log targets checked before the run."""

import _thread
import json
import os
import sys
import threading
from collections import defaultdict

import numpy as np
import pytest

import bimanual

mcap_reader = pytest.importorskip("mcap.reader")
protobuf_decoder = pytest.importorskip("mcap_protobuf.decoder")
from bimanual.logs import LOG_EPOCH_NS, info, plot, read_log  # noqa: E402


@pytest.fixture(scope="module")
def rapier_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("logs") / "rmac.mcap"
    result = bimanual.run("paper-rmac", level="acceleration", engine="rapier", log=path, log_tf_rate_hz=50, progress=False)
    return path, result


def read_all(path):
    with open(path, "rb") as f:
        r = mcap_reader.make_reader(f)
        summary = r.get_summary()
        messages = [(ch.topic, sch, msg) for sch, ch, msg in r.iter_messages(log_time_order=True)]
        meta = {m.name: dict(m.metadata) for m in r.iter_metadata()}
    return summary, messages, meta


_DECODERS = {}


def decode(schema, msg):
    """A protobuf message decoded from the schema stored in the file."""
    if schema.id not in _DECODERS:
        _DECODERS[schema.id] = protobuf_decoder.DecoderFactory().decoder_for("protobuf", schema)
    return _DECODERS[schema.id](msg.data)


def stamp_ns(ts) -> int:
    return ts.seconds * 1_000_000_000 + ts.nanos


EXPECTED = {
    "/robot_description": ("std_msgs/String", "ros1msg", "ros1"),
    "/tf": ("foxglove.FrameTransforms", "protobuf", "protobuf"),
    "/joint_states": ("foxglove.JointStates", "protobuf", "protobuf"),
    "/wrench/left": ("bimanual.WrenchStamped", "protobuf", "protobuf"),
    "/wrench/right": ("bimanual.WrenchStamped", "protobuf", "protobuf"),
    "/payload/desired": ("foxglove.PoseInFrame", "protobuf", "protobuf"),
    "/payload/actual": ("foxglove.PoseInFrame", "protobuf", "protobuf"),
    "/tracking_error": ("bimanual.TrackingError", "protobuf", "protobuf"),
    "/internal_force": ("bimanual.InternalForce", "protobuf", "protobuf"),
    "/scene": ("foxglove.SceneUpdate", "protobuf", "protobuf"),
}


def test_every_topic_with_its_schema_encoding_and_count(rapier_log):
    path, result = rapier_log
    summary, messages, meta = read_all(path)
    topics = {ch.topic: ch for ch in summary.channels.values()}
    assert set(topics) == set(EXPECTED)
    for topic, (schema, schema_encoding, encoding) in EXPECTED.items():
        ch = topics[topic]
        sch = summary.schemas[ch.schema_id]
        assert (sch.name, sch.encoding, ch.message_encoding) == (schema, schema_encoding, encoding), topic
    counts = defaultdict(int)
    for topic, _, _ in messages:
        counts[topic] += 1
    K = len(result)  # 10 001 samples: t = 0 and every 1 ms control period
    tf_ticks = (K - 1) // 20 + 1  # 50 Hz of a 1 kHz run
    payload_ticks = (K - 1) // 10 + 1  # the payload group's default 100 Hz
    payload_topics = ("/payload/desired", "/payload/actual", "/tracking_error")
    for topic in EXPECTED:
        want = (1 if topic == "/robot_description" else tf_ticks if topic in ("/tf", "/scene")
                else payload_ticks if topic in payload_topics else K)
        assert counts[topic] == want, (topic, counts[topic], want)
    assert summary.statistics.message_count == sum(counts.values())
    # The protobuf schemas are FileDescriptorSets that define the message they are named after.
    from google.protobuf import descriptor_pb2

    for sch in summary.schemas.values():
        if sch.encoding == "protobuf":
            fds = descriptor_pb2.FileDescriptorSet.FromString(sch.data)
            package, _, name = sch.name.rpartition(".")
            assert any(f.package == package and name in [m.name for m in f.message_type] for f in fds.file), sch.name
    run = meta["bimanual.run"]
    assert (run["scenario"], run["level"], run["engine"]) == ("paper-rmac", "acceleration", "rapier")
    assert json.loads(run["gains"])["acceleration_kp_per_s2"] == 400.0 and json.loads(run["physics"])["pgs_iterations"] == 1
    assert run["package"].startswith("bimanual ")
    assert meta["bimanual.result"]["status"] == "complete"


def test_times_are_sim_time_and_match_the_timestamps(rapier_log):
    path, _ = rapier_log
    _, messages, _ = read_all(path)
    last = defaultdict(lambda: -1)
    for topic, sch, msg in messages:
        assert msg.publish_time == msg.log_time
        assert msg.log_time > last[topic], topic
        last[topic] = msg.log_time
        if topic == "/robot_description":
            assert msg.log_time == LOG_EPOCH_NS
            continue
        d = decode(sch, msg)
        if topic == "/tf":
            stamps = [t.timestamp for t in d.transforms]
        elif topic == "/scene":
            stamps = [e.timestamp for e in d.entities]
        else:
            stamps = [d.timestamp]
        assert stamps
        for s in stamps:
            assert stamp_ns(s) == msg.log_time, topic
    assert max(last.values()) == LOG_EPOCH_NS + 10_000_000_000


def test_the_logged_urdf_names_the_logged_joints_and_tf_is_one_tree(rapier_log):
    path, _ = rapier_log
    log = read_log(path)
    assert log.urdf == bimanual.assets.text("robots/humanoid.urdf")
    robot = bimanual.Robot.from_urdf_string(log.urdf, arms={"left": ("torso", "left_tool"), "right": ("torso", "right_tool")})
    assert log.joint_names == robot.arm("left").joint_names + robot.arm("right").joint_names
    _, messages, _ = read_all(path)
    tf = next(decode(sch, m) for t, sch, m in messages if t == "/tf").transforms
    parent = {}
    for t in tf:
        assert t.child_frame_id not in parent, "a frame with two parents"
        parent[t.child_frame_id] = t.parent_frame_id
    for frame in parent:
        seen, f = set(), frame
        while f in parent:
            assert f not in seen, "a loop in /tf"
            seen.add(f)
            f = parent[f]
        assert f == "torso"
    urdf_links = {"left_tool", "right_tool", "left_ft_sensor", "right_ft_sensor", "left_link7", "payload"}
    assert urdf_links <= set(parent)


def test_logged_values_equal_the_run_result(rapier_log):
    path, r = rapier_log
    log = read_log(path)
    # Log times are whole nanoseconds; the record's are k·Δt in floating point.
    np.testing.assert_array_equal(np.round(log.time_s * 1e9), np.round(r.time_s * 1e9))
    # The payload group at its default 100 Hz: every 10th control period of 1 ms.
    np.testing.assert_array_equal(log.payload_time_s, log.time_s[::10])
    np.testing.assert_array_equal(log.wrench_time_s, log.time_s)
    np.testing.assert_array_equal(log.q, r.q)
    np.testing.assert_array_equal(log.qd, r.qd)
    np.testing.assert_array_equal(log.effort, r.joint_torque)
    np.testing.assert_array_equal(log.wrench_sensor, r.wrench_sensor)
    np.testing.assert_array_equal(log.wrench_torso, r.wrench_torso)
    np.testing.assert_array_equal(log.internal[:, 0], r.squeeze_n)
    # Poses travel as quaternions: equal to rounding.
    np.testing.assert_allclose(log.payload_actual, r.payload_actual[::10], atol=1e-15)
    np.testing.assert_allclose(log.payload_desired, r.payload_desired[::10], atol=1e-15)
    np.testing.assert_allclose(log.error_mm, 1e3 * r.error[::10, :3], atol=1e-12)
    assert log.summary["internal"]["peak_squeeze_n"] == pytest.approx(r.summary().internal["peak_squeeze_n"])


def test_kinematic_runs_log_the_kinematic_topics(tmp_path):
    path = tmp_path / "kin.mcap"
    r = bimanual.run("paper-rmrc", level="velocity", log=path, log_tf_rate_hz=100, progress=False)
    assert r.log_path == path
    summary, messages, _ = read_all(path)
    topics = {ch.topic for ch in summary.channels.values()}
    assert topics == set(EXPECTED) - {"/wrench/left", "/wrench/right", "/internal_force"}
    assert sum(1 for t, _, _ in messages if t == "/tf") == 10000 // 10 + 1
    log = read_log(path)
    np.testing.assert_array_equal(log.q, r.q)
    assert np.isnan(log.effort).all() and log.wrench_sensor is None


def test_an_existing_log_is_never_overwritten_unless_asked(tmp_path):
    path = tmp_path / "keep.mcap"
    path.write_bytes(b"precious")
    with pytest.raises(bimanual.LogExistsError) as info_:
        bimanual.run("paper-rmpc", log=path, progress=False)
    assert isinstance(info_.value, FileExistsError) and "overwrite" in str(info_.value)
    assert path.read_bytes() == b"precious"
    assert list(tmp_path.iterdir()) == [path], "no temporary file left behind"
    bimanual.run("paper-rmpc", control_rate_hz=100, log=path, overwrite=True, progress=False)
    assert read_log(path).run["scenario"] == "paper-rmpc"
    with pytest.raises(bimanual.LogError, match="cannot create log file"):
        bimanual.run("paper-rmpc", log=tmp_path / "no" / "such" / "dir.mcap", progress=False)


def test_an_interrupted_run_leaves_a_readable_log(tmp_path):
    path = tmp_path / "interrupted.mcap"
    long = bimanual.Scenario.from_string(bimanual.Scenario.load("paper-rmrc").text.replace("duration_s = 10.0", "duration_s = 600.0"))
    timer = threading.Timer(0.5, _thread.interrupt_main)
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt) as exc:
            bimanual.run(long, log=path, progress=False)
    finally:
        timer.cancel()
    notes = getattr(exc.value, "__notes__", [])
    assert any(str(path) in n for n in notes), notes
    log = read_log(path)
    assert log.result["status"].startswith("interrupted at t =")
    assert 0 < log.time_s[-1] < 600
    assert len(log.time_s) == int(round(log.time_s[-1] * 1000)) + 1


def test_a_failing_run_keeps_its_log_and_says_where(tmp_path):
    path = tmp_path / "failed.mcap"
    # Holdable at rest (45 kg), lost in a 0.2 s motion.
    text = (bimanual.Scenario.load("paper-rmac").text.replace("mass_kg = 10.0", "mass_kg = 45.0")
            .replace("duration_s = 10.0", "duration_s = 0.2"))
    with pytest.raises(bimanual.SimulationError) as exc:
        bimanual.run(bimanual.Scenario.from_string(text), level="position", engine="rapier", log=path, progress=False)
    assert str(path) in str(exc.value) and exc.value.log_path == str(path)
    assert 0 < exc.value.time_s < 0.2
    log = read_log(path)
    assert log.result["status"].startswith("failed:") and "exceeds the limit" in log.result["status"]


def test_info_and_plots(rapier_log, tmp_path, capsys):
    path, _ = rapier_log
    text = info(path)
    assert "status: complete" in text and "/wrench/left" in text and "max |position error| (mm)" in text
    files = plot(path, tmp_path / "figs")
    names = sorted(p.name for p in files)
    assert names == ["end_wrench_left.png", "end_wrench_right.png", "internal_force.png", "joint_angles_left.png",
                     "joint_angles_right.png", "payload_error.png"]
    for p in files:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
    for dpi, error in [(0, bimanual.ArgumentError), (100_000, bimanual.ArgumentError), (True, bimanual.ArgumentTypeError),
                       ("x", bimanual.ArgumentTypeError)]:
        with pytest.raises(error, match="dpi: expected"):
            plot(path, tmp_path / "figs", dpi=dpi)
    from bimanual.cli import main

    assert main(["info", str(path)]) == 0 and "foxglove.JointStates" in capsys.readouterr().out
    assert main(["plot", str(path), "-o", str(tmp_path / "cli")]) == 0
    assert main(["layout", "-o", str(tmp_path / "layout.json")]) == 0
    layout = json.loads((tmp_path / "layout.json").read_text())
    assert "3D!bimanual" in layout["configById"] and layout["configById"]["3D!bimanual"]["layers"]["robot"]["topic"] == "/robot_description"


def test_the_layout_plots_topics_the_log_has(rapier_log):
    path, _ = rapier_log
    summary, _, _ = read_all(path)
    topics = {ch.topic for ch in summary.channels.values()}
    layout = json.loads(bimanual.assets.text("foxglove/bimanual-layout.json"))
    for key, cfg in layout["configById"].items():
        for p in cfg.get("paths", []):
            topic = p["value"].split(".", 1)[0]
            assert topic in topics, (key, topic)


def test_a_log_target_that_appears_during_the_run_is_not_replaced_and_the_result_survives(tmp_path):
    path = tmp_path / "race.mcap"
    long = bimanual.Scenario.from_string(bimanual.Scenario.load("paper-rmrc").text.replace("duration_s = 10.0", "duration_s = 30.0"))
    timer = threading.Timer(0.05, lambda: path.write_bytes(b"someone else's"))
    timer.start()
    with pytest.raises(bimanual.LogError, match="appeared during the run") as exc:
        bimanual.run(long, level="velocity", log=path, progress=False)
    timer.cancel()
    assert path.read_bytes() == b"someone else's"
    assert len(exc.value.result) == 30_001
    kept = [p for p in tmp_path.iterdir() if p.name.endswith(".partial")]
    assert len(kept) == 1 and str(kept[0]) in str(exc.value)
    assert read_log(kept[0]).result["status"] == "complete"


# --- Bad inputs: one-line CLI errors, LogError from the readers, targets checked before the run.

@pytest.fixture(scope="module")
def small_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("small") / "small.mcap"
    bimanual.run("paper-rmpc", control_rate_hz=100, log=path, progress=False)
    return path


def test_the_log_readers_take_paths_as_run_does_and_name_a_wrong_type(small_log, tmp_path):
    # A review: None or an int gave Python's own TypeError, and bytes (which run(log=) takes)
    # could not be read back.
    L = bimanual.logs
    assert L.read_log(os.fsencode(small_log)).q.shape[0] == 1001
    for call, name in [(lambda: L.read_log(None), "path"), (lambda: L.info(3), "path"),
                       (lambda: L.plot(small_log, None), "out_dir"), (lambda: L.recover(None, tmp_path / "o"), "path"),
                       (lambda: L.recover(small_log, None), "output")]:
        with pytest.raises(bimanual.ArgumentTypeError, match=rf"^{name}: expected a path \(str or os.PathLike\), got"):
            call()


def test_a_figure_that_cannot_be_written_whole_leaves_the_old_one(small_log, tmp_path):
    # A review: on a full disk `plot` left a truncated PNG under the figure's name, over a good one.
    import resource
    import signal
    import subprocess

    figs = tmp_path / "figs"
    figs.mkdir()
    (figs / "joint_angles_left.png").write_bytes(b"the old figure")

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (8_000, 8_000))

    r = subprocess.run([sys.executable, "-m", "bimanual.cli", "plot", str(small_log), "-o", str(figs)],
                       capture_output=True, text=True, timeout=120, preexec_fn=limit)
    assert r.returncode == 2 and "cannot write figure" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert (figs / "joint_angles_left.png").read_bytes() == b"the old figure"
    assert sorted(p.name for p in figs.iterdir()) == ["joint_angles_left.png"]


def _bad_inputs(tmp, small_log):
    """(name, argv, text the one error line must contain) for every bad input the CLI meets."""
    (tmp / "notes.txt").write_text("not a log")
    (tmp / "empty.mcap").write_bytes(b"")
    cut = tmp / "cut.mcap"
    cut.write_bytes(small_log.read_bytes()[:2000])
    (tmp / "taken.json").write_text("{}")
    (tmp / "link.json").symlink_to("taken.json")
    (tmp / "dangling.json").symlink_to("gone.json")
    (tmp / "figs-file").write_text("")
    os.mkfifo(tmp / "fifo.mcap")  # reading one waited for a writer forever (a review)
    return [
        ("info missing", ["info", tmp / "missing.mcap"], "No such file"),
        ("info a pipe", ["info", tmp / "fifo.mcap"], "is not a regular file"),
        ("plot a pipe", ["plot", tmp / "fifo.mcap", "-o", tmp / "figs"], "is not a regular file"),
        ("recover a pipe", ["recover", tmp / "fifo.mcap", "-o", tmp / "out.mcap"], "is not a regular file"),
        ("info directory", ["info", tmp], "is a directory"),
        ("info not mcap", ["info", tmp / "notes.txt"], "not an MCAP file"),
        ("info empty", ["info", tmp / "empty.mcap"], "is empty"),
        ("info unfinished", ["info", cut], "is an unfinished log (the run was killed); recover it with: bimanual recover"),
        ("plot missing", ["plot", tmp / "missing.mcap", "-o", tmp / "figs"], "No such file"),
        ("plot output is a file", ["plot", small_log, "-o", tmp / "figs-file"], "not a directory"),
        ("layout output exists", ["layout", "-o", tmp / "taken.json"], "--overwrite"),
        ("layout output is a directory", ["layout", "-o", tmp, "--overwrite"], "is a directory"),
        ("layout missing directory", ["layout", "-o", tmp / "no" / "layout.json"], "does not exist"),
        ("layout output is a symbolic link", ["layout", "-o", tmp / "link.json", "--overwrite"],
         "link.json is a symbolic link (to taken.json); only regular files are replaced"),
        ("layout output is a dangling symbolic link", ["layout", "-o", tmp / "dangling.json"],
         "is a dangling symbolic link (to gone.json)"),
        ("recover missing", ["recover", tmp / "missing.partial", "-o", tmp / "out.mcap"], "cannot open"),
        ("recover output exists", ["recover", small_log, "-o", tmp / "taken.json"], "exists"),
        ("recover not mcap", ["recover", tmp / "notes.txt", "-o", tmp / "out.mcap"], "not an MCAP file"),
        ("run empty log path", ["run", "paper-rmpc", "--no-progress", "--log", ""], "log path is empty"),
        ("run log is a directory", ["run", "paper-rmpc", "--no-progress", "--log", tmp], "is a directory"),
        ("run log directory missing", ["run", "paper-rmpc", "--no-progress", "--log", tmp / "no" / "x.mcap"], "does not exist"),
        ("run log exists", ["run", "paper-rmpc", "--no-progress", "--log", tmp / "taken.json"], "exists"),
    ]


def test_every_bad_input_is_one_line_on_stderr_and_exit_2(tmp_path, small_log, capsys):
    from bimanual.cli import main

    for name, argv, says in _bad_inputs(tmp_path, small_log):
        code = main([str(a) for a in argv])
        out, err = capsys.readouterr()
        lines = err.strip().splitlines()
        assert code == 2, (name, err)
        assert len(lines) == 1 and lines[0].startswith("bimanual: ") and says in lines[0], (name, err)
        assert "Traceback" not in err + out, name
    assert (tmp_path / "taken.json").read_text() == "{}", "an existing output is never replaced"
    assert not (tmp_path / "gone.json").exists(), "nothing is written through a dangling link"


def test_the_cli_errors_are_one_line_in_a_subprocess_too(tmp_path):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "bimanual.cli", "info", str(tmp_path / "missing.mcap")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr


def test_the_cli_shows_the_runs_table_when_its_log_fails_on_a_full_disk(tmp_path):
    # A review: the run went on without its log, as documented, but the CLI printed only the
    # error, so a finished run's results were lost. A file-size limit stands in for a full disk.
    import resource
    import signal
    import subprocess

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG from write(), not a kill
        resource.setrlimit(resource.RLIMIT_FSIZE, (300_000, 300_000))

    r = subprocess.run([sys.executable, "-m", "bimanual.cli", "run", "paper-rmrc", "--log", str(tmp_path / "x.mcap"),
                        "--no-progress"], capture_output=True, text=True, timeout=120, preexec_fn=limit)
    assert r.returncode == 2, r.stderr
    assert r.stdout.startswith("paper-rmrc: velocity level, kinematic engine, 1000 Hz, 10 s"), r.stdout
    assert "max closed-chain residual (mm, deg)" in r.stdout and "log written" not in r.stdout
    assert r.stderr.startswith("bimanual: LogError: at t = ") and "writing the log failed: File too large" in r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert not (tmp_path / "x.mcap").exists() and len(list(tmp_path.glob(".x.mcap.*.partial"))) == 1


@pytest.mark.parametrize("module, command, extra", [("matplotlib", "plot", "'bimanual[plot]'"),
                                                    ("mcap.reader", "info", "'bimanual[plot]'"),
                                                    ("matplotlib", "plot-sweep", "'bimanual[plot]'")])
def test_a_missing_optional_dependency_names_the_extra(monkeypatch, small_log, tmp_path, capsys, module, command, extra):
    from bimanual.cli import main

    monkeypatch.setitem(sys.modules, module, None)  # makes `import module` raise ImportError
    argv = [command, str(small_log)] + {"plot": ["-o", str(tmp_path / "figs")],
                                        "plot-sweep": ["--value", "v", "--x", "x"]}.get(command, [])
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"pip install {extra}" in err, err


def test_read_log_raises_log_error_and_nothing_else(tmp_path, small_log):
    (tmp_path / "notes.txt").write_text("not a log")
    garbled = bytearray(small_log.read_bytes())
    middle = len(garbled) // 3
    garbled[middle:middle + 4000] = b"\xff" * 4000
    (tmp_path / "garbled.mcap").write_bytes(bytes(garbled))
    (tmp_path / "cut.mcap").write_bytes(small_log.read_bytes()[:-100])
    cases = {tmp_path / "missing.mcap": "No such file", tmp_path: "is a directory", tmp_path / "notes.txt": "not an MCAP",
             tmp_path / "garbled.mcap": "cannot read log", tmp_path / "cut.mcap": "unfinished log"}
    for path, says in cases.items():
        # info reads only the summary, which the garbled chunk leaves intact
        for reader in (read_log,) if path.name == "garbled.mcap" else (read_log, info):
            with pytest.raises(bimanual.LogError, match=says) as exc:
                reader(path)
            assert str(path) in str(exc.value)
    with pytest.raises(bimanual.logs.UnfinishedLogError):
        read_log(tmp_path / "cut.mcap")


def test_log_targets_are_checked_before_the_run_starts(tmp_path):
    # The Simulation constructor fails: no step runs with a log that could not be written.
    from bimanual._core import Simulation

    scenario = bimanual.Scenario.load("paper-rmpc")
    robot = bimanual.Robot.humanoid()
    (tmp_path / "file").write_text("")
    (tmp_path / "dangling.mcap").symlink_to(tmp_path / "gone.mcap")
    cases = {"": "log path is empty", str(tmp_path): "is a directory", str(tmp_path / "file" / "x.mcap"): "is not a directory",
             str(tmp_path / "no" / "x.mcap"): "does not exist",
             str(tmp_path / "dangling.mcap"): f"dangling symbolic link \\(to '{tmp_path / 'gone.mcap'}'\\)"}
    for target, says in cases.items():
        with pytest.raises(bimanual.LogError, match=says):
            Simulation(robot, scenario, level="position", log=target)
    with pytest.raises(bimanual.LogExistsError):
        Simulation(robot, scenario, level="position", log=str(tmp_path / "file"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dangling.mcap", "file"], "nothing left behind"


def test_recover_of_a_finished_log_keeps_everything(tmp_path, small_log):
    out = tmp_path / "copy.mcap"
    report = bimanual.logs.recover(small_log, out)
    assert report.was_complete and report.dropped_bytes == 0 and report.path == out
    a, b = read_log(small_log), read_log(out)
    np.testing.assert_array_equal(a.q, b.q)
    assert b.result["status"] == "complete"
    with pytest.raises(bimanual.LogExistsError):
        bimanual.logs.recover(small_log, out)


LEGACY = __import__("pathlib").Path(__file__).parent / "data" / "legacy-json-0.1.mcap"


def test_json_logs_of_release_0_1_still_read():
    """A 1 s Rapier log written by bimanual 0.1 (JSON messages, 100 Hz control), kept as a file."""
    log = read_log(LEGACY)
    assert log.run["engine"] == "rapier" and log.result["status"] == "complete"
    assert log.q.shape == (101, 2, 7) and log.wrench_sensor.shape == (101, 2, 6) and log.internal.shape == (101, 3)
    np.testing.assert_allclose(log.time_s[[0, -1]], [0.0, 1.0])
    np.testing.assert_array_equal(log.payload_time_s, log.time_s)
    # Against the JSON itself, decoded here.
    _, messages, _ = read_all(LEGACY)
    js = [json.loads(m.data) for t, _, m in messages if t == "/joint_states"]
    assert log.q[50, 1, 3] == js[50]["joints"][7 + 3]["position"]
    err = [json.loads(m.data) for t, _, m in messages if t == "/tracking_error"]
    assert log.error_mm[-1, 2] == err[-1]["position_mm"]["z"]
    actual = [json.loads(m.data)["pose"] for t, _, m in messages if t == "/payload/actual"]
    assert log.payload_actual.shape == (101, 4, 4)
    assert log.payload_actual[60, 1, 3] == actual[60]["position"]["y"]
    R = log.payload_actual[:, :3, :3]
    np.testing.assert_allclose(R @ R.transpose(0, 2, 1), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    assert "foxglove.JointStates" in info(LEGACY)


def test_read_log_decodes_only_the_topics_asked_for(rapier_log):
    path, r = rapier_log
    some = read_log(path, topics=["/internal_force"])
    np.testing.assert_array_equal(some.q, r.q)  # /joint_states is always read
    np.testing.assert_array_equal(some.internal[:, 0], r.squeeze_n)
    assert some.wrench_sensor is None and some.payload_actual.shape == (0, 4, 4) and len(some.tf_time_s) == 0


def test_read_log_refuses_a_topic_the_log_does_not_have(tmp_path):
    # A review: wrenches asked of a kinematic log came back as None, as if not asked for.
    path = tmp_path / "kin.mcap"
    bimanual.run("paper-rmrc", control_rate_hz=100, log=path, progress=False)
    for topic in ("/wrench/left", "/internal_force"):
        with pytest.raises(bimanual.ArgumentError, match=rf"topics: '.*kin.mcap' has no {topic} topic \(a kinematic-engine "
                           r"run logs no wrenches or internal force\); it has /joint_states, "):
            read_log(path, topics=[topic])
    assert read_log(path, topics=["/tf"]).tf_time_s.size > 0


def test_each_topic_group_keeps_its_rate_and_its_own_times(tmp_path):
    path = tmp_path / "rates.mcap"
    r = bimanual.run("paper-rmac", level="acceleration", engine="rapier", log=path,
                     log_rate_hz={"joints": 500, "wrenches": None, "payload": 100, "tf": 50}, progress=False)
    log = read_log(path)
    assert len(r) == 10001
    np.testing.assert_allclose(log.time_s, r.time_s[::2], atol=1e-12)
    np.testing.assert_allclose(log.wrench_time_s, r.time_s, atol=1e-12)
    np.testing.assert_allclose(log.payload_time_s, r.time_s[::10], atol=1e-12)
    np.testing.assert_allclose(log.tf_time_s, r.time_s[::20], atol=1e-12)
    np.testing.assert_array_equal(log.q, r.q[::2])
    np.testing.assert_array_equal(log.wrench_sensor, r.wrench_sensor)
    assert json.loads(log.run["log_rates_hz"]) == {"joints": 500.0, "wrenches": None, "payload": 100.0, "tf": 50.0}
    assert json.loads(log.run["log_rates_kept_hz"]) == {"joints": 500.0, "wrenches": 1000.0, "payload": 100.0, "tf": 50.0}
    with pytest.raises(ValueError, match="unknown log rate group 'joint'"):
        bimanual.run("paper-rmac", log=tmp_path / "x.mcap", log_rate_hz={"joint": 10}, progress=False)
    with pytest.raises(ValueError, match=r"log_rate_hz\[\"tf\"\]"):
        bimanual.run("paper-rmac", log=tmp_path / "x.mcap", log_rate_hz={"tf": -1}, progress=False)
    assert not (tmp_path / "x.mcap").exists()
    # A rate given twice, or with nothing to apply to, is said (a review: one was silently used).
    with pytest.raises(bimanual.ArgumentError, match=r"the /tf rate is given twice"):
        bimanual.run("paper-rmac", log=tmp_path / "x.mcap", log_tf_rate_hz=30, log_rate_hz={"tf": 10}, progress=False)
    with pytest.raises(bimanual.ArgumentError, match=r"log rates \(log_rate_hz, log_tf_rate_hz; --log-rate, --tf-rate\) "
                       r"apply to a log file or the live view: give a log path \(log=, --log\), or pass live=True"):
        bimanual.run("paper-rmac", log_rate_hz={"joints": 100}, progress=False)
    # Any mapping is a mapping (a review: MappingProxyType was refused), anything else a type error.
    import types

    r2 = bimanual.run("paper-rmpc", log=tmp_path / "m.mcap", log_rate_hz=types.MappingProxyType({"joints": 100}),
                      control_rate_hz=200, progress=False)
    assert json.loads(read_log(r2.log_path).run["log_rates_hz"])["joints"] == 100.0
    with pytest.raises(bimanual.ArgumentTypeError, match=r"log_rate_hz: expected a dict of group to Hz"):
        bimanual.run("paper-rmac", log=tmp_path / "x.mcap", log_rate_hz=[("joints", 100)], progress=False)
    assert not (tmp_path / "x.mcap").exists()
    # So are a file's options without a file (they were silently ignored).
    for kw in ({"overwrite": True}, {"log_compression": "lz4"}, {"log_compression": "none", "live": True, "live_port": 0}):
        with pytest.raises(bimanual.ArgumentError, match=r"apply to a log file: give a log path \(log=, --log\)"):
            bimanual.run("paper-rmac", progress=False, **kw)
    c = bimanual.Controller("paper-rmrc", level="velocity")
    c.reset(c.initial_q)
    # open_log's own keywords, not run()'s or the CLI's (a review: it named --log-compression).
    with pytest.raises(bimanual.ArgumentError, match=r"^overwrite and a compression other than zstd apply to a log "
                       r"file: give a path as well$"):
        c.open_log(live=True, live_port=0, overwrite=True)
    with pytest.raises(bimanual.ArgumentError, match=r"^live_host and live_port apply to the live view: pass "
                       r"live=True as well$"):
        c.open_log(tmp_path / "y.mcap", live_port=0)
    with pytest.raises(bimanual.ArgumentError, match=r"^the /tf rate is given twice \(tf_rate_hz and"):
        c.open_log(tmp_path / "y.mcap", tf_rate_hz=10, log_rate_hz={"tf": 10})
    assert not (tmp_path / "y.mcap").exists()
    with pytest.raises(bimanual.ArgumentError, match="overwrite applies to the runs' log files: give log_dir"):
        bimanual.sweep("paper-rmrc", {"payload.mass_kg": [5.0]}, executor="serial", overwrite=True)


def test_a_damaged_chunk_is_a_log_error_never_wrong_numbers_and_bad_topics_are_refused(tmp_path, rapier_log):
    path, _ = rapier_log
    data = bytearray(path.read_bytes())
    # Flip bytes inside the first chunk's compressed data (after the header, metadata, schemas).
    with open(path, "rb") as f:
        first = mcap_reader.make_reader(f).get_summary().chunk_indexes[0]
    for offset in (first.chunk_start_offset + 200, first.chunk_start_offset + 5000):
        bad = bytearray(data)
        for k in range(10):
            bad[offset + k] ^= 0x5A
        damaged = tmp_path / f"damaged{offset}.mcap"
        damaged.write_bytes(bytes(bad))
        with pytest.raises(bimanual.LogError, match=str(damaged.name)):
            read_log(damaged)
    with pytest.raises(bimanual.ArgumentTypeError, match="list of topic names"):
        read_log(path, topics="/tf")
    with pytest.raises(bimanual.ArgumentError, match="'/nonexistent' is not a topic"):
        read_log(path, topics=["/tf", "/nonexistent"])
    with pytest.raises(bimanual.ArgumentTypeError, match="list of topic names"):
        read_log(path, topics=5)
    with pytest.raises(bimanual.ArgumentError, match="'/wrench/bogus', '/wrench/': this log's arms are left, right"):
        read_log(path, topics=["/wrench/bogus", "/wrench/"])
    # One arm's wrench topic reads both arms' (the arrays hold both); an iterator is read once.
    full = read_log(path)
    some = read_log(path, topics=iter(["/wrench/left"]))
    np.testing.assert_array_equal(some.wrench_sensor, full.wrench_sensor)
    np.testing.assert_array_equal(some.wrench_torso, full.wrench_torso)
    assert len(some.payload_time_s) == 0


def test_any_damaged_byte_of_an_lz4_log_is_a_log_error_or_its_data(tmp_path):
    # A hostile review's fuzz: one byte inside an lz4 chunk's compressed data could decode to a
    # record length near 2^63, and reading the log panicked or aborted the interpreter (mcap
    # patch 6; about 5 % of single-byte changes did). 400 bytes spread over the first chunk.
    path = tmp_path / "lz4.mcap"
    bimanual.run("paper-rmrc", control_rate_hz=100, engine="rapier", log=path, log_compression="lz4", progress=False)
    good = path.read_bytes()
    with open(path, "rb") as f:
        first = mcap_reader.make_reader(f).get_summary().chunk_indexes[0]
    damaged = tmp_path / "damaged.mcap"
    errors = 0
    stride = max(1, first.chunk_length // 400)
    for at in range(first.chunk_start_offset, first.chunk_start_offset + first.chunk_length, stride):
        for flip in (0x80, 0xFF):
            bad = bytearray(good)
            bad[at] ^= flip
            damaged.write_bytes(bytes(bad))
            try:
                read_log(damaged)
            except bimanual.LogError:
                errors += 1
    assert errors > 0


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_each_compression_reads_back_bit_for_bit_by_both_readers(tmp_path, compression):
    path = tmp_path / f"{compression}.mcap"
    r = bimanual.run("paper-rmac", level="acceleration", engine="rapier", log=path, log_compression=compression,
                     progress=False)
    with open(path, "rb") as f:
        chunks = mcap_reader.make_reader(f).get_summary().chunk_indexes
    assert chunks and {c.compression for c in chunks} == {"" if compression == "none" else compression}
    _, _, meta = read_all(path)
    assert meta["bimanual.run"]["log_compression"] == compression
    assert f"chunks ({compression})" in info(path)
    log = read_log(path)
    np.testing.assert_array_equal(log.q, r.q)
    np.testing.assert_array_equal(log.wrench_sensor, r.wrench_sensor)
    # The independent reader decodes every message of the file, /joint_states equal to the run's.
    _, messages, _ = read_all(path)
    joints = [decode(s, m) for t, s, m in messages if t == "/joint_states"]
    assert len(joints) == len(r.time_s)
    np.testing.assert_array_equal([j.position for j in joints[-1].joints], np.concatenate([r.q[-1, 0], r.q[-1, 1]]))


def test_a_bad_compression_is_an_argument_error_before_anything_is_written(tmp_path):
    with pytest.raises(bimanual.ArgumentError, match=r'log_compression: expected "zstd", "lz4" or "none", got "gzip"'):
        bimanual.run("paper-rmpc", log=tmp_path / "x.mcap", log_compression="gzip", progress=False)
    with pytest.raises(bimanual.ArgumentTypeError, match="log_compression"):
        bimanual.run("paper-rmpc", log=tmp_path / "x.mcap", log_compression=3, progress=False)
    assert not (tmp_path / "x.mcap").exists()
    c = bimanual.Controller("paper-rmrc", level="velocity")
    c.reset(c.initial_q)
    with pytest.raises(bimanual.ArgumentError, match=r'^compression: expected'):
        c.open_log(tmp_path / "y.mcap", compression="LZ4")
    # None is refused, not read as the default: pandas and h5py take compression=None as none.
    with pytest.raises(bimanual.ArgumentError, match=r'log_compression=None: give "zstd" \(the default\), "lz4" or "none"'):
        bimanual.run("paper-rmpc", log=tmp_path / "x.mcap", log_compression=None, progress=False)
    with pytest.raises(bimanual.ArgumentError, match=r'^compression=None: give'):
        c.open_log(tmp_path / "y.mcap", compression=None)
    assert not (tmp_path / "x.mcap").exists() and not (tmp_path / "y.mcap").exists()
    # Omitted, it is zstd, as documented.
    with c.open_log(tmp_path / "y.mcap"):
        pass
    assert read_all(tmp_path / "y.mcap")[2]["bimanual.run"]["log_compression"] == "zstd"


def _with_damaged_chunk(path, index, out):
    """A copy of the log at `path`, at `out`, with 10 bytes flipped inside its chunk `index`."""
    with open(path, "rb") as f:
        chunk = mcap_reader.make_reader(f).get_summary().chunk_indexes[index]
    bad = bytearray(path.read_bytes())
    for k in range(10):
        bad[chunk.chunk_start_offset + 5000 + k] ^= 0x5A
    out.write_bytes(bytes(bad))
    return out


def test_recovering_a_finished_log_with_a_damaged_chunk_says_what_is_missing(tmp_path, rapier_log):
    # A review: the recovered file said "complete" (the run's own status) and its recovery
    # record "the run stopped after t = 10 s", with 0.2 s of messages silently gone.
    path, run = rapier_log
    damaged = _with_damaged_chunk(path, 2, tmp_path / "damaged.mcap")
    out = tmp_path / "out.mcap"
    report = bimanual.logs.recover(damaged, out)
    assert report.bad_chunks == 1 and report.was_complete
    log = read_log(out)
    assert log.result["status"] == "complete (the log was recovered: 1 damaged chunk(s) skipped, so their messages " \
        "are missing and the times have gaps)"
    assert log.run == read_log(path).run
    assert 0 < len(log.time_s) < len(run.time_s) and np.diff(log.time_s).max() > 0.05
    _, _, meta = read_all(out)
    assert meta["bimanual.recovery"]["status"].startswith("recovered from a finished log: 1 damaged chunk(s) skipped")
    assert "1 damaged chunk(s) skipped (their messages are missing)" in info(out)


def test_recovering_a_log_whose_first_chunk_is_damaged_says_so(tmp_path, rapier_log):
    path, _ = rapier_log
    damaged = _with_damaged_chunk(path, 0, tmp_path / "damaged.mcap")
    with pytest.raises(bimanual.LogError, match=r"damaged chunk\(s\), the first among them"):
        bimanual.logs.recover(damaged, tmp_path / "out.mcap")
    assert not (tmp_path / "out.mcap").exists()


def test_a_changed_metadata_record_is_damage_not_a_number(small_log, tmp_path):
    # A review: "samples":1001 changed to 9001 inside bimanual.result read back as 9001; the
    # data section's CRC was written but never checked.
    data = small_log.read_bytes()
    assert data.count(b'"samples":1001') == 1
    bad = tmp_path / "edited.mcap"
    bad.write_bytes(data.replace(b'"samples":1001', b'"samples":9001'))
    for call in (read_log, info):
        with pytest.raises(bimanual.LogError, match=r"it is damaged: the data section's CRC does not match"):
            call(bad)
    assert read_log(small_log).summary["samples"] == 1001


def _rewrite(source, target, keep=lambda messages: messages):
    """Rewrites a bimanual log with the `mcap` package's own writer, its messages as `keep`
    orders or thins them (another MCAP writer's file)."""
    from mcap.writer import Writer

    with open(source, "rb") as f:
        reader = mcap_reader.make_reader(f)
        summary = reader.get_summary()
        metadata = list(reader.iter_metadata())
        attachments = list(reader.iter_attachments())
        messages = [(channel.id, m) for _, channel, m in reader.iter_messages()]
    with open(target, "wb") as f:
        w = Writer(f)
        w.start()
        schema_ids = {sid: w.register_schema(s.name, s.encoding, s.data) for sid, s in summary.schemas.items()}
        channel_ids = {cid: w.register_channel(c.topic, c.message_encoding, schema_ids.get(c.schema_id, 0), c.metadata)
                       for cid, c in summary.channels.items()}
        for cid, m in keep(messages):
            w.add_message(channel_ids[cid], m.log_time, m.data, m.publish_time, m.sequence)
        for meta in metadata:
            w.add_metadata(meta.name, meta.metadata)
        for a in attachments:
            w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        w.finish()


def test_the_layout_file_gets_the_mode_a_plain_write_would(tmp_path):
    # Written through mkstemp, it was 0600 whatever the umask (a review).
    from bimanual.cli import main

    old = os.umask(0o022)
    try:
        assert main(["layout", "-o", str(tmp_path / "layout.json")]) == 0
    finally:
        os.umask(old)
    assert (tmp_path / "layout.json").stat().st_mode & 0o777 == 0o644



def test_the_layout_goes_to_standard_output_with_a_dash(tmp_path, capsys, monkeypatch):
    # `-o -` wrote a file named "-" (a review).
    from bimanual.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(["layout", "-o", "-", "--engine", "kinematic"]) == 0
    assert json.loads(capsys.readouterr().out) == json.loads(bimanual.assets.text("foxglove/bimanual-layout-kinematic.json"))
    assert not (tmp_path / "-").exists()


def test_a_log_from_another_writer_reads_in_time_order_or_says_what_is_wrong(tmp_path, small_log):
    # Another MCAP writer may store messages out of log-time order; read_log returned them
    # unsorted, and arrays of topics read side by side misaligned when one topic had fewer
    # messages (a review).
    ours = read_log(small_log)
    backwards = tmp_path / "backwards.mcap"
    _rewrite(small_log, backwards, lambda messages: messages[::-1])
    theirs = read_log(backwards)
    np.testing.assert_array_equal(theirs.time_s, ours.time_s)
    np.testing.assert_array_equal(theirs.q, ours.q)
    np.testing.assert_array_equal(theirs.payload_actual, ours.payload_actual)
    thinned = tmp_path / "thinned.mcap"
    with open(small_log, "rb") as f:
        actual = next(c.id for c in mcap_reader.make_reader(f).get_summary().channels.values()
                      if c.topic == "/payload/actual")
    def every_other_actual(messages):
        kept, seen = [], 0
        for c, m in messages:
            if c == actual:
                seen += 1
                if seen % 2:
                    continue
            kept.append((c, m))
        return kept

    _rewrite(small_log, thinned, every_other_actual)
    with pytest.raises(bimanual.LogError, match="/payload/desired and /payload/actual have different message times"):
        read_log(thinned)


def test_info_on_another_writers_mcap_says_it_is_not_a_bimanual_log(tmp_path):
    # A review: it printed "scenario ?, ? level, ? engine" as if the run's settings were unknown.
    from mcap.writer import Writer

    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        channel = w.register_channel("/chatter", "json", w.register_schema("Msg", "jsonschema", b"{}"))
        w.add_message(channel, log_time=1, data=b"{}", publish_time=1)
        w.finish()
    text = info(path)
    assert text.startswith(f"{path}: an MCAP file, but not a bimanual log (no bimanual.run metadata)"), text
    assert "?" not in text and "/chatter" in text
    with pytest.raises(bimanual.LogError, match="not a bimanual log"):
        read_log(path)


def test_a_log_still_being_written_says_so(tmp_path):
    # A review: read_log on the temporary file of a loop's open log said "is not an MCAP file
    # (it is empty)", and later "the run was killed", while the run was alive.
    from bimanual.logs import UnfinishedLogError, read_log

    c = bimanual.Controller("paper-rmrc", level="velocity")
    c.reset(c.initial_q)
    with c.open_log(tmp_path / "open.mcap") as log:
        log.write(0.0, c.initial_q)
        (partial,) = tmp_path.glob(".open.mcap.*.partial")
        with pytest.raises(UnfinishedLogError, match=rf"still being written by process {os.getpid()}, or its run "
                                                     "was killed"):
            read_log(partial)
    # A temporary file whose writer is gone: the run was killed.
    dead = tmp_path / f".gone.mcap.{2**22 + 12345}-1.partial"
    dead.write_bytes(b"")
    with pytest.raises(UnfinishedLogError, match=r"unfinished log \(the run was killed\) and holds no complete record "
                                                 r"yet; there is nothing to recover"):
        read_log(dead)


def test_a_loops_log_that_runs_out_of_disk_says_so_at_the_next_write(tmp_path):
    # A review: after ENOSPC the remaining 19,400 ControllerLog.write calls returned None and only
    # close() raised, so a long loop ran for hours unlogged. A file-size limit stands in for a
    # full disk.
    import resource
    import signal
    import subprocess

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (300_000, 300_000))

    code = f"""
import bimanual
c = bimanual.Controller("paper-rmrc", level="velocity")
c.reset(c.initial_q)
log = c.open_log({str(tmp_path / "loop.mcap")!r})
for k in range(20000):
    q = c.step(k * c.period_s).q
    try:
        log.write(k * c.period_s, q)
    except bimanual.LogError as e:
        print("refused at", k, e)
        break
else:
    print("never refused")
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, preexec_fn=limit)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("refused at") and "writing the log failed: File too large" in r.stdout, r.stdout
    assert "the samples from here on are not logged" in r.stdout
    assert int(r.stdout.split()[2]) < 5000  # within a few batches of the failure, not at close
