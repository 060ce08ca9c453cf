"""`tendon-grasp calibrate`: the rig's losses learnt from recorded runs."""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from tendon_grasp_ros.analysis.calibration import (
    BOOTSTRAP_REFITS,
    CalibrationError,
    RunCalibration,
    calibrate_joint,
    calibrate_run,
    combine,
    run_data,
)
from tendon_grasp_ros.analysis.run_analysis import zero_intercept_fit
from tendon_grasp_ros.design.rig_losses import load_losses
from tendon_grasp_ros.design.study import evaluate_design, load_study


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "calibrate",
        help="learn each tendon's efficiency and the contact and JR3 offsets from runs",
        description="From the hold phases of recorded runs (simulated or real), estimate by "
        "least squares each tendon's transmission efficiency (load-cell tension to fingertip "
        "force, through the JR3; at each joint it wraps, and in one number), each finger's "
        "contact offset and the JR3's rotation, with 95 % confidence intervals (the larger of "
        "the linearised one and a bootstrap over the holds); a quantity the run cannot "
        "determine (a tendon never loaded, quantities the holds confound) is said so, with "
        "why, and given no number; then predict each run's grasp quality and volume with "
        "the calibrated model beside the uncalibrated prediction and the measurement. "
        "--out writes the losses for `quality --losses`, `reproduce --losses` and the "
        "theory node's losses_file parameter. --joint fits runs of one rig together.",
    )
    p.add_argument("runs", nargs="+", help="bag directories or .mcap files of valid runs")
    p.add_argument("--study", help="the study YAML the runs used (default: the package's)")
    p.add_argument("--out", help="write the combined losses to this YAML file")
    p.add_argument(
        "--bootstrap",
        type=int,
        default=BOOTSTRAP_REFITS,
        help="refits per run over holds drawn with replacement, for the intervals (seeded:"
        f" the same on every call; 0: the linearised intervals alone; default {BOOTSTRAP_REFITS})",
    )
    p.add_argument(
        "--joint",
        action="store_true",
        help="fit the runs together, for tighter intervals of what they share: the JR3's"
        " rotation (every run), each tendon's efficiencies and each finger's contact offset"
        " (the runs of one design in one grasp); each run keeps its JR3 zero. Refused, with"
        " why, when the runs do not record one rig",
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)


def _fmt(est, scale: float = 1.0, digits: int = 3) -> str:
    """Values with their intervals; a value that is not identifiable is a dash (its reason
    is printed below it by :func:`_unknowns`)."""
    return " ".join(
        f"{v * scale:.{digits}f}±{h * scale:.{digits}f}" if ok else "-"
        for v, h, ok in zip(np.ravel(est.value), np.ravel(est.ci95), np.ravel(est.identifiable))
    )


def _unknowns(est, labels: list[str]) -> list[str]:
    """One line per value of ``est`` that is not identifiable: its label and why."""
    return [
        f"    {label}: not identifiable ({why})"
        for label, why, ok in zip(labels, np.ravel(est.why), np.ravel(est.identifiable))
        if not ok
    ]


def _print_run(c: RunCalibration, calibrated_theory: float | None) -> None:
    d = c.data
    print(f"{d.path}  ({d.design} in {d.grasp}, {c.holds} holds, rms {c.rms_residual_n:.4f} N)")
    _print_mounting(c)
    _print_rotation(c)
    _print_own(c, calibrated_theory)


def _print_joint(done: list[RunCalibration], theory: dict) -> None:
    """A joint fit: what each mounting's runs share once, the JR3's rotation once, then
    each run's own (its zero, its residual and its predictions)."""
    mountings = []
    for c in done:
        if c.mounting_runs not in mountings:
            mountings.append(c.mounting_runs)
    print(
        f"joint fit of {len(done)} runs of one rig: the JR3's rotation is theirs;"
        " efficiencies and contact offsets are each mounting's (the runs of one design in"
        " one grasp); each run has its own JR3 zero"
    )
    for runs in mountings:
        c = next(c for c in done if c.mounting_runs == runs)
        print(f"mounting {c.data.design} in {c.data.grasp}: {len(runs)} run(s), {', '.join(runs)}")
        _print_mounting(c)
    print("every run:")
    _print_rotation(done[0])
    for c in done:
        d = c.data
        print(
            f"{d.path}  ({d.design} in {d.grasp}, {c.holds} holds, rms {c.rms_residual_n:.4f} N)"
        )
        _print_own(c, theory[(d.design, d.grasp)])


def _print_mounting(c: RunCalibration) -> None:
    """The efficiencies and contact offsets of ``c``."""
    d = c.data
    je, entries = c.joint_efficiencies, c.joint_entries or []
    joints = ("abduction", "MCP", "PIP")
    for j, name in enumerate(d.tendon_names):
        e = c.efficiencies[j]
        if not e.identifiable:
            print(f"  efficiency {name:<8} not identifiable ({e.why})")
            continue
        parts = [
            f"{joints[q]} {je.value[k]:.3f}±{je.ci95[k]:.3f}"
            if je.identifiable[k]
            else f"{joints[q]} not identifiable"
            for k, (n, q) in enumerate(entries)
            if n == name
        ]
        at = f"  (at each joint: {', '.join(parts)})" if len(parts) > 1 else ""
        print(f"  efficiency {name:<8} {e.value:.3f} ± {e.ci95:.3f}{at}")
    for k in range(len(c.contact_offsets_m.value)):
        row = c.contact_offsets_m[k]
        print(f"  contact offset, finger {k + 1} (mm): {_fmt(row, 1e3, 2)}")
        for line in _unknowns(row, [f"{ax}" for ax in "xyz"]):
            print(line)


