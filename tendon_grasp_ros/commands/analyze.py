"""`tendon-grasp analyze`: measured vs predicted grasp quality of recorded runs."""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path

from tendon_grasp_ros.analysis.hold_validation import HoldRules
from tendon_grasp_ros.analysis.holds import DEFAULT_SETTLE_S
from tendon_grasp_ros.analysis.paper import PAPER, quality_comparison
from tendon_grasp_ros.analysis.run_analysis import analyze_run, zero_intercept_fit
from tendon_grasp_ros.analysis.run_plots import force_slice_plot, parity_plot, parity_points_plot


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "analyze",
        help="measured vs predicted quality of recorded runs (bag directories or .mcap files)",
        description="For each run: hold-phase mean JR3 wrenches -> experimental grasp wrench "
        "set -> quality and volume in the prediction's subspace. Across runs: the "
        "zero-intercept regression of measured on predicted quality (paper Fig. 9: slope "
        "0.70) and volume^(1/d) (Fig. 10: slope 0.91).",
    )
    p.add_argument("runs", nargs="+", help="bag directories or .mcap files")
    p.add_argument(
        "--settle",
        type=settle_seconds,
        default=None,
        help="seconds dropped at the start of every hold (default: the bag's rule, else"
        f" {DEFAULT_SETTLE_S})",
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--plots", help="directory for PNG plots")
    p.add_argument("--csv", help="write the per-run table to this CSV file")
    p.set_defaults(func=run)


def settle_seconds(text: str) -> float:
    """``--settle``: a finite number of seconds within the hold rules' range."""
    low, high = HoldRules.RANGES["settle_s"]
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number of seconds: {text!r}") from None
    if not (math.isfinite(value) and low <= value <= high):
        raise argparse.ArgumentTypeError(f"{text} s: expected a finite value in [{low}, {high}]")
    return value


def counted(row: dict) -> bool:
    """A row of a run the fits count: it says ``valid: true`` (a row without the key is
    not valid) and holds a finite measured and predicted quality."""
    return row.get("valid") is True and all(
        isinstance(row.get(k), (int, float))
        and not isinstance(row.get(k), bool)
        and math.isfinite(row[k])
        for k in ("measured_quality", "predicted_quality")
    )


def summarize(rows: list[dict]) -> dict:
    """Zero-intercept fits over the valid runs given as ``RunAnalysis.as_dict()`` rows;
    every other run is counted and left out, and named with its reasons.

    ``valid`` says whether the summary is over every run given: False when any run is
    left out (invalid, unreadable, or a row without the numbers), its ``reasons`` saying
    which and why, so that fits over a part of the runs are never taken for fits over all.
    """
    ok = [r for r in rows if counted(r)]
    left_out = [r for r in rows if not counted(r)]
    invalid = [r.get("run") for r in left_out]
    reasons = []
    for r in left_out:
        why = r.get("reasons") or (
            ["the row says valid but lacks a finite measured or predicted quality"]
            if r.get("valid") is True
            else ["the row does not say valid: true"]
        )
        reasons.append(f"{r.get('run')}: {'; '.join(map(str, why))}")
    out = {
        "runs_analysed": len(ok),
        "runs_given": len(rows),
        "runs_invalid": invalid,
        "valid": bool(rows) and not left_out,
        "reasons": reasons,
        "paper": PAPER,
    }
    # A run whose predicted set leaves the origin outside (quality 0, a small subset) says
    # nothing about the slope: it is not fitted.
    fit = [
        r
        for r in ok
        if r["predicted_quality"]
        and r.get("predicted_volume_root")
        and r.get("measured_volume_root") is not None
    ]
    if len(fit) >= 2:
        qs = zero_intercept_fit(
            [r["predicted_quality"] for r in fit], [r["measured_quality"] for r in fit]
        )
        vs = zero_intercept_fit(
            [r["predicted_volume_root"] for r in fit], [r["measured_volume_root"] for r in fit]
        )
        out.update(quality_slope=qs[0], quality_r2=qs[1], volume_slope=vs[0], volume_r2=vs[1])
        out["runs_fitted"] = len(fit)
    ratio = quality_comparison(ok)
    if ratio is not None:
        out["best_2n_optimized_vs_naive_2n_grasp_1"] = ratio
    elif ok:
        out["regression"] = (
            f"not fitted: {len(fit)} of {len(ok)} runs have a predicted quality and volume > 0;"
            " it needs two (use more steps per run)"
        )
    return out


def calibrated_parity_plot(runs, path: Path) -> Path | None:
    """Measured quality on the quality each valid run's own calibration predicts (the
    package's study; runs it cannot calibrate are left out, and said so)."""
    from tendon_grasp_ros.analysis.calibration import CalibrationError, calibrate_run, run_data
    from tendon_grasp_ros.design.study import load_study

    study = load_study()
    x, y, groups = [], [], []
    for r in runs:
        if not r.valid:
            continue
        try:
            c = calibrate_run(run_data(r.path, study))
        except CalibrationError as err:
            print(f"calibrated parity plot: {err}", file=sys.stderr)
            continue
        x.append(c.calibrated_quality)
        y.append(c.measured_quality)
        groups.append(c.data.grasp)
    return parity_points_plot(
        x, y, groups, path, "grasp quality (N)", predicted="calibrated-predicted"
    )


def _plots(args: argparse.Namespace, runs) -> list[Path]:
    """The PNG plots of ``--plots`` (none without it)."""
    plots: list[Path] = []
    if not args.plots:
        return plots
    out = Path(args.plots)
    out.mkdir(parents=True, exist_ok=True)
    plots += [
        p
        for p in (
            parity_plot(runs, out / "fig9_quality_parity.png"),
            parity_plot(runs, out / "fig10_volume_parity.png", volume=True),
        )
        if p
    ]
    calibrated = calibrated_parity_plot(runs, out / "calibrated_quality_parity.png")
    if calibrated:
        plots.append(calibrated)
    for k, r in enumerate(runs):
        p = force_slice_plot(r, out / f"force_portion_{k:02d}_{Path(r.path).name}.png")
        if p:
            plots.append(p)
    return plots


def run(args: argparse.Namespace) -> int:
    missing = [path for path in args.runs if not Path(path).exists()]
    if len(missing) == len(args.runs):
        raise ValueError("none of the given runs exists")
    for path in missing:
        print(f"{path}: no such bag; an invalid run", file=sys.stderr)
    # a run given that is not there is a row of its own (invalid: no such bag), so that a
    # summary over the others never reads as one over every run given
    runs = [analyze_run(path, args.settle) for path in args.runs]
    status = 0 if all(r.valid for r in runs) else 1
    rows = [r.as_dict() for r in runs]
    summary = summarize(rows)
    if args.csv:
        keys = [k for k in rows[0] if k not in ("notes", "message_counts")]
        try:
            with open(args.csv, "w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=[*keys, "notes"])
                w.writeheader()
                for row in rows:
                    w.writerow({**{k: row[k] for k in keys}, "notes": "; ".join(row["notes"])})
        except OSError as err:
            print(f"tendon-grasp analyze: the CSV is not written: {err}", file=sys.stderr)
            status = 1
    plots = []
    try:
        plots = _plots(args, runs)
    except Exception as err:  # a plot that fails is said, and the status says so
        print(
            f"tendon-grasp analyze: plots not drawn ({type(err).__name__}: {err})",
            file=sys.stderr,
        )
        status = 1
    if args.json:
        print(
            json.dumps(
                {"runs": rows, "summary": summary, "plots": [str(p) for p in plots]}, indent=2
            )
        )
        return status
    print(
        f"{'valid':<5} {'run':<36} {'grasp':<9} {'design':<14} {'pred Q':>8} {'meas Q':>8}"
        f" {'ratio':>6}"
        f" {'pred V^1/d':>10} {'meas V^1/d':>10} {'holds':>5}"
    )
    for r, row in zip(runs, rows):
        fmt = lambda v, w=8: f"{v:>{w}.4f}" if isinstance(v, float) else f"{'-':>{w}}"  # noqa: E731
        print(
            f"{'yes' if r.valid else 'NO':<5} {Path(r.path).name[:36]:<36}"
            f" {str(row['grasp'])[:9]:<9}"
            f" {str(row['design'])[:14]:<14} {fmt(row['predicted_quality'])}"
            f" {fmt(row['measured_quality'])} {fmt(row['quality_ratio'], 6)}"
            f" {fmt(row['predicted_volume_root'], 10)} {fmt(row['measured_volume_root'], 10)}"
            f" {row['holds_used']:>5}"
        )
        for reason in row["reasons"]:
            print(f"    INVALID: {reason}")
        for hold in row["rejected_holds"]:
            print(
                f"    rejected hold: step {hold['step']} attempt {hold['attempt']}: "
                + "; ".join(hold["reasons"])
            )
        for note in row["notes"]:
            print(f"    note: {note}")
    if "quality_slope" in summary:
        print(
            f"zero-intercept fit over {summary['runs_fitted']} runs: quality slope"
            f" {summary['quality_slope']:.3f} (R² {summary['quality_r2']:.3f}; paper 0.70),"
            f" volume^(1/d) slope {summary['volume_slope']:.3f}"
            f" (R² {summary['volume_r2']:.3f}; paper 0.91)"
        )
    if "regression" in summary:
        print(summary["regression"])
    for p in plots:
        print(f"plot: {p}")
    if summary["runs_invalid"]:
        print(
            f"{len(summary['runs_invalid'])} of {len(rows)} run(s) INVALID: their measured"
            " quality is not a measurement of the predicted set (reasons above)",
            file=sys.stderr,
        )
    return status
