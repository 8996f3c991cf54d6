"""The shipped Foxglove layouts, as Foxglove reads them: every key is one Foxglove's own layout
types define (the ``foxglove.layouts`` module of the Foxglove SDK, generated from the app's
schemas), and every plot path resolves to a number in the messages of a real log of that engine,
decoded by ``mcap-protobuf-support`` (not by bimanual's reader)."""

from __future__ import annotations

import dataclasses
import json
import re

import pytest

import bimanual

fl = pytest.importorskip("foxglove.layouts")
pytest.importorskip("mcap_protobuf.decoder")

LAYOUTS = {"rapier": "foxglove/bimanual-layout.json", "kinematic": "foxglove/bimanual-layout-kinematic.json"}


def keys(cls) -> set[str]:
    """The JSON keys of one of Foxglove's layout types (each field set to a placeholder)."""
    dummy = cls(**{f.name: 0 for f in dataclasses.fields(cls)})
    return set(dummy._to_dict())


# The top-level keys of a layout file the Foxglove app exports (configById + mosaic layout).
TOP_LEVEL = {"configById", "globalVariables", "userNodes", "playbackConfig", "layout"}


def layout(engine: str) -> dict:
    return json.loads(bimanual.assets.text(LAYOUTS[engine]))


@pytest.mark.parametrize("engine", sorted(LAYOUTS))
def test_every_key_is_a_foxglove_layout_key(engine):
    doc = layout(engine)
    assert set(doc) <= TOP_LEVEL, set(doc) - TOP_LEVEL
    assert set(doc["playbackConfig"]) == {"speed"}
    three_d = doc["configById"]["3D!bimanual"]
    assert set(three_d) <= keys(fl.ThreeDeeConfig), set(three_d) - keys(fl.ThreeDeeConfig)
    assert set(three_d["scene"]) <= keys(fl.BaseRendererSceneSettings)
    assert set(three_d["scene"]["transforms"]) <= keys(fl.BaseRendererTransforms)
    assert "axisSize" in three_d["scene"]["transforms"], "axisScale is the legacy name"
    assert set(three_d["cameraState"]) <= keys(fl.ThreeDeeCameraState)
    layers = three_d["layers"]
    assert set(layers["grid"]) <= keys(fl.BaseRendererGridLayerSettings)
    urdf = layers["robot"]
    assert set(urdf) <= keys(fl.BaseRendererUrdfLayerSettings), (
        set(urdf) - keys(fl.BaseRendererUrdfLayerSettings))
    assert (urdf["layerId"], urdf["sourceType"], urdf["topic"], urdf["controlMode"]) == (
        "foxglove.Urdf", "topic", "/robot_description", "transforms")
    for settings in three_d["topics"].values():
        assert set(settings) <= keys(fl.BaseRendererBaseSettings)
    plot_keys = keys(fl.PlotConfig) | {"foxglovePanelTitle"}
    series_keys = keys(fl.PlotSeries)
    plots = {k: v for k, v in doc["configById"].items() if k.startswith("Plot!")}
    assert plots
    for key, cfg in plots.items():
        assert set(cfg) <= plot_keys, (key, set(cfg) - plot_keys)
        assert "title" not in cfg and cfg["foxglovePanelTitle"], f"{key} would show as 'Plot'"
        for series in cfg["paths"]:
            assert set(series) <= series_keys, (key, set(series) - series_keys)


def panels_in(node) -> set[str]:
    """Every panel id a mosaic layout (or a tab's) places."""
    if isinstance(node, str):
        return {node}
    return panels_in(node["first"]) | panels_in(node["second"])


@pytest.mark.parametrize("engine", sorted(LAYOUTS))
def test_every_panel_is_placed_and_every_placed_panel_configured(engine):
    doc = layout(engine)
    placed = panels_in(doc["layout"])
    for tab in doc["configById"]["Tab!plots"]["tabs"]:
        placed |= panels_in(tab["layout"])
    assert placed == set(doc["configById"]), placed ^ set(doc["configById"])


# /topic.field.field, /topic.list[:]{name=="value"}.field
PATH = re.compile(r'^(?P<topic>/[\w/]+)\.(?P<rest>.+)$')
STEP = re.compile(r'^(?P<field>\w+)(\[:\]\{(?P<key>\w+)=="(?P<value>[^"]*)"\})?$')


def resolve(message, rest: str):
    """The value a Foxglove message path names (the subset the layouts use)."""
    value = message
    for step in rest.split("."):
        m = STEP.match(step)
        assert m, f"unsupported path step {step!r}"
        value = getattr(value, m["field"])
        if m["key"]:
            matches = [item for item in value if str(getattr(item, m["key"])) == m["value"]]
            assert len(matches) == 1, f"{m['key']}=={m['value']!r} matches {len(matches)} items"
            value = matches[0]
    return value


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    out = {}
    for engine in LAYOUTS:
        path = tmp_path_factory.mktemp(engine) / "run.mcap"
        bimanual.run("paper-rmac", engine=engine, log=path, record="summary", progress=False)
        out[engine] = path
    return out


