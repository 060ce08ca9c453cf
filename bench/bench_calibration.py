"""Time to calibrate a whole campaign on one core, and how well the calibration explains it.

Calibrates every test of a campaign directory (``tendon-grasp campaign --out DIR``), one after
another in this process with one BLAS thread, and prints for each: the time to read and fit
it, and its predicted, calibrated-predicted and measured quality; then the total time (the
target: under 30 s for the 18 tests) and the regression slopes of measured on predicted and
on calibrated-predicted quality (the calibration should bring the slope near 1).

Usage: python bench/bench_calibration.py CAMPAIGN_DIR [--repeats K]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # one core: before numpy is imported

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from tendon_grasp_ros.analysis.calibration import calibrate_run, combine, run_data  # noqa: E402
from tendon_grasp_ros.analysis.run_analysis import zero_intercept_fit  # noqa: E402
from tendon_grasp_ros.design.study import load_study  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("campaign", help="a campaign's output directory")
    ap.add_argument("--repeats", type=int, default=3, help="whole calibrations timed")
    args = ap.parse_args()
    bags = sorted(
        p for p in Path(args.campaign).iterdir() if p.is_dir() and (p / "result.json").exists()
    )
    if not bags:
        print(f"no finished tests in {args.campaign}; run tendon-grasp campaign", file=sys.stderr)
        return 1
    study = load_study()
    totals = []
    for rep in range(args.repeats):
        t0 = time.perf_counter()
        runs = []
        for bag in bags:
            t1 = time.perf_counter()
            c = calibrate_run(run_data(bag, study))
            runs.append((c, time.perf_counter() - t1))
        combine([c for c, _ in runs])
        totals.append(time.perf_counter() - t0)
        if rep == 0:
            print(f"{'test':<36} {'holds':>5} {'s':>5} {'pred Q':>7} {'cal Q':>7} {'meas Q':>7}")
            for c, s in runs:
                print(
                    f"{c.data.path.name:<36} {c.holds:>5} {s:>5.2f} {c.predicted_quality:>7.4f}"
                    f" {c.calibrated_quality:>7.4f} {c.measured_quality:>7.4f}"
                )
            cs = [c for c, _ in runs]
            meas = [c.measured_quality for c in cs]
            raw, r2 = zero_intercept_fit([c.predicted_quality for c in cs], meas)
            cal, r2c = zero_intercept_fit([c.calibrated_quality for c in cs], meas)
            print(
                f"measured on predicted quality: slope {raw:.3f} (R² {r2:.3f}); on calibrated"
                f" prediction: slope {cal:.3f} (R² {r2c:.3f})"
            )
    print(
        f"calibration of {len(bags)} tests on one core: min / median / max"
        f" {min(totals):.1f} / {statistics.median(totals):.1f} / {max(totals):.1f} s"
        f" over {args.repeats} runs (target < 30 s)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
