"""Time to calibrate a whole campaign on one core, how well the calibration explains it, and
whether its intervals hold the simulated rig's truth.

Calibrates every test of one or more campaign directories (``tendon-grasp campaign --out
DIR``), one after another in this process with one BLAS thread, and prints for each test:
the time to read and fit it, and its predicted, calibrated-predicted and measured quality;
then the total time (the target: under 30 s for the 18 tests) and the regression slopes of
measured on predicted and on calibrated-predicted quality (the calibration should bring the
slope near 1).

Then the coverage table: each campaign's tests were run on a simulated rig of known losses
(``--sim-config``, one per campaign, in order; default ``config/sim.yaml``: give each
campaign the file it was run with), so for every quantity calibrate reports
(:data:`~tendon_grasp_ros.analysis.calibration.COVERED`) the table counts, per campaign and
over all, the values whose 95 % interval holds the simulated truth
(:func:`~tendon_grasp_ros.analysis.calibration.simulated_truth`) out of those the runs
identify, and how many they do not identify. The target: at least 90 % per quantity and
95 % over all. (The JR3 zero has no truth to compare with: it is each run's tare error.)
Each test of a campaign sees noise of its own (the simulator's seed and the test's fingers,
``statics.noise_seed``), so a campaign's column counts independent draws; its mountings
(the contact offsets per design and grasp, the JR3's mounting, the load cells' gains) are
one draw of the seed, which the column of all campaigns varies.

``--joint``: each campaign's tests also fitted together (``calibrate --joint``: the JR3's
rotation one unknown for all of them, each test's efficiencies and contact offsets its own),
timed, and a second coverage table of those fits. A bag that does not record its rig is
given the record of its campaign's ``--sim-config``.

``--quick`` without DIR: seconds, a campaign of two 12-step tests (``tendon-grasp campaign``,
the lockstep engine: it joins DDS on a free ROS domain) calibrated once, 20 bootstrap refits.

Usage: python bench/bench_calibration.py DIR [DIR ...] [--sim-config FILE ...] [--repeats K]
       [--bootstrap N] [--joint] [--json FILE] [--quick]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # one core: before numpy is imported

import argparse  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from results import Results, add_option  # noqa: E402

from tendon_grasp_ros.analysis.calibration import (  # noqa: E402
    BOOTSTRAP_REFITS,
    calibrate_joint,
    calibrate_run,
    combine,
    coverage,
    run_data,
    simulated_truth,
)
from tendon_grasp_ros.analysis.run_analysis import zero_intercept_fit  # noqa: E402
from tendon_grasp_ros.common.ros_env import use_free_domain  # noqa: E402
from tendon_grasp_ros.design.study import load_study  # noqa: E402
from tendon_grasp_ros.hardware.sim.sim_config import load_sim_config, rig_record  # noqa: E402

#: The rows of the coverage table: (label, quantity, which of its values).
ROWS = (
    ("efficiency (each tendon)", "efficiencies", None),
    ("efficiency at each joint", "joint_efficiencies", None),
    ("contact offset x", "contact_offsets_m", (slice(None), 0)),
    ("contact offset y", "contact_offsets_m", (slice(None), 1)),
    ("contact offset z", "contact_offsets_m", (slice(None), 2)),
    ("JR3 roll", "jr3_rotation_deg", 0),
    ("JR3 pitch", "jr3_rotation_deg", 1),
    ("JR3 yaw", "jr3_rotation_deg", 2),
)


def coverage_counts(
    calibrations, sim, joint: bool = False
) -> dict[str, tuple[int, int, int, float]]:
    """Per row of :data:`ROWS`: values covered, values identifiable, values not identifiable
    and the largest error in units of the half-width, over ``calibrations`` of runs of the
    simulated rig ``sim`` (of one joint fit: its one JR3 rotation counted once)."""
    out = {label: [0, 0, 0, 0.0] for label, _, _ in ROWS}
    for i, c in enumerate(calibrations):
        truth = simulated_truth(c.data, sim)
        cov = coverage(c, truth)
        for label, name, pick in ROWS:
            if joint and i and name == "jr3_rotation_deg":
                continue
            ok, hit = cov[name]
            est = getattr(c, name)
            err = np.abs(est.value - truth[name]) / est.ci95
            if pick is not None:
                ok, hit, err = ok[pick], hit[pick], err[pick]
            row = out[label]
            row[0] += int(np.sum(hit))
            row[1] += int(np.sum(ok))
            row[2] += int(np.size(ok) - np.sum(ok))
            if np.any(ok):
                row[3] = max(row[3], float(np.max(np.asarray(err)[np.asarray(ok)])))
    return {k: tuple(v) for k, v in out.items()}


def _pct(hit: int, n: int) -> str:
    return f"{hit}/{n} ({100.0 * hit / n:.0f} %)" if n else "-"


def quick_campaign(out: Path) -> Path:
    """Two 12-step tests of grasp 1 (``tendon-grasp campaign``, lockstep) into ``out``."""
    use_free_domain(68)  # before the campaign's rclpy: LOCALHOST, a domain no graph is on
    cmd = [
        sys.executable, "-m", "tendon_grasp_ros.cli", "campaign", "--out", str(out),
        "--designs", "best_2n_optimized", "naive_2n", "--grasps", "grasp_1", "--steps", "12",
        "--phases", "0.2", "0.5", "0.2", "--no-progress",
    ]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode not in (0, 1):
        sys.exit(f"campaign failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    return out


RESULTS = Results(__file__)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_option(ap)
    ap.add_argument("campaigns", nargs="*", help="campaigns' output directories")
    ap.add_argument(
        "--sim-config", nargs="+", help="the sim YAML of each campaign (default: the package's)"
    )
    ap.add_argument("--repeats", type=int, default=3, help="whole calibrations timed")
    ap.add_argument("--bootstrap", type=int, default=BOOTSTRAP_REFITS, help="refits per run")
    ap.add_argument(
        "--joint", action="store_true", help="also each campaign's tests fitted together"
    )
    ap.add_argument(
        "--quick", action="store_true", help="seconds: once; without DIR a 2-test campaign"
    )
    if "--quick" in sys.argv[1:]:
        ap.set_defaults(repeats=1, bootstrap=20)
    args = ap.parse_args()
    if not args.campaigns:
        if not args.quick:
            ap.error("give campaign directories (or --quick, which runs a small campaign)")
        with tempfile.TemporaryDirectory() as tmp:
            args.campaigns = [str(quick_campaign(Path(tmp) / "campaign"))]
            status = calibrate(args)
    else:
        status = calibrate(args)
    RESULTS.write(args.json_out)
    return status


def calibrate(args) -> int:
    sims = args.sim_config or [None] * len(args.campaigns)
    if len(sims) != len(args.campaigns):
        print("give one --sim-config per campaign, in order", file=sys.stderr)
        return 2
    study = load_study()
    tables, joint_tables = [], []
    for campaign, sim_path in zip(args.campaigns, sims):
        bags = sorted(
            p for p in Path(campaign).iterdir() if p.is_dir() and (p / "result.json").exists()
        )
        if not bags:
            print(f"no finished tests in {campaign}; run tendon-grasp campaign", file=sys.stderr)
            return 1
        sim = load_sim_config(sim_path)
        print(f"== {campaign} (sim seed {sim.seed}, {len(bags)} tests)")
        totals = []
        for rep in range(args.repeats):
            t0 = time.perf_counter()
            runs = []
            for bag in bags:
                t1 = time.perf_counter()
                c = calibrate_run(run_data(bag, study), bootstrap=args.bootstrap)
                runs.append((c, time.perf_counter() - t1))
            combine([c for c, _ in runs])
            totals.append(time.perf_counter() - t0)
            if rep == 0:
                cs = [c for c, _ in runs]
                _table(runs, f"{Path(campaign).name} (seed {sim.seed})")
                tables.append((f"seed {sim.seed}", coverage_counts(cs, sim)))
        print(
            f"calibration of {len(bags)} tests on one core: min / median / max"
            f" {min(totals):.1f} / {statistics.median(totals):.1f} / {max(totals):.1f} s"
            f" over {args.repeats} runs (target < 30 s)"
        )
        RESULTS.add(
            f"calibration of {Path(campaign).name} (sim seed {sim.seed}, {len(bags)} tests,"
            f" {args.bootstrap} bootstrap refits) on one core", "s", totals, target="< 30 s",
        )  # fmt: skip
        if args.joint and len(cs) >= 2:
            rig = rig_record(sim)
            datas = [c.data if c.data.rig else replace(c.data, rig=rig) for c in cs]
            t0 = time.perf_counter()
            joint = calibrate_joint(datas, bootstrap=args.bootstrap)
            took = time.perf_counter() - t0
            rot = joint[0].jr3_rotation_deg
            print(
                f"joint fit of the {len(cs)} tests: {took:.1f} s; JR3 rotation (deg)"
                + "".join(f" {v:.3f}±{h:.3f}" for v, h in zip(rot.value, rot.ci95))
                + " (alone: median ±"
                + " ±".join(
                    f"{np.median([c.jr3_rotation_deg.ci95[i] for c in cs]):.3f}" for i in range(3)
                )
                + f"; truth {' '.join(f'{v:g}' for v in sim.mounting.jr3_rotation_deg)})"
            )
            RESULTS.add(
                f"joint calibration of {Path(campaign).name} ({len(cs)} tests) on one core",
                "s", took,
            )  # fmt: skip
            joint_tables.append((f"seed {sim.seed}", coverage_counts(joint, sim, joint=True)))
    _coverage_table(tables)
    if joint_tables:
        _coverage_table(joint_tables, "each campaign's tests fitted together (--joint)")
    return 0


def _table(runs, campaign: str) -> None:
    print(f"{'test':<36} {'holds':>5} {'s':>5} {'pred Q':>7} {'cal Q':>7} {'meas Q':>7}")
    for c, s in runs:
        print(
            f"{c.data.path.name:<36} {c.holds:>5} {s:>5.2f} {c.predicted_quality:>7.4f}"
            f" {c.calibrated_quality:>7.4f} {c.measured_quality:>7.4f}"
        )
    cs = [c for c, _ in runs]
    meas = [c.measured_quality for c in cs]
    if len(cs) >= 2:
        raw, r2 = zero_intercept_fit([c.predicted_quality for c in cs], meas)
        cal, r2c = zero_intercept_fit([c.calibrated_quality for c in cs], meas)
        print(
            f"measured on predicted quality: slope {raw:.3f} (R² {r2:.3f}); on calibrated"
            f" prediction: slope {cal:.3f} (R² {r2c:.3f})"
        )
        RESULTS.add(
            f"{campaign}: slope of measured on calibrated-predicted quality", "", cal,
            baseline=raw, baseline_label="on the uncalibrated prediction",
        )  # fmt: skip
        RESULTS.add(f"{campaign}: R² of that fit", "", r2c)


def _coverage_table(tables, fit: str = "each test alone") -> None:
    """Covered / identifiable per quantity and campaign, and over all (target >= 90 % each,
    >= 95 % over all), then the values not identified and the worst error / half-width."""
    print(
        f"\ncoverage of the simulated truth by the 95 % intervals, {fit} (covered / identifiable):"
    )
    heads = [name for name, _ in tables]
    print(
        f"{'quantity':<26} " + " ".join(f"{h:>16}" for h in heads) + f" {'all':>16}  unid.  worst"
    )
    total = [0, 0]
    for label, _, _ in ROWS:
        cells, hit, n, unid, worst = [], 0, 0, 0, 0.0
        for _, t in tables:
            h, k, u, w = t[label]
            cells.append(_pct(h, k))
            hit, n, unid, worst = hit + h, n + k, unid + u, max(worst, w)
        total[0] += hit
        total[1] += n
        if n:
            RESULTS.add(
                f"coverage of the simulated truth by the 95 % intervals, {fit}: {label}", "%",
                100.0 * hit / n, target=">= 90 %",
            )  # fmt: skip
        print(
            f"{label:<26} " + " ".join(f"{c:>16}" for c in cells) + f" {_pct(hit, n):>16}"
            f"  {unid:>5}  {worst:.2f}"
        )
    print(f"{'over all':<26} {_pct(*total)} (targets: >= 90 % per quantity, >= 95 % over all)")
    if total[1]:
        RESULTS.add(
            f"coverage of the simulated truth by the 95 % intervals, {fit}: over all", "%",
            100.0 * total[0] / total[1], target=">= 95 %",
        )  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())
