"""What a trial on the simulated rig measures once every hold has settled, without running it.

A hold of the simulated rig ends, after its transients, where the statics say: the PI loop
has driven each load-cell *reading* to its set-point, so with a channel's gain ``g`` and
offset ``o`` the true tension is ``(s - o) / g``; the JR3 was tared at the pretension
``s0``, so the hold's mean wrench is ``W diag(1/g) (s - s0)`` with ``W`` the rig's wrench
map of the mounting (friction, seating errors, sensor mounting: :func:`rig_statics`). This
module computes that for every step of a test's plan and the quality and volume of the set,
in the prediction's subspace, exactly as the analysis does with the measured holds.

It is the noise-free expectation of a trial: a test compares a real trial on the rig path
with it, and ``bench/bench_loss_model.py`` uses it to see in seconds what a loss model
does to the 18-test campaign (the paper's Figs. 9 and 10).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tendon_grasp_ros.analysis.measured import experimental_quality
from tendon_grasp_ros.analysis.run_analysis import zero_intercept_fit
from tendon_grasp_ros.design.study import Study, evaluate_design
from tendon_grasp_ros.experiment.plan import build_plan
from tendon_grasp_ros.hardware.sim.fingers import finger_tendon_names, sim_fingers
from tendon_grasp_ros.hardware.sim.physics import LoadCells
from tendon_grasp_ros.hardware.sim.rig import CALIBRATION_SEED
from tendon_grasp_ros.hardware.sim.sim_config import SimConfig
from tendon_grasp_ros.hardware.sim.statics import rig_statics


@dataclass(frozen=True)
class SteadyRun:
    """Predicted and settled (noise-free) measured quality and volume^(1/d) of one test."""

    design: str
    grasp: str
    predicted_quality: float
    measured_quality: float
    predicted_volume_root: float
    measured_volume_root: float

    @property
    def quality_ratio(self) -> float:
        return self.measured_quality / self.predicted_quality

    @property
    def volume_ratio(self) -> float:
        return self.measured_volume_root / self.predicted_volume_root


def settled_map(
    sim: SimConfig, study: Study, design: str, grasp: str
) -> tuple[np.ndarray, object]:
    """``A`` (6 x n) with the settled hold wrench ``A (s - s0)`` (N, N·m, JR3 frame) for
    set-points ``s`` above the tare's ``s0``, and the grasp's evaluation."""
    d = study.designs[design]
    evaluation = evaluate_design(study, d)[grasp]
    statics = rig_statics(sim, sim_fingers(study, grasp, d))
    n = statics.W.shape[1]
    seeds = np.random.SeedSequence(sim.seed).spawn(CALIBRATION_SEED + 1)
    cells = LoadCells(
        n,
        sim.load_cell,
        np.random.default_rng(0),
        calibration_rng=np.random.default_rng(seeds[CALIBRATION_SEED]),
    )
    return statics.W / cells.gain, evaluation  # the offsets cancel in the tare


def settled_wrenches(
    sim: SimConfig, study: Study, design: str, grasp: str, pretension_n: float = 1.0
) -> tuple[np.ndarray, object]:
    """The settled hold-mean wrench (k x 6, N and N·m, JR3 frame) of every step of the
    full plan of ``design`` in ``grasp``, and the grasp's evaluation."""
    A, evaluation = settled_map(sim, study, design, grasp)
    tendons = study.designs[design].tendon_count
    names = [list(finger_tendon_names(k, tendons)) for k in range(2)]
    plan = build_plan(evaluation, names, pretension_n=pretension_n)
    S = np.array([s.tensions_n for s in plan.steps])
    return (S - plan.pretension_n) @ A.T, evaluation


def steady_run(sim: SimConfig, study: Study, design: str, grasp: str) -> SteadyRun:
    """The :class:`SteadyRun` of one test (design in grasp) on a rig of ``sim``."""
    W, ev = settled_wrenches(sim, study, design, grasp)
    q = experimental_quality(W, ev.basis, ev.torque_scale_m)
    d = ev.dimension
    return SteadyRun(
        design, grasp, ev.quality, q.quality, ev.volume ** (1.0 / d), q.volume ** (1.0 / d)
    )


def steady_campaign(
    sim: SimConfig, study: Study, designs: list[str], grasps: list[str]
) -> tuple[list[SteadyRun], dict]:
    """Every test of a campaign and the zero-intercept fits of Figs. 9 and 10 over them."""
    runs = [steady_run(sim, study, d, g) for d in designs for g in grasps]
    pq = [r.predicted_quality for r in runs]
    qs, qr2 = zero_intercept_fit(pq, [r.measured_quality for r in runs])
    vs, vr2 = zero_intercept_fit(
        [r.predicted_volume_root for r in runs], [r.measured_volume_root for r in runs]
    )
    return runs, {"quality_slope": qs, "quality_r2": qr2, "volume_slope": vs, "volume_r2": vr2}