def _print_rotation(c: RunCalibration) -> None:
    print(f"  JR3 rotation (deg, roll pitch yaw): {_fmt(c.jr3_rotation_deg, 1.0, 2)}")
    for line in _unknowns(c.jr3_rotation_deg, ["roll", "pitch", "yaw"]):
        print(line)


def _print_own(c: RunCalibration, calibrated_theory: float | None) -> None:
    """What is each run's own: its JR3 zero, its predictions and notes."""
    print(f"  JR3 zero (N, N m): {_fmt(c.zero_wrench, 1.0, 4)}")
    for line in _unknowns(c.zero_wrench, ["Fx", "Fy", "Fz", "Tx", "Ty", "Tz"]):
        print(line)
    print(
        f"  quality   predicted {c.predicted_quality:.4f}  calibrated {c.calibrated_quality:.4f}"
        f"  measured {c.measured_quality:.4f} N"
    )
    print(
        f"  volume^(1/d) predicted {c.predicted_volume_root:.4f}  calibrated"
        f" {c.calibrated_volume_root:.4f}  measured {c.measured_volume_root:.4f} N"
    )
    for note in c.notes or []:
        print(f"  note: {note}")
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


def regressions(done: list[RunCalibration]) -> dict | None:
    """Measured on predicted and on calibrated-predicted quality and volume^(1/d) over the
    runs (lines through the origin, as the paper's Fig. 9 and 10): slope and R² of each;
    None with fewer than two runs."""
    if len(done) < 2:
        return None
    out = {}
    for what, pred, cal, meas in (
        ("quality", "predicted_quality", "calibrated_quality", "measured_quality"),
        ("volume_root", "predicted_volume_root", "calibrated_volume_root", "measured_volume_root"),
    ):
        y = [getattr(c, meas) for c in done]
        row = {}
        for key, attr in (("predicted", pred), ("calibrated", cal)):
            try:
                slope, r2 = zero_intercept_fit([getattr(c, attr) for c in done], y)
            except ValueError:
                continue
            row[key] = {"slope": slope, "r2": r2}
        out[what] = row
    return out


def _joint_summary(done: list[RunCalibration]) -> dict:
    """What a joint fit shared: its runs, the JR3 rotation (every run's), and each
    mounting's runs (efficiencies and contact offsets theirs)."""
    mountings = []
    for c in done:
        row = {"design": c.data.design, "grasp": c.data.grasp, "runs": c.mounting_runs}
        if row not in mountings:
            mountings.append(row)
    return {
        "runs": [str(c.data.path) for c in done],
        "jr3_rotation_deg": done[0].jr3_rotation_deg.as_dict(),
        "mountings": mountings,
        "rig": done[0].data.rig,
    }


def run(args: argparse.Namespace) -> int:
    """Calibrate every run given; each run that cannot be used is named with its reason
    (and the exit status is 1); no number is printed for it, and no losses are written
    from nothing or from numbers that are not a calibration."""
    study = load_study(args.study)
    done, failed = [], []
    datas = []
    for path in args.runs:
        if not Path(path).exists():
            failed.append(f"{path}: no such bag")
            continue
        try:
            data = run_data(path, study)
            if args.joint:
                datas.append(data)
            else:
                done.append(calibrate_run(data, bootstrap=args.bootstrap))
        except CalibrationError as err:
            failed.append(str(err))
        except Exception as err:  # a run the calibration fails on is named, not a traceback
            failed.append(f"{path}: the calibration failed ({type(err).__name__}: {err})")
    if args.joint:
        if failed:  # a joint fit of fewer runs than asked shares what was not asked
            failed.append(
                f"no joint fit: {len(failed)} of the {len(args.runs)} runs could not be read"
                " for it; give --joint runs that calibrate"
            )
        else:
            try:
                done = calibrate_joint(datas, bootstrap=args.bootstrap)
            except CalibrationError as err:
                failed.append(f"no joint fit: {err}")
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
                    "regression": regressions(done),
                    "joint": _joint_summary(done) if args.joint else None,
                    "out": args.out,
                },
                indent=2,
            )
        )
    elif args.joint:
        _print_joint(done, theory)
    else:
        for c in done:
            _print_run(c, theory[(c.data.design, c.data.grasp)])
        for what, row in (regressions(done) or {}).items():
            print(
                f"measured {what} over {len(done)} runs, on the "
                + "; on the ".join(
                    f"{'uncalibrated' if key == 'predicted' else key} prediction: slope"
                    f" {v['slope']:.3f} (R² {v['r2']:.3f})"
                    for key, v in row.items()
                )
            )
        print(
            f"wraps model over {len(done)} run(s): e = {losses.base_efficiency:.3f} x"
            f" {losses.per_joint_efficiency:.3f}^(joints wrapped - 1)"
        )
        if args.out:
            print(f"losses written to {args.out}")
    return 1 if failed else 0