def first_messages(path) -> dict:
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    first, decoders = {}, {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if channel.message_encoding != "protobuf" or channel.topic in first:
                continue  # the robot description is ROS 1 text, not plotted
            if schema.id not in decoders:
                decoders[schema.id] = DecoderFactory().decoder_for("protobuf", schema)
            first[channel.topic] = decoders[schema.id](message.data)
    return first


@pytest.mark.parametrize("engine", sorted(LAYOUTS))
def test_every_plot_path_resolves_to_a_number_in_that_engines_log(engine, logs):
    messages = first_messages(logs[engine])
    for key, cfg in layout(engine)["configById"].items():
        for series in cfg.get("paths", []):
            m = PATH.match(series["value"])
            assert m, series["value"]
            assert m["topic"] in messages, f"{key}: {engine} logs have no {m['topic']}"
            value = resolve(messages[m["topic"]], m["rest"])
            assert isinstance(value, float), (key, series["value"], value)


def test_the_kinematic_layout_plots_nothing_a_kinematic_log_lacks_and_the_rapier_one_plots_wrenches():
    kin = json.dumps(layout("kinematic"))
    assert "/wrench/" not in kin and "/internal_force" not in kin
    rapier = json.dumps(layout("rapier"))
    assert "/wrench/left.force.x" in rapier and "/internal_force.squeeze_n" in rapier


def test_the_cli_writes_the_layout_of_the_engine_asked_for(tmp_path):
    from bimanual.cli import main

    for engine in LAYOUTS:
        out = tmp_path / f"{engine}.json"
        assert main(["layout", "--engine", engine, "-o", str(out)]) == 0
        assert json.loads(out.read_text()) == layout(engine)
        # Byte for byte the file that ships (a review: "N·m" was escaped in one, not the other).
        assert out.read_text(encoding="utf-8") == bimanual.assets.text(LAYOUTS[engine])
    assert main(["layout", "-o", str(tmp_path / "default.json")]) == 0
    assert json.loads((tmp_path / "default.json").read_text()) == layout("rapier")


@pytest.fixture(scope="module")
def other_robot_log(tmp_path_factory):
    """A Rapier log of two UR5s named "port" and "stbd" under a root link "base" (not the
    humanoid's left/right arms, <arm>_j1..7 joints and torso)."""
    from robots import ARMS_DUAL_UR5, CARRY_DUAL_UR5, dual_ur5_urdf
    from test_robots import write_scenario

    directory = tmp_path_factory.mktemp("ur5")
    scenario = write_scenario(directory, dual_ur5_urdf(directory), ARMS_DUAL_UR5, CARRY_DUAL_UR5,
                              names=("port", "stbd"), sides=("port", "stbd"))
    path = directory / "run.mcap"
    bimanual.run(str(scenario), level="velocity", engine="rapier", log=path, record="summary", progress=False)
    return path


def test_a_layout_fitted_to_another_robots_log_plots_its_arms_and_follows_its_root(other_robot_log, tmp_path):
    # A review: the shipped layout names the humanoid's arms, joints and torso, so on another
    # robot's log every plot was empty and the 3D view followed a frame that does not exist.
    from bimanual.cli import main

    fitted = bimanual.layout.foxglove_layout(other_robot_log)
    messages = first_messages(other_robot_log)
    log = bimanual.logs.read_log(other_robot_log)
    assert log.run["root_frame"] == "base" and log.arm_names == ["port", "stbd"]
    three_d = fitted["configById"]["3D!bimanual"]
    assert three_d["followTf"] == three_d["layers"]["grid"]["frameId"] == "base"
    assert {t.parent_frame_id for t in messages["/tf"].transforms} >= {"base"}
    joints = json.loads(log.run["joint_names"])
    for arm, names in zip(log.arm_names, joints):
        plot = fitted["configById"][f"Plot!{arm}_joints"]
        assert [s["label"] for s in plot["paths"]] == names and plot["foxglovePanelTitle"].startswith(f"{arm} arm")
        assert f"Plot!{arm}_force" in fitted["configById"] and f"Plot!{arm}_torque" in fitted["configById"]
    placed = panels_in(fitted["layout"])
    for tab in fitted["configById"]["Tab!plots"]["tabs"]:
        placed |= panels_in(tab["layout"])
    assert placed == set(fitted["configById"])
    text = json.dumps(fitted)
    for humanoid in ("Plot!left", "Plot!right", "/wrench/left", "/wrench/right", '"left arm', "torso"):
        assert humanoid not in text, humanoid
    for key, cfg in fitted["configById"].items():
        for series in cfg.get("paths", []):
            m = PATH.match(series["value"])
            assert m and m["topic"] in messages, (key, series["value"])
            assert isinstance(resolve(messages[m["topic"]], m["rest"]), float), (key, series["value"])
    # The same from the CLI; an engine that is not the log's is refused.
    out = tmp_path / "fitted.json"
    assert main(["layout", "--log", str(other_robot_log), "-o", str(out)]) == 0
    assert json.loads(out.read_text()) == fitted
    with pytest.raises(bimanual.ArgumentError, match=r"engine='kinematic', but the log .* is of the rapier engine"):
        bimanual.layout.foxglove_layout(other_robot_log, engine="kinematic")


def test_a_layout_fitted_to_a_humanoid_log_is_the_shipped_one(logs):
    for engine, path in logs.items():
        assert bimanual.layout.foxglove_layout(path) == layout(engine)


def test_fitting_arms_named_like_the_shipped_ones_the_other_way_round():
    # "right" holding the left side and "left" the right: no panel overwrites one still to move.
    fitted = bimanual.layout.fit(layout("rapier"), ["right", "left"], [["a1", "a2"], ["b1"]], "base")
    config = fitted["configById"]
    assert [s["label"] for s in config["Plot!right_joints"]["paths"]] == ["a1", "a2"]
    assert [s["label"] for s in config["Plot!left_joints"]["paths"]] == ["b1"]
    assert config["Plot!right_force"]["paths"][0]["value"] == "/wrench/right.force.x"
    assert config["Plot!right_joints"]["foxglovePanelTitle"].startswith("right arm")
    placed = panels_in(fitted["layout"])
    for tab in config["Tab!plots"]["tabs"]:
        placed |= panels_in(tab["layout"])
    assert placed == set(config)
