#!/usr/bin/env python3
"""Write foxglove/grasp_trial_layout.json, the trial's operator view in Foxglove or Lichtblick.

The layout is the classic exported layout JSON both apps import (Layouts > Import from file):
``configById`` (each panel's settings by panel id), ``layout`` (the split tree),
``globalVariables``, ``userNodes`` (the apps' user scripts) and ``playbackConfig``. Tabs:

- Trial: the predicted and measured force sets in 3-D (frame ``jr3_sensor``), the phase
  of the plan as state transitions, the running quality and volume ratios, the JR3 force
  and torque, and the diagnostics summary;
- Tendons: one plot per tendon, its tension against its set-point (``effort[i]`` of
  ``/tendons/tension`` and ``/tendons/setpoint``, in the order of their ``name``);
- Diagnostics: every status in detail, the experiment's progress and the nodes' states.

A user script ``trial_phase`` turns each phase marker (JSON in ``/experiment/phase``) into
its phase name, so that a phase is one state however many steps go through it.
``test/project/test_foxglove_layout.py`` checks that the file is what this script makes and that
every topic and message path in it is in a recorded trial.

Usage: python scripts/gen_foxglove_layout.py [--check]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "foxglove" / "grasp_trial_layout.json"
COMMAND = "python scripts/gen_foxglove_layout.py"

#: The rig's tendons: 2 fingers x up to 6 (a 2N design uses all; N+1 and N+2 designs
#: fewer, whose plots past their last tendon stay empty).
FINGERS, TENDONS_PER_FINGER = 2, 6
#: The grasps of the shipped study: the 3-D panel shows the prediction of whichever runs.
GRASPS = ("grasp_1", "grasp_2")
FRAME = "jr3_sensor"
MEASURED_MARKER = "/experiment/measured_set_marker"
MEASURED_QUALITY = "/experiment/measured_quality"
PHASE_SCRIPT_TOPIC = "/studio_script/trial_phase"
COLORS = ("#4e98e2", "#f5774d", "#5cd6a9", "#b58cf2", "#f7df71", "#e05b5b")

PHASE_SCRIPT = """\
// The phase of each marker of /experiment/phase (a JSON record: step, phase, pair,
// attempt, t) as one state per phase name, for the State Transitions panel.
import { Input } from "./types";

type Output = { phase: string; step: number; attempt: number };

export const inputs = ["/experiment/phase"];
export const output = "OUTPUT";

export default function script(event: Input<"/experiment/phase">): Output {
  try {
    const record = JSON.parse(event.message.data);
    return {
      phase: String(record.phase),
      step: Number(record.step),
      attempt: Number(record.attempt ?? 1),
    };
  } catch {
    return { phase: event.message.data, step: -1, attempt: 0 };
  }
}
""".replace("OUTPUT", PHASE_SCRIPT_TOPIC)


def series(value: str, label: str, color: str | None = None) -> dict:
    out = {"value": value, "enabled": True, "timestampMethod": "receiveTime", "label": label}
    if color:
        out["color"] = color
    return out


def titled(config: dict, title: str) -> dict:
    """A panel's title, under the key of each app (Foxglove's and Lichtblick's)."""
    return {**config, "foxglovePanelTitle": title, "lichtblickPanelTitle": title}


def plot(title: str, paths: list[dict], y_min: float | None = None) -> dict:
    cfg = {
        "paths": paths,
        "showXAxisLabels": True,
        "showYAxisLabels": True,
        "showLegend": True,
        "legendDisplay": "floating",
        "showPlotValuesInLegend": True,
        "isSynced": True,
        "xAxisVal": "timestamp",
        "sidebarDimension": 240,
    }
    if y_min is not None:
        cfg["minYValue"] = y_min
    return titled(cfg, title)


def split(first, second, direction: str, percent: float) -> dict:
    return {"first": first, "second": second, "direction": direction, "splitPercentage": percent}


def tendon_plot(index: int) -> dict:
    finger, k = divmod(index, TENDONS_PER_FINGER)
    color = COLORS[k]
    return plot(
        f"Tendon {index + 1} (finger {finger + 1}): tension vs set-point (N)",
        [
            series(f"/tendons/tension.effort[{index}]", "tension", color),
            series(f"/tendons/setpoint.effort[{index}]", "set-point", "#9a9a9a"),
        ],
    )


def three_d() -> dict:
    topics = {f"/theory/{g}/force_set_marker": {"visible": True} for g in GRASPS}
    topics[MEASURED_MARKER] = {"visible": True}
    return titled(
        {
            "cameraState": {
                "distance": 0.06,
                "perspective": True,
                "phi": 60,
                "thetaOffset": 45,
                "target": [0, 0, 0],
                "targetOffset": [0, 0, 0],
                "targetOrientation": [0, 0, 0, 1],
                "fovy": 45,
                "near": 0.001,
                "far": 100,
            },
            "followMode": "follow-pose",
            "followTf": FRAME,
            "scene": {},
            "transforms": {},
            "topics": topics,
            "layers": {
                "grid": {
                    "visible": True,
                    "frameLocked": True,
                    "label": "Grid (5 mm = 1 N)",
                    "instanceId": "grid",
                    "layerId": "foxglove.Grid",
                    "frameId": FRAME,
                    "size": 0.04,
                    "divisions": 8,
                    "lineWidth": 1,
                    "color": "#248eff80",
                    "position": [0, 0, 0],
                    "rotation": [0, 0, 0],
                }
            },
            "publish": {
                "type": "point",
                "poseTopic": "/move_base_simple/goal",
                "pointTopic": "/clicked_point",
                "poseEstimateTopic": "/initialpose",
                "poseEstimateXDeviation": 0.5,
                "poseEstimateYDeviation": 0.5,
                "poseEstimateThetaDeviation": 0.26179939,
            },
            "imageMode": {},
        },
        "Force sets: predicted (blue) and measured (orange), 5 mm per N",
    )


