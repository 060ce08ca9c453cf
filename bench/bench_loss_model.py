"""What each loss of the simulated rig does to the 18-test campaign (Figs. 9 and 10), in seconds.

Uses the steady-state model of the rig (``experiment/steady_state.py``: what every hold
settles to, without noise) instead of running the trials. Prints, for the shipped
``config/sim.yaml``:

* the baselines: no loss at all, and the old uniform 0.7 efficiency;
* each cause alone (capstan friction, seating errors, load-cell gain errors, the JR3's
  mounting), then all together: the quality slope, the volume^(1/5) slope, their R², and the
  best 2N optimized / naive 2N grasp-1 quality ratio, beside the paper's figures;
* all together over ``--seeds`` seeds (each seed another set of mountings and load-cell
  calibrations): min / median / max of each figure.

A whole campaign on the rig path (``tendon-grasp campaign``) is what
``docs/operator-guide.md`` reports (the simulated rig's losses); this bench shows why its
figures are what they are, and how much each cause moves them.

Usage: python bench/bench_loss_model.py [--seeds N] [--sim-config FILE] [--json FILE] [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import replace

from results import Results, add_option

from tendon_grasp_ros.analysis.paper import PAPER, QUALITY_COMPARISON
from tendon_grasp_ros.commands.campaign import load_campaign
from tendon_grasp_ros.design.study import load_study
from tendon_grasp_ros.experiment.steady_state import steady_campaign
from tendon_grasp_ros.hardware.sim.sim_config import (
    FrictionParams,
    MountingParams,
    load_sim_config,
)

KEYS = ("quality_slope", "quality_r2", "volume_slope", "volume_r2", "ratio")


def figures(sim, study, designs, grasps) -> dict:
    runs, fit = steady_campaign(sim, study, designs, grasps)
    (d1, g1), (d2, g2) = QUALITY_COMPARISON
    q = {(r.design, r.grasp): r.measured_quality for r in runs}
    fit["ratio"] = q[(d1, g1)] / q[(d2, g2)]
    return fit


def row(label: str, f: dict) -> str:
    return (
        f"{label:<34} {f['quality_slope']:>7.3f} {f['quality_r2']:>6.3f}"
        f" {f['volume_slope']:>7.3f} {f['volume_r2']:>6.3f} {f['ratio'] - 1:>+7.0%}"
    )


def main() -> None:
    results = Results(__file__)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_option(ap)
    ap.add_argument("--seeds", type=int, default=8, help="seeds of the spread (default 8)")
    ap.add_argument("--sim-config", help="sim YAML (default: config/sim.yaml)")
    ap.add_argument(
        "--quick", action="store_true", help="seconds: the two tests of the ratio, one seed"
    )
    if "--quick" in sys.argv[1:]:
        ap.set_defaults(seeds=1)
    args = ap.parse_args()
    t0 = time.perf_counter()
    study = load_study()
    designs, grasps = load_campaign(None, study)
    if args.quick:  # the tests of the best / naive ratio alone
        designs = list(dict.fromkeys(d for d, _ in QUALITY_COMPARISON))
        grasps = list(dict.fromkeys(g for _, g in QUALITY_COMPARISON))
    sim = load_sim_config(args.sim_config)
    none = replace(
        sim,
        friction=FrictionParams(model="none"),
        mounting=MountingParams(),
        load_cell=replace(sim.load_cell, gain_error_std=0.0, offset_error_std_n=0.0),
    )
    cases = [
        ("no loss", none),
        ("uniform 0.7 (the old default)", replace(none, friction=FrictionParams("uniform", 0.7))),
        ("friction only", replace(none, friction=sim.friction)),
        (
            "seating errors only",
            replace(
                none,
                mounting=replace(
                    MountingParams(), contact_offset_std_m=sim.mounting.contact_offset_std_m
                ),
            ),
        ),
        ("load-cell gain errors only", replace(none, load_cell=sim.load_cell)),
        (
            "JR3 mounting only",
            replace(none, mounting=replace(sim.mounting, contact_offset_std_m=0.0)),
        ),
        (f"all (sim.yaml, seed {sim.seed})", sim),
    ]
    print(f"{len(designs) * len(grasps)} tests, steady-state model of the simulated rig")
    print(f"{'case':<34} {'Q slope':>7} {'Q R²':>6} {'V slope':>7} {'V R²':>6} {'best/naive':>7}")
    print(
        f"{'paper':<34} {PAPER['quality_slope']:>7.3f} {'-':>6} {PAPER['volume_slope']:>7.3f}"
        f" {'-':>6} {PAPER['best_2n_optimized_vs_naive_2n_grasp_1'] - 1:>+7.0%}"
    )
    got = {}
    for label, cfg in cases:
        got[label] = figures(cfg, study, designs, grasps)
        print(row(label, got[label]))
    spread = [figures(replace(sim, seed=s), study, designs, grasps) for s in range(args.seeds)]
    print(f"all causes over seeds 0..{args.seeds - 1} (min / median / max):")
    for k in KEYS:
        vals = [f[k] for f in spread]
        if k == "ratio":
            vals = [v - 1 for v in vals]
            text = " / ".join(f"{v:+.0%}" for v in (min(vals), statistics.median(vals), max(vals)))
        else:
            text = " / ".join(f"{v:.3f}" for v in (min(vals), statistics.median(vals), max(vals)))
        print(f"  {k:<14} {text}")
    print(f"({time.perf_counter() - t0:.0f} s)")
    tests = f"{len(designs) * len(grasps)} tests, steady-state model"
    shipped, old = got[cases[-1][0]], got[cases[1][0]]
    names = {
        "quality_slope": ("quality slope", "0.70 ± 0.03"),
        "volume_slope": ("volume^(1/5) slope", "0.91 ± 0.03"),
        "ratio": ("best 2N optimized / naive 2N grasp-1 quality", None),
    }
    for k, (name, target) in names.items():
        results.add(
            f"{name}, every loss of sim.yaml (seed {sim.seed}; {tests})", "", shipped[k],
            baseline=old[k], baseline_label="uniform 0.7 (the old default)", target=target,
        )  # fmt: skip
    for k, (name, _) in names.items():
        results.add(
            f"{name}, every loss, over seeds 0..{args.seeds - 1}", "", [f[k] for f in spread]
        )
    results.add("the bench's own time", "s", time.perf_counter() - t0)
    results.write(args.json_out)


if __name__ == "__main__":
    main()
