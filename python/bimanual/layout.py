"""Foxglove layouts that fit a log: the shipped one of its engine, with the arms, joints and root
frame of the robot that made it.

The shipped layouts (``assets/foxglove/``) are drawn for the humanoid: arms ``left`` and
``right``, joints ``<arm>_j1`` … ``<arm>_j7``, everything in ``torso``. A log of another robot
(``docs/robots.md``) has its own names, so :func:`foxglove_layout` rewrites the panels that
name them: each arm's joint-angle plot gets one series per joint of that arm, the wrist plots
read ``/wrench/<arm>``, and the 3D view follows and grids the log's root frame.
"""

from __future__ import annotations

import copy
import json
import os
from typing import Any

from . import assets
from ._errors import ArgumentError, LogError

__all__ = ["foxglove_layout", "LAYOUT_ASSETS"]

#: The shipped layout of each engine (a kinematic log has no wrench or internal-force topics).
LAYOUT_ASSETS = {"rapier": "foxglove/bimanual-layout.json", "kinematic": "foxglove/bimanual-layout-kinematic.json"}

# What the shipped layouts are drawn for.
_SHIPPED_ARMS = ("left", "right")
_SHIPPED_ROOT = "torso"


def foxglove_layout(log: str | os.PathLike[str] | None = None, *, engine: str | None = None) -> dict[str, Any]:
    """A Foxglove layout (the JSON the app imports, as a dict).

    Without ``log``, the shipped layout of ``engine`` (``"rapier"``, the default, or
    ``"kinematic"``), drawn for the humanoid. With ``log``, the layout of the log's engine fitted
    to the log's robot: its arm names, each arm's joints, and the root frame ``/tf`` is rooted
    at. ``engine`` then must match the log's, if given.
    """
    if engine is not None and engine not in LAYOUT_ASSETS:
        raise ArgumentError(f"engine: expected one of {', '.join(map(repr, LAYOUT_ASSETS))}, got {engine!r}")
    if log is None:
        return json.loads(assets.text(LAYOUT_ASSETS[engine or "rapier"]))
    from .logs import read_log

    data = read_log(log, topics=[])
    logged = "kinematic" if data.run.get("engine") == "kinematic" else "rapier"
    if engine is not None and engine != logged:
        raise ArgumentError(f"engine={engine!r}, but the log '{log}' is of the {data.run.get('engine')} engine: "
                            f"leave engine out to take the log's")
    try:
        joints = json.loads(data.run["joint_names"])
        arms = list(data.arm_names)
    except (KeyError, ValueError) as exc:
        raise LogError(f"'{log}' does not say its arms and joints (bimanual.run metadata), so no layout fits it") from exc
    root = data.run.get("root_frame", _SHIPPED_ROOT)  # logs that do not record it are 0.1's, the humanoid's
    return fit(json.loads(assets.text(LAYOUT_ASSETS[logged])), arms, joints, root)


def fit(layout: dict[str, Any], arms: list[str], joints: list[list[str]], root: str) -> dict[str, Any]:
    """``layout`` (a shipped one) with the humanoid's arms, joints and root frame replaced."""
    out = copy.deepcopy(layout)
    config = out["configById"]
    renamed: dict[str, str] = {}
    # Every per-arm panel is taken out before any goes back, so that an arm named like the other
    # shipped one ("right" holding the left side) does not overwrite a panel still to be moved.
    moved = [(key, old_arm, arm, arm_joints, config.pop(key))
             for old_arm, arm, arm_joints in zip(_SHIPPED_ARMS, arms, joints)
             for key in [k for k in config if k.startswith(f"Plot!{old_arm}_")]]
    for key, old_arm, arm, arm_joints, panel in moved:
        new_key = f"Plot!{arm}_{key.removeprefix(f'Plot!{old_arm}_')}"
        renamed[key] = new_key
        title = panel.get("foxglovePanelTitle", "")
        if title.startswith(f"{old_arm} "):
            panel["foxglovePanelTitle"] = f"{arm} {title.removeprefix(old_arm + ' ')}"
        if key.endswith("_joints"):
            template = panel["paths"][0]
            panel["paths"] = [dict(template, value=f'/joint_states.joints[:]{{name=="{name}"}}.position', label=name)
                              for name in arm_joints]
        else:
            for series in panel["paths"]:
                series["value"] = series["value"].replace(f"/wrench/{old_arm}.", f"/wrench/{arm}.", 1)
        config[new_key] = panel
    for tab in config.get("Tab!plots", {}).get("tabs", []):
        tab["layout"] = _rename_panels(tab["layout"], renamed)
    out["layout"] = _rename_panels(out["layout"], renamed)
    three_d = config["3D!bimanual"]
    three_d["followTf"] = root
    three_d["layers"]["grid"]["frameId"] = root
    if arms != list(_SHIPPED_ARMS) or root != _SHIPPED_ROOT:
        three_d["layers"]["robot"]["label"] = "Robot (URDF from /robot_description)"
    return out


def _rename_panels(node: Any, renamed: dict[str, str]) -> Any:
    """A mosaic layout (a panel id, or a split of two) with panel ids renamed."""
    if isinstance(node, str):
        return renamed.get(node, node)
    return {**node, "first": _rename_panels(node["first"], renamed), "second": _rename_panels(node["second"], renamed)}
