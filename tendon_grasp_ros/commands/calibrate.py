"""`tendon-grasp calibrate`: the rig's losses learnt from recorded runs."""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from tendon_grasp_ros.analysis.calibration import (
    CalibrationError,
    RunCalibration,
    calibrate_run,
    combine,
    determined,
    run_data,
)
from tendon_grasp_ros.design.losses import load_losses
from tendon_grasp_ros.design.study import evaluate_design, load_study


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "calibrate",
        help="learn each tendon's efficiency and the contact and JR3 offsets from runs",
        description="From the hold phases of recorded runs (simulated or real), estimate by "
        "least squares each tendon's transmission efficiency (load-cell tension to fingertip "
        "force, through the JR3), each finger's contact offset and the JR3's rotation, with "
        "95 %% confidence intervals; then predict each run's grasp quality and volume with "
        "the calibrated model beside the uncalibrated prediction and the measurement. "
        "--out writes the losses for `quality --losses`, `reproduce --losses` and the "
        "theory node's losses_file parameter.",
    )
    p.add_argument("runs", nargs="+", help="bag directories or .mcap files of valid runs")
    p.add_argument("--study", help="the study YAML the runs used (default: the package's)")
    p.add_argument("--out", help="write the combined losses to this YAML file")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)


def _fmt(est, scale: float = 1.0, digits: int = 3) -> str:
    return " ".join(
        f"{v * scale:.{digits}f}±{h * scale:.{digits}f}" if np.isfinite(h) else f"{v:.3f}±?"
        for v, h in zip(np.ravel(est.value), np.ravel(est.ci95))
    )


def _print_run(c: RunCalibration, calibrated_theory: float | None) -> None:
    d = c.data
    print(f"{d.path}  ({d.design} in {d.grasp}, {c.holds} holds, rms {c.rms_residual_n:.4f} N)")
    known = determined(c.efficiencies)
    for name, v, h, k in zip(d.tendon_names, c.efficiencies.value, c.efficiencies.ci95, known):
        ci = f"± {h:.3f}" if np.isfinite(h) else "(not seen)"
        if np.isfinite(h) and not k:
            ci += " (not determined: left to the wraps model)"
        print(f"  efficiency {name:<8} {v:.3f} {ci}")
    for k in range(len(c.contact_offsets_m.value)):
        row = type(c.contact_offsets_m)(c.contact_offsets_m.value[k], c.contact_offsets_m.ci95[k])
        print(f"  contact offset, finger {k + 1} (mm): {_fmt(row, 1e3, 2)}")
    print(f"  JR3 rotation (deg, roll pitch yaw): {_fmt(c.jr3_rotation_deg, 1.0, 2)}")
    print(f"  JR3 zero (N, N m): {' '.join(f'{v:.4f}' for v in c.zero_wrench.value)}")
    print(
        f"  quality   predicted {c.predicted_quality:.4f}  calibrated {c.calibrated_quality:.4f}"
        f"  measured {c.measured_quality:.4f} N"
    )
    print(
        f"  volume^(1/d) predicted {c.predicted_volume_root:.4f}  calibrated"
        f" {c.calibrated_volume_root:.4f}  measured {c.measured_volume_root:.4f} N"
    )
    if calibrated_theory is not None:
        print(f"  the design on this rig (calibrated theory, full set): {calibrated_theory:.4f} N")


def _combined(done: list[RunCalibration], study) -> tuple:
    """The losses of the calibrated runs, and the calibrated theory's quality of each run's
    design and grasp (finite numbers, or ValueError). The losses must be ones the losses
    file's reader takes (efficiencies, offsets and rotation in range), or they are no
    losses of a rig, and nothing is predicted or written from them."""
    losses = combine(done)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "losses.yaml"
        path.write_text(losses.to_yaml())
        load_losses(path)  # ConfigError naming the value out of range
    theory = {}
    for c in done:
        key = (c.data.design, c.data.grasp)
        if key not in theory:
            evs = evaluate_design(study, study.designs[c.data.design], losses)
            theory[key] = float(evs[c.data.grasp].quality)
            if not np.isfinite(theory[key]):
                raise ValueError(f"the calibrated theory's quality of {key} is {theory[key]}")
    return losses, theory


def run(args: argparse.Namespace) -> int:
    """Calibrate every run given; each run that cannot be used is named with its reason
    (and the exit status is 1); no number is printed for it, and no losses are written
    from nothing or from numbers that are not a calibration."""
    study = load_study(args.study)
    done, failed = [], []
    for path in args.runs:
        if not Path(path).exists():
            failed.append(f"{path}: no such bag")
            continue
        try:
            done.append(calibrate_run(run_data(path, study)))
        except CalibrationError as err:
            failed.append(str(err))
        except Exception as err:  # a run the calibration fails on is named, not a traceback
            failed.append(f"{path}: the calibration failed ({type(err).__name__}: {err})")
    for msg in failed:
        print(f"tendon-grasp calibrate: {msg}", file=sys.stderr)
    if not done:
        print("tendon-grasp calibrate: no run could be calibrated", file=sys.stderr)
        if args.json:
            print(json.dumps({"runs": [], "failed": failed, "losses": None, "out": None}))
        return 1
    try:
        losses, theory = _combined(done, study)
    except Exception as err:  # the combined losses are not a model the theory takes
        print(
            f"tendon-grasp calibrate: the runs' losses are not a rig's ({type(err).__name__}:"
            f" {err}); nothing predicted or written",
            file=sys.stderr,
        )
        return 1
    if args.out:
        Path(args.out).write_text(losses.to_yaml())
    if args.json:
        rows = []
        for c in done:
            row = c.as_dict()
            row["calibrated_theory_quality"] = theory[(c.data.design, c.data.grasp)]
            rows.append(row)
        print(
            json.dumps(
                {
                    "runs": rows,
                    "failed": failed,
                    "losses": json.loads(json.dumps(losses.__dict__, default=list)),
                    "out": args.out,
                },
                indent=2,
            )
        )
    else:
        for c in done:
            _print_run(c, theory[(c.data.design, c.data.grasp)])
        print(
            f"wraps model over {len(done)} run(s): e = {losses.base_efficiency:.3f} x"
            f" {losses.per_joint_efficiency:.3f}^(joints wrapped - 1)"
        )
        if args.out:
            print(f"losses written to {args.out}")
    return 1 if failed else 0
