"""`tendon-grasp quality`: grasp quality, volume and dimension of a design's grasps."""

from __future__ import annotations

import argparse
import json
import math
import sys

from tendon_grasp_ros.design.rig_losses import load_losses
from tendon_grasp_ros.design.study import evaluate_design, load_study


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "quality",
        help="grasp quality of a design (the default design of config/study.yaml)",
        description="Predict the grasp wrench set of a design in every grasp of a study and "
        "print its quality (radius of the largest ball, N), volume (in the spanned subspace), "
        "dimension and vertex counts, and the design's fitness (sum of qualities).",
    )
    p.add_argument("config", nargs="?", help="study YAML (default: the package's study.yaml)")
    p.add_argument("--design", help="design name from the study's designs (default: its design)")
    p.add_argument(
        "--losses",
        help="a rig's measured losses (`calibrate --out`): the quality that rig will measure",
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=run)


def quality_report(config: str | None, design: str | None, losses: str | None = None) -> dict:
    study = load_study(config, design)
    rig = load_losses(losses) if losses else None
    evaluations = evaluate_design(study, losses=rig)
    grasps = {
        name: {
            "quality": ev.quality,
            "volume": ev.volume,
            "dimension": ev.dimension,
            "vertices": len(ev.vertices),
            "finger_vertices": [len(s.vertices_n) for s in ev.object_force_sets],
            "torque_scale_m": ev.torque_scale_m,
        }
        for name, ev in evaluations.items()
    }
    return {
        "design": study.design,
        "config": str(study.source),
        "losses": losses,
        "grasps": grasps,
        "fitness": float(sum(g["quality"] for g in grasps.values())),
    }


def run(args: argparse.Namespace) -> int:
    """The report; a grasp whose quality, volume or dimension is not a number the theory
    can give (not finite, negative, no dimension) is named, with status 1."""
    report = quality_report(args.config, args.design, args.losses)
    bad = [
        name
        for name, g in report["grasps"].items()
        if not (
            math.isfinite(g["quality"])
            and math.isfinite(g["volume"])
            and g["quality"] >= 0
            and g["volume"] >= 0
            and g["dimension"] >= 1
        )
    ]
    for name in bad:
        g = report["grasps"][name]
        print(
            f"tendon-grasp quality: grasp {name}: quality {g['quality']}, volume {g['volume']},"
            f" dimension {g['dimension']}: not a grasp wrench set",
            file=sys.stderr,
        )
    status = 1 if bad else 0
    if args.json:
        print(json.dumps(report, indent=2))
        return status
    print(f"design {report['design']}  ({report['config']})")
    if report["losses"]:
        print(f"with the rig's measured losses of {report['losses']}")
    print(
        f"{'grasp':<12} {'quality [N]':>12} {'volume':>12} {'vol^(1/d)':>10} {'dim':>4}"
        f" {'vertices':>9} {'per finger':>11}"
    )
    for name, g in report["grasps"].items():
        root = g["volume"] ** (1.0 / g["dimension"]) if g["dimension"] else 0.0
        per = "+".join(str(v) for v in g["finger_vertices"])
        print(
            f"{name:<12} {g['quality']:>12.4f} {g['volume']:>12.4g} {root:>10.4f}"
            f" {g['dimension']:>4d} {g['vertices']:>9d} {per:>11}"
        )
    print(f"fitness (sum of qualities): {report['fitness']:.4f} N")
    return status
