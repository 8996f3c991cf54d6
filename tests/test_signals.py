"""The log survives the ways a run ends badly: SIGTERM and Ctrl-C (a complete log, exit 143 or
130), SIGKILL (a .partial file that `bimanual recover` completes), a full disk (the run goes on,
the error says what and where). The CLI runs in a subprocess; every wait is bounded."""

import os
import signal
import subprocess
import sys
import time

import pytest

import bimanual
from bimanual.logs import UnfinishedLogError, recover

#: Bytes the .partial must hold before a signal is sent: about three chunks (~0.8 s of a
#: 1 kHz Rapier run), so the signal lands mid-run with data already on disk.
MID_RUN_BYTES = 1_000_000
#: Long enough (about 4 s of wall time at 30× real time) that no signal arrives after the end.
DURATION_S = 120.0


def _cli(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "bimanual.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


def _default_sigint():
    # A shell starting a background job sets SIGINT to "ignore", and Python then installs no
    # KeyboardInterrupt handler: restore the default so the child behaves as in a terminal.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(tmp_path, log):
    text = bimanual.assets.text("scenarios/paper-rmrc.toml")
    assert "duration_s = 10.0" in text
    scenario = tmp_path / "long.toml"
    scenario.write_text(text.replace("duration_s = 10.0", f"duration_s = {DURATION_S}"))
    return subprocess.Popen([sys.executable, "-m", "bimanual.cli", "run", str(scenario), "--engine", "rapier",
                             "--no-progress", "--log", str(log)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint)


def _partial_of(log):
    return sorted(log.parent.glob(f".{log.name}.*.partial"))


def _wait_mid_run(proc, log, timeout=60.0):
    """The .partial once it holds MID_RUN_BYTES (the run is then well under way)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        parts = _partial_of(log)
        if parts and parts[0].stat().st_size > MID_RUN_BYTES:
            return parts[0]
        if proc.poll() is not None:
            pytest.fail(f"the run ended before it was signalled: {proc.communicate()}")
        time.sleep(0.01)
    proc.kill()
    pytest.fail(f"no .partial of {MID_RUN_BYTES} bytes within {timeout} s")


def _finish(proc, timeout=60.0):
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise


@pytest.mark.parametrize("sig, code, says", [(signal.SIGTERM, 143, "terminated by SIGTERM"),
                                             (signal.SIGINT, 130, "interrupted")])
def test_sigterm_and_ctrl_c_finish_the_log_and_say_where_it_is(tmp_path, sig, code, says):
    log = tmp_path / "run.mcap"
    proc = _start(tmp_path, log)
    _wait_mid_run(proc, log)
    proc.send_signal(sig)
    _, err = _finish(proc)
    assert proc.returncode == code, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"bimanual: {says}") and str(log) in lines[0], err
    assert not _partial_of(log), "the temporary file was moved into place"
    pytest.importorskip("mcap.reader")
    from bimanual.logs import read_log

    data = read_log(log)
    assert data.result["status"].startswith("interrupted at t =")
    assert 0.5 < data.time_s[-1] < DURATION_S
    # Every control period up to the interruption, none missing.
    assert len(data.time_s) == round(data.time_s[-1] * 1000) + 1


def test_sigkill_leaves_a_partial_log_that_recover_completes(tmp_path):
    log = tmp_path / "run.mcap"
    proc = _start(tmp_path, log)
    partial = _wait_mid_run(proc, log)
    proc.send_signal(signal.SIGKILL)
    _finish(proc)
    assert proc.returncode == -signal.SIGKILL
    assert not log.exists() and _partial_of(log) == [partial]

    info = _cli("info", partial)
    assert info.returncode == 2 and "Traceback" not in info.stderr
    assert info.stderr.strip() == (f"bimanual: {partial} is an unfinished log (the run was killed); "
                                   f"recover it with: bimanual recover {partial} -o OUT.mcap")

    out = tmp_path / "recovered.mcap"
    done = _cli("recover", partial, "-o", out)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("recovered ") and str(out) in done.stdout
    # The CLI never replaces its output unless asked.
    again = _cli("recover", partial, "-o", out)
    assert again.returncode == 2 and "exists" in again.stderr and len(again.stderr.strip().splitlines()) == 1

    report = recover(partial, tmp_path / "api.mcap")
    # Everything but the chunk being written at the kill (about 0.3 MB, 0.25 s of this run).
    assert report.messages > 0 and report.chunks >= 3 and not report.was_complete
    assert report.dropped_bytes < 600_000, report
    assert report.end_s > 0.5

    pytest.importorskip("mcap.reader")
    from bimanual.logs import info as log_info, read_log

    data = read_log(out)
    assert data.result["status"].startswith("recovered from a partial log")
    assert data.run["engine"] == "rapier"
    assert data.time_s[-1] == pytest.approx(report.end_s, abs=1e-3)
    assert len(data.time_s) == round(data.time_s[-1] * 1000) + 1
    assert data.wrench_sensor.shape == (len(data.time_s), 2, 6)
    assert "recovered from" in log_info(out)


def test_info_says_an_unfinished_log_needs_recovery_in_process(tmp_path):
    src = tmp_path / "whole.mcap"
    bimanual.run("paper-rmpc", control_rate_hz=100, log=src, progress=False)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(src.read_bytes()[: src.stat().st_size // 2])
    with pytest.raises(UnfinishedLogError, match="bimanual recover"):
        bimanual.logs.info(cut)


def _mount_tmpfs(path, size):
    path.mkdir()
    try:
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True,
                           timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        pytest.skip("mount is not available")
    if r.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here (needs root): {r.stderr.decode().strip()}")


def test_a_full_disk_loses_the_log_not_the_run(tmp_path):
    disk = tmp_path / "small"
    _mount_tmpfs(disk, "2m")  # a 10 s Rapier log is about 12 MB
    try:
        with pytest.raises(bimanual.LogError) as exc:
            bimanual.run("paper-rmrc", engine="rapier", log=disk / "run.mcap", progress=False)
        message = str(exc.value)
        assert "No space left on device" in message and "bimanual recover" in message
        # The run finished: its result is on the error (run() attaches it).
        assert len(exc.value.result) == 10_001
        parts = _partial_of(disk / "run.mcap")
        assert len(parts) == 1 and str(parts[0]) in message
        # What reached the disk is recoverable (onto another file system).
        report = recover(parts[0], tmp_path / "saved.mcap")
        assert report.messages > 0 and 0 < report.end_s < 10
    finally:
        subprocess.run(["umount", str(disk)], capture_output=True, timeout=30)


def test_ctrl_c_is_answered_within_a_second_however_long_the_run(tmp_path):
    # run() hands Rust about 0.1 s of steps at a time; it used to hand 1/200 of the run, 9 s
    # of a day-long Rapier run, before Ctrl-C could be seen.
    import _thread
    import threading

    day = bimanual.Scenario.load("paper-rmrc").with_values({"trajectory.hold_s": 86_390.0})
    interrupted_at = []

    def interrupt():
        interrupted_at.append(time.perf_counter())
        _thread.interrupt_main()

    timer = threading.Timer(1.0, interrupt)
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            bimanual.run(day, level="velocity", engine="rapier", record="summary", progress=False)
        answered = time.perf_counter()
    finally:
        timer.cancel()
    assert interrupted_at, "the run ended before the interrupt"
    assert answered - interrupted_at[0] < 1.0, f"Ctrl-C answered after {answered - interrupted_at[0]:.2f} s"


def _children(pid):
    """Pids whose parent is `pid` (from /proc)."""
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(entry))
    return out


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigterm_ends_a_sweep_like_ctrl_c_and_leaves_no_worker_behind(tmp_path):
    # A review: SIGTERM (a batch scheduler's time limit) killed the sweep at once with no table,
    # and its pool workers lived on, re-parented, holding the output pipe open.
    study = tmp_path / "study.toml"
    study.write_text(f'scenario = "paper-rmrc"\nengine = "rapier"\n[grid]\n"trajectory.duration_s" = [{DURATION_S}]\n'
                     '"payload.mass_kg" = [5.0, 6.0, 7.0, 8.0]\n')
    out, logs = tmp_path / "table.csv", tmp_path / "logs"
    logs.mkdir()
    proc = subprocess.Popen([sys.executable, "-m", "bimanual.cli", "sweep", str(study), "-o", str(out), "--workers", "2",
                             "--log-dir", str(logs), "--no-progress"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint)
    deadline = time.monotonic() + 120
    while not any(p.stat().st_size > MID_RUN_BYTES for p in logs.glob(".*.partial")):
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"the sweep ended (or never logged) before it was signalled: {proc.communicate()}")
        time.sleep(0.05)
    workers = _children(proc.pid)
    assert workers
    proc.send_signal(signal.SIGTERM)
    _, err = _finish(proc, timeout=120)
    assert proc.returncode == 143, err
    assert "sweep interrupted" in err and "Traceback" not in err, err
    assert out.exists()
    deadline = time.monotonic() + 10
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [w for w in workers if _alive(w)], "a worker outlived the sweep"
    # The runs in flight were interrupted like a Ctrl-C: complete logs, nothing left partial.
    assert not list(logs.glob(".*.partial"))
    assert list(logs.glob("*.mcap"))
