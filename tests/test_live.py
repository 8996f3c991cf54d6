"""The live view: a WebSocket client (the ``websockets`` package, speaking Foxglove's
``foxglove.sdk.v1`` protocol as the Foxglove app does) connects to a run on loopback, subscribes,
and receives ``/joint_states`` and ``/tf`` with Foxglove's schemas; a client connecting late gets
the robot description. Messages are decoded from the schemas the server advertises (protobuf
FileDescriptorSets), with Google's protobuf runtime, not bimanual's code."""

from __future__ import annotations

import base64
import json
import struct
import warnings

import numpy as np
import pytest

import bimanual
from bimanual import LogError
from bimanual._core import Simulation

sync_client = pytest.importorskip("websockets.sync.client")
pytest.importorskip("google.protobuf")

SUBPROTOCOL = "foxglove.sdk.v1"


def short(engine_seconds: float = 1.0) -> bimanual.Scenario:
    text = bimanual.Scenario.load("paper-rmrc").text.replace("duration_s = 10.0", f"duration_s = {engine_seconds}")
    return bimanual.Scenario.from_string(text)


def connect(port: int):
    return sync_client.connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], open_timeout=10)


class Client:
    """A minimal Foxglove WebSocket client on an open connection: advertisements,
    subscriptions, message data."""

    def __init__(self, ws):
        self.ws = ws
        assert self.ws.subprotocol == SUBPROTOCOL
        self.channels: dict[str, dict] = {}
        self.subscribed: dict[int, str] = {}
        while "/joint_states" not in self.channels:
            self._handle(self.ws.recv(timeout=10))

    def _handle(self, frame) -> tuple[str, int, bytes] | None:
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg["op"] == "advertise":
                for ch in msg["channels"]:
                    self.channels[ch["topic"]] = ch
            return None
        assert frame[0] == 1, f"binary opcode {frame[0]}"  # message data
        sub, log_time = struct.unpack_from("<IQ", frame, 1)
        return self.subscribed[sub], log_time, frame[13:]

    def subscribe(self, *topics: str) -> None:
        subs = []
        for i, topic in enumerate(topics, start=len(self.subscribed) + 1):
            self.subscribed[i] = topic
            subs.append({"id": i, "channelId": self.channels[topic]["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def receive(self, until, timeout_s: float = 10.0) -> list[tuple[str, int, bytes]]:
        """Messages until ``until(messages)`` holds."""
        got: list[tuple[str, int, bytes]] = []
        while not until(got):
            m = self._handle(self.ws.recv(timeout=timeout_s))
            if m is not None:
                got.append(m)
        return got

    def decoder(self, topic: str):
        """A protobuf class for the topic, built from the advertised schema."""
        from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

        ch = self.channels[topic]
        assert (ch["encoding"], ch["schemaEncoding"]) == ("protobuf", "protobuf"), ch
        fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(ch["schema"]))
        pool = descriptor_pool.DescriptorPool()
        for f in fds.file:
            pool.Add(f)
        return message_factory.GetMessageClass(pool.FindMessageTypeByName(ch["schemaName"]))



def description(data: bytes) -> str:
    n = struct.unpack_from("<I", data)[0]
    return data[4:4 + n].decode()


def test_a_client_receives_joint_states_and_tf_with_foxglove_schemas_and_late_clients_get_the_robot():
    sim = Simulation(None, short(), level="velocity", engine="rapier", live=True, live_port=0)
    port = sim.live_port
    assert isinstance(port, int) and port > 0
    with connect(port) as ws:
        client = Client(ws)
        assert client.channels["/joint_states"]["schemaName"] == "foxglove.JointStates"
        assert client.channels["/tf"]["schemaName"] == "foxglove.FrameTransforms"
        assert client.channels["/wrench/left"]["schemaName"] == "bimanual.WrenchStamped"
        assert client.channels["/robot_description"]["schemaName"] == "std_msgs/String"
        # The description last: receiving it means every subscription before it is in place.
        client.subscribe("/joint_states", "/tf", "/wrench/left", "/robot_description")
        urdf = client.receive(lambda got: any(t == "/robot_description" for t, _, _ in got))
        assert "<robot" in description(urdf[-1][2])
        sim.advance(100)
        got = client.receive(lambda got: sum(t == "/joint_states" for t, _, _ in got) >= 100)
        JointStates = client.decoder("/joint_states")
        FrameTransforms = client.decoder("/tf")
        Wrench = client.decoder("/wrench/left")
        joints = [(t, JointStates.FromString(d)) for topic, t, d in got if topic == "/joint_states"]
        assert len(joints[0][1].joints) == 14 and joints[0][1].joints[0].name == "left_j1"
        for log_time, js in joints:
            stamp = js.timestamp.seconds * 1_000_000_000 + js.timestamp.nanos
            assert stamp == log_time, "the message's timestamp is its log time"
        times = [t for t, _ in joints]
        assert times == sorted(times) and len(set(times)) == len(times)
        tf = [FrameTransforms.FromString(d) for topic, _, d in got if topic == "/tf"]
        assert tf, "/tf streams at its own rate"
        children = {t.child_frame_id for t in tf[0].transforms}
        assert {"payload", "payload_desired", "left_link7"} <= children, children
        w = [Wrench.FromString(d) for topic, _, d in got if topic == "/wrench/left"]
        assert w and w[-1].frame_id == "left_ft_sensor" and abs(w[-1].force_in_torso.z) > 1.0

        with connect(port) as late_ws:
            late = Client(late_ws)
            late.subscribe("/robot_description")
            again = late.receive(lambda got: len(got) >= 1)
            assert again[0][0] == "/robot_description" and description(again[0][2]) == description(urdf[-1][2])
    assert sim.finish_log("complete") is None, "a live view only writes no file"


def test_a_live_run_with_a_file_writes_the_same_log():
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "run.mcap"
        result = bimanual.run("paper-rmrc", level="velocity", control_rate_hz=50, log=path, live=True, live_port=0,
                              progress=False)
        assert Path(result.log_path) == path
        log = bimanual.logs.read_log(path)
        assert len(log.time_s) == len(result) == 501


def test_a_taken_port_is_a_log_error_before_the_run_and_live_options_need_live():
    first = Simulation(None, short(), level="velocity", live=True, live_port=0)
    try:
        with pytest.raises(LogError, match=f"cannot listen on 127.0.0.1:{first.live_port}"):
            Simulation(None, short(), level="velocity", live=True, live_port=first.live_port)
    finally:
        first.finish_log("complete")
    with pytest.raises(ValueError, match="live=True"):
        Simulation(None, short(), level="velocity", live_port=9000)
    with pytest.raises(ValueError, match="live_port"):
        Simulation(None, short(), level="velocity", live=True, live_port=70000)


def test_your_own_loop_serves_live_through_its_log():
    ctl = bimanual.Controller("paper-rmrc")
    ctl.reset(ctl.initial_q)
    log = ctl.open_log(live=True, live_port=0)
    assert log.path is None and log.live_port > 0 and "live_port=" in repr(log)
    with connect(log.live_port) as ws:
        client = Client(ws)
        client.subscribe("/joint_states", "/robot_description")
        client.receive(lambda got: any(t == "/robot_description" for t, _, _ in got))
        q = ctl.initial_q
        for k in range(5):
            log.write(0.01 * k, q)
        got = client.receive(lambda got: sum(t == "/joint_states" for t, _, _ in got) >= 5)
        JointStates = client.decoder("/joint_states")
        js = [JointStates.FromString(d) for t, _, d in got if t == "/joint_states"]
        assert [round(m.timestamp.nanos / 1e7) for m in js] == [0, 1, 2, 3, 4]
    assert log.close() is None


def test_open_log_checks_its_arguments_like_run_and_refuses_times_the_log_cannot_stamp(tmp_path):
    ctl = bimanual.Controller("paper-rmrc")
    ctl.reset(ctl.initial_q)
    for kwargs, error in [({"live": True, "live_port": True}, bimanual.ArgumentTypeError),
                          ({"live": True, "live_port": 70000}, ValueError),
                          ({"live": 1}, bimanual.ArgumentTypeError),
                          ({"tf_rate_hz": "5", "live": True}, bimanual.ArgumentTypeError)]:
        with pytest.raises(error):
            ctl.open_log(tmp_path / "never.mcap", **kwargs)
    assert not (tmp_path / "never.mcap").exists()
    with ctl.open_log(tmp_path / "times.mcap") as log:
        log.write(0.0, ctl.initial_q)
        with pytest.raises(ValueError, match="at least 1 ns"):
            log.write(1e-10, ctl.initial_q)
        log.write(0.01, ctl.initial_q)
    assert len(bimanual.logs.read_log(tmp_path / "times.mcap").time_s) == 2


def _read_until_closed(ws, into: list, timeout_s: float = 10.0) -> None:
    """Receives message data into ``into`` (topic-less: (subscription, log time)) until the
    server closes the connection."""
    from websockets.exceptions import ConnectionClosed

    try:
        while True:
            frame = ws.recv(timeout=timeout_s)
            if not isinstance(frame, str) and frame[0] == 1:
                into.append(struct.unpack_from("<IQ", frame, 1))
    except ConnectionClosed:
        pass


def test_a_reading_client_gets_every_message_up_to_the_end_of_the_run():
    # The SDK's stop closes connections at once, dropping what is queued: the viewer froze on a
    # state before the run's last (a review saw the last /joint_states at 1.86-1.98 s of 2 s).
    import threading

    sim = Simulation(None, short(2.0), level="velocity", engine="kinematic", live=True, live_port=0)
    with connect(sim.live_port) as ws:
        client = Client(ws)
        client.subscribe("/joint_states", "/robot_description")
        client.receive(lambda got: any(t == "/robot_description" for t, _, _ in got))
        got: list = []
        reader = threading.Thread(target=_read_until_closed, args=(ws, got))
        reader.start()
        while not sim.done:
            sim.advance(100)
        sim.finish_log("complete")
        reader.join(timeout=15)
        assert not reader.is_alive(), "the server never closed the connection"
    joints = [t for sub, t in got if client.subscribed[sub] == "/joint_states"]
    start = 1_767_225_600_000_000_000  # the log epoch (bimanual.logs.LOG_EPOCH_NS)
    assert joints and joints[-1] - start == 2_000_000_000, "the last sample is the run's end, t = 2 s"


def test_a_client_that_stops_reading_is_disconnected_after_the_run():
    # The SDK's close handshake has no timeout: a client that stopped reading kept its server
    # connection (and a few MB of queued messages) for as long as the process lived.
    sim = Simulation(None, short(1.0), level="velocity", engine="kinematic", live=True, live_port=0)
    with sync_client.connect(f"ws://127.0.0.1:{sim.live_port}", subprotocols=[SUBPROTOCOL],
                             open_timeout=10, max_queue=1) as ws:
        client = Client(ws)
        client.subscribe("/joint_states", "/tf")
        while not sim.done:  # nobody reads meanwhile
            sim.advance(200)
        sim.finish_log("complete")
        got: list = []
        _read_until_closed(ws, got, timeout_s=10.0)  # returns once the server has let go


def test_a_viewer_there_at_the_end_sees_the_runs_last_instant():
    # A review: samples nobody watches never reach the writer, and the end of the log re-sent
    # the last one the writer had (mid-run, when the first viewer left) to a viewer there at
    # the end: the 3D view jumped back to t = 0.5 s of a 1 s run.
    import threading

    sim = Simulation(None, short(1.0), level="velocity", engine="kinematic", live=True, live_port=0)
    with connect(sim.live_port) as ws:
        first = Client(ws)
        first.subscribe("/joint_states", "/tf", "/robot_description")
        first.receive(lambda got: any(t == "/robot_description" for t, _, _ in got))
        sim.advance(50)
        first.receive(lambda got: sum(t == "/joint_states" for t, _, _ in got) >= 50)
    while not sim.done:  # nobody watching
        sim.advance(100)
    with connect(sim.live_port) as ws:
        late = Client(ws)
        topics = ("/joint_states", "/tf", "/payload/actual", "/tracking_error")
        late.subscribe(*topics, "/robot_description")
        late.receive(lambda got: any(t == "/robot_description" for t, _, _ in got))
        got: list = []
        reader = threading.Thread(target=_read_until_closed, args=(ws, got))
        reader.start()
        sim.finish_log("complete")
        reader.join(timeout=15)
        assert not reader.is_alive(), "the server never closed the connection"
    start = 1_767_225_600_000_000_000  # the log epoch (bimanual.logs.LOG_EPOCH_NS)
    for topic in topics:
        times = [t - start for sub, t in got if late.subscribed[sub] == topic]
        assert times == [1_000_000_000], (topic, times)


def test_decimated_topics_keep_the_files_phase_when_a_client_joins_late():
    # /tf goes out at 50 Hz: on multiples of 20 ms, as in a file, whenever the client joined
    # (an unwatched live view skips samples, and counting only what it kept shifted the phase).
    sim = Simulation(None, short(1.0), level="velocity", engine="kinematic", live=True, live_port=0)
    sim.advance(137)
    with connect(sim.live_port) as ws:
        client = Client(ws)
        client.subscribe("/tf", "/robot_description")
        client.receive(lambda got: any(t == "/robot_description" for t, _, _ in got))
        sim.advance(300)
        got = client.receive(lambda got: sum(t == "/tf" for t, _, _ in got) >= 10)
    sim.finish_log("complete")
    start = 1_767_225_600_000_000_000  # the log epoch (bimanual.logs.LOG_EPOCH_NS)
    tf = [t - start for topic, t, _ in got if topic == "/tf"]
    assert all(t % 20_000_000 == 0 for t in tf), tf[:5]


def test_a_value_the_log_cannot_hold_stops_a_live_only_view_with_an_error():
    ctl = bimanual.Controller("paper-rmrc")
    ctl.reset(ctl.initial_q)
    q = ctl.initial_q
    log = ctl.open_log(live=True, live_port=0)
    log.write(0.0, q)
    with pytest.raises(LogError, match=r"velocity of joint 'left_j1' of the left arm \(= 1e200\) cannot be logged"):
        log.write(0.01, q, {"left": np.full(7, 1e200), "right": np.zeros(7)})
    with pytest.raises(LogError, match="the log stopped earlier"):
        log.write(0.02, q)
    with pytest.raises(LogError, match=r"velocity of joint 'left_j1' of the left arm \(= 1e200\).*live view stopped"):
        log.close()


@pytest.mark.parametrize("host", ["", "not a host", "256.1.1.1", "127.0.0.1:9999", "127.0.0.1 ", "0", "a\0b", "\udc80",
                                  "224.0.0.1", "255.255.255.255", "ff02::1"])
def test_a_live_host_that_is_not_an_address_is_an_argument_error(host):
    with pytest.raises(bimanual.ArgumentError, match="live_host"):
        Simulation(None, short(), level="velocity", live=True, live_host=host, live_port=0)


def test_a_live_view_beyond_loopback_warns_that_anyone_can_connect():
    # A review: "0.0.0.0" served with no word that the protocol has no authentication.
    with pytest.warns(UserWarning, match="served to anyone who can reach this machine"):
        sim = Simulation(None, short(), level="velocity", live=True, live_host="0.0.0.0", live_port=0)
    sim.finish_log("complete")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Simulation(None, short(), level="velocity", live=True, live_host="127.0.0.1", live_port=0).finish_log("complete")
