"""Writes the Foxglove layouts shipped with bimanual, one per engine, both copies of each: the one
the extension compiles in (crates/bimanual-py/assets/) and the user-facing one
(assets/foxglove/): bimanual-layout.json for Rapier logs and bimanual-layout-kinematic.json for
kinematic-engine logs (which have no wrenches or internal force). A layout is:
a 3D panel (URDF from /robot_description moved by /tf, the payload and wrist wrench arrows
from /scene) beside tabs of plots: joint angles per arm, wrist force and torque per arm (Rapier),
tracking errors and internal force (Rapier).

Keys follow the layout files the Foxglove app exports: a panel's title is its config's
``foxglovePanelTitle``; the 3D panel's frame axes are ``scene.transforms.axisSize``; the URDF
layer moves the robot by ``/tf`` (``controlMode: "transforms"``).

    python scripts/write_foxglove_layout.py
"""

import json
from pathlib import Path


def plot(title, paths):
    return {"foxglovePanelTitle": title,
            "paths": [{"value": p, "enabled": True, "timestampMethod": "receiveTime", "label": label} for p, label in paths],
            "showXAxisLabels": True, "showYAxisLabels": True, "showLegend": True, "legendDisplay": "floating",
            "showPlotValuesInLegend": False, "isSynced": True, "xAxisVal": "timestamp", "sidebarDimension": 240}


def col(a, b, pct=50):
    return {"first": a, "second": b, "direction": "column", "splitPercentage": pct}


def row(a, b, pct=50):
    return {"first": a, "second": b, "direction": "row", "splitPercentage": pct}


def layout(physics: bool = True) -> dict:
    cfg = {"3D!bimanual": {
        "followTf": "torso", "followMode": "follow-pose",
        "scene": {"enableStats": False, "backgroundColor": "#1b1d22", "transforms": {"showLabel": False, "axisSize": 0.5}},
        "cameraState": {"distance": 3.2, "perspective": True, "phi": 60, "thetaOffset": 135, "target": [0.4, 0, 0.1],
                        "targetOffset": [0, 0, 0], "targetOrientation": [0, 0, 0, 1], "fovy": 45, "near": 0.01, "far": 100},
        "layers": {
            "grid": {"visible": True, "label": "Grid", "instanceId": "grid", "layerId": "foxglove.Grid",
                     "frameId": "torso", "size": 4, "divisions": 20, "lineWidth": 1, "color": "#4d4d4d",
                     "position": [0, 0, -0.6], "rotation": [0, 0, 0], "order": 1},
            "robot": {"visible": True, "label": "Humanoid (URDF from /robot_description)", "instanceId": "robot",
                      "layerId": "foxglove.Urdf", "sourceType": "topic", "topic": "/robot_description", "url": "",
                      "filePath": "", "parameter": "", "controlMode": "transforms", "displayMode": "auto",
                      "fallbackColor": "#ffffff", "order": 2},
        },
        "topics": {"/scene": {"visible": True}, "/tf": {"visible": True},
                   "/payload/desired": {"visible": False}, "/payload/actual": {"visible": False}},
    }}
    for side in ("left", "right"):
        cfg[f"Plot!{side}_joints"] = plot(f"{side} arm joint angles (rad)",
                                          [(f'/joint_states.joints[:]{{name=="{side}_j{i}"}}.position', f"{side}_j{i}") for i in range(1, 8)])
        if physics:
            cfg[f"Plot!{side}_force"] = plot(f"{side} wrist force (N, sensor frame)", [(f"/wrench/{side}.force.{a}", f"F{a}") for a in "xyz"])
            cfg[f"Plot!{side}_torque"] = plot(f"{side} wrist torque (N·m, sensor frame)", [(f"/wrench/{side}.torque.{a}", f"T{a}") for a in "xyz"])
    cfg["Plot!error_position"] = plot("payload position error (mm)", [(f"/tracking_error.position_mm.{a}", a) for a in "xyz"])
    cfg["Plot!error_attitude"] = plot("payload attitude error, x-y-z Euler (deg)", [(f"/tracking_error.euler_xyz_deg.{a}", a) for a in "xyz"])
    tabs = [{"title": "joints", "layout": col("Plot!left_joints", "Plot!right_joints")}]
    errors = col("Plot!error_position", "Plot!error_attitude")
    if physics:
        cfg["Plot!internal"] = plot("internal force", [("/internal_force.squeeze_n", "squeeze (N)"),
                                                       ("/internal_force.internal_force_n", "|internal force| (N)"),
                                                       ("/internal_force.internal_moment_nm", "|internal moment| (N·m)")])
        tabs.append({"title": "wrist F/T",
                     "layout": col(row("Plot!left_force", "Plot!left_torque"), row("Plot!right_force", "Plot!right_torque"))})
        tabs.append({"title": "tracking", "layout": col(errors, "Plot!internal", 66)})
    else:
        tabs.append({"title": "tracking", "layout": errors})
    cfg["Tab!plots"] = {"activeTabIdx": 0, "tabs": tabs}
    return {"configById": cfg, "globalVariables": {}, "userNodes": {}, "playbackConfig": {"speed": 1},
            "layout": row("3D!bimanual", "Tab!plots", 55)}


if __name__ == "__main__":
    root = Path(__file__).resolve().parent.parent
    for name, physics in (("bimanual-layout.json", True), ("bimanual-layout-kinematic.json", False)):
        text = json.dumps(layout(physics), indent=2) + "\n"
        for out in (root / "crates" / "bimanual-py" / "assets" / name, root / "assets" / "foxglove" / name):
            out.write_text(text)
            print(f"wrote {out}")