def raw(topic_path: str, title: str) -> dict:
    return titled(
        {
            "topicPath": topic_path,
            "diffTopicPath": "",
            "diffMethod": "custom",
            "diffEnabled": False,
            "showFullMessageForDiff": False,
            "autoExpandMode": "auto",
        },
        title,
    )


def layout() -> dict:
    panels: dict[str, dict] = {
        "3D!forcesets": three_d(),
        "StateTransitions!phase": titled(
            {
                "paths": [
                    {
                        "value": f"{PHASE_SCRIPT_TOPIC}.phase",
                        "timestampMethod": "receiveTime",
                        "label": "phase",
                    },
                    {
                        "value": "/experiment/phase.data",
                        "timestampMethod": "receiveTime",
                        "label": "marker (step, phase, pair)",
                    },
                ],
                "isSynced": True,
            },
            "Phase of the plan",
        ),
        "Plot!quality": plot(
            "Measured against predicted: quality and volume ratios",
            [
                series(f"{MEASURED_QUALITY}.data[2]", "quality ratio", COLORS[0]),
                series(f"{MEASURED_QUALITY}.data[5]", "volume ratio", COLORS[1]),
            ],
            y_min=0,
        ),
        "Plot!qualityN": plot(
            "Quality (N): measured, predicted for the same pairs",
            [
                series(f"{MEASURED_QUALITY}.data[0]", "measured", COLORS[1]),
                series(f"{MEASURED_QUALITY}.data[1]", "predicted", COLORS[0]),
            ],
            y_min=0,
        ),
        "Plot!force": plot(
            "JR3 force (N)",
            [
                series(f"/jr3/wrench.wrench.force.{a}", f"F{a}", COLORS[i])
                for i, a in enumerate("xyz")
            ],
        ),
        "Plot!torque": plot(
            "JR3 torque (N·m)",
            [
                series(f"/jr3/wrench.wrench.torque.{a}", f"T{a}", COLORS[i + 3])
                for i, a in enumerate("xyz")
            ],
        ),
        "DiagnosticSummary!summary": titled(
            {
                "minLevel": 0,
                "pinnedIds": [],
                "hardwareIdFilter": "",
                "topicToRender": "/diagnostics",
                "sortByLevel": True,
            },
            "Diagnostics",
        ),
        "DiagnosticStatusPanel!detail": titled(
            {
                "topicToRender": "/diagnostics",
                "collapsedSections": [],
                "selectedHardwareId": "",
                "splitFraction": 0.5,
            },
            "Diagnostics in detail",
        ),
        "RawMessages!progress": raw("/experiment/progress.data", "Experiment progress"),
        "RawMessages!controller": raw(
            "/tension_controller/state.data", "Tension controller state"
        ),
        "RawMessages!jr3": raw("/jr3_node/state.data", "JR3 node state"),
    }
    tendon_ids = []
    for i in range(FINGERS * TENDONS_PER_FINGER):
        pid = f"Plot!tendon{i + 1}"
        panels[pid] = tendon_plot(i)
        tendon_ids.append(pid)

    def row(ids: list[str]):
        """``ids`` side by side, in equal parts."""
        if len(ids) == 1:
            return ids[0]
        return split(ids[0], row(ids[1:]), "row", 100 / len(ids))

    trial = split(
        split(
            "3D!forcesets",
            split("Plot!force", "Plot!torque", "column", 50),
            "column",
            55,
        ),
        split(
            "StateTransitions!phase",
            split(
                split("Plot!quality", "Plot!qualityN", "column", 50),
                "DiagnosticSummary!summary",
                "column",
                70,
            ),
            "column",
            22,
        ),
        "row",
        55,
    )
    per_finger = [tendon_ids[f * TENDONS_PER_FINGER : (f + 1) * TENDONS_PER_FINGER]
                  for f in range(FINGERS)]  # fmt: skip
    tendons = split(row(per_finger[0]), row(per_finger[1]), "column", 50)
    diagnostics = split(
        "DiagnosticStatusPanel!detail",
        split(
            "RawMessages!progress",
            split("RawMessages!controller", "RawMessages!jr3", "column", 50),
            "column",
            30,
        ),
        "row",
        55,
    )
    panels["Tab!trial"] = {
        "activeTabIdx": 0,
        "tabs": [
            {"title": "Trial", "layout": trial},
            {"title": "Tendons", "layout": tendons},
            {"title": "Diagnostics", "layout": diagnostics},
        ],
    }
    return {
        "configById": panels,
        "globalVariables": {},
        "userNodes": {"trial_phase": {"name": "trial_phase", "sourceCode": PHASE_SCRIPT}},
        "playbackConfig": {"speed": 1},
        "layout": "Tab!trial",
    }


def render() -> str:
    return json.dumps(layout(), indent=2, ensure_ascii=False) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="fail if the file is stale")
    args = parser.parse_args(argv)
    made = render()
    if args.check:
        if not PAGE.is_file() or PAGE.read_text() != made:
            print(f"{PAGE.relative_to(ROOT)} is stale: run `{COMMAND}`", file=sys.stderr)
            return 1
        return 0
    PAGE.parent.mkdir(parents=True, exist_ok=True)
    PAGE.write_text(made)
    print(f"wrote {PAGE.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
