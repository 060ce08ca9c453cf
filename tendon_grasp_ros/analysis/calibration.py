"""Calibration of the rig's losses from recorded runs: what the theory leaves out, measured.

For each hold ``k`` of a run, the load cells give the tendon tensions ``t_k`` (hold mean, less
the pretension at which the JR3 was tared) and the JR3 the wrench ``w_k``. The model of the
rig is the theory's statics with four kinds of unknowns:

* a transmission efficiency ``e_j`` per tendon (load-cell tension to tension at the joints:
  pulley friction, and the load cell's gain error, which is indistinguishable from it);
* a contact offset ``c_i`` per finger: where its fingertip force acts, against the designed
  contact point (in the object frame, m);
* the JR3's rotation ``Q`` against the object frame (roll, pitch, yaw about fixed x, y, z);
* a constant wrench ``b`` (the tare's error: the zero of the sensor during the run).

.. math::

    F_{ik} = J_i^{-T} R_i (e_i \\circ t_{ik}), \\qquad
    w_k = \\begin{bmatrix} Q^T \\sum_i F_{ik} \\\\ Q^T \\sum_i (p_i + c_i) \\times F_{ik}
    \\end{bmatrix} + b

The JR3's origin offset ``r`` enters only as ``- r x F``, the same as a common shift of every
contact: with point contacts, the fit sees ``c_i = delta_i - r`` (each finger's seating error
less the sensor's origin offset) and cannot tell the two apart.

The fit is nonlinear least squares over all holds (torques scaled by ``1/L`` so that every
residual is in N, as the theory's wrench coordinates); confidence intervals are 95 % from
the Gauss-Newton covariance ``s^2 (J^T J)^{-1}`` with ``s^2`` the residual variance.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from tendon_grasp_ros.analysis.measured import experimental_quality
from tendon_grasp_ros.analysis.records import read_plan
from tendon_grasp_ros.analysis.run_analysis import (
    ANALYSED_TOPICS,
    RunAnalysis,
    analyze_bag,
    tension_samples,
)
from tendon_grasp_ros.bag.reader import read_bag
from tendon_grasp_ros.design.losses import RigLosses
from tendon_grasp_ros.design.study import Study, grasp_geometry
from tendon_grasp_ros.hardware.sim.fingers import finger_tendon_names

#: Two-sided 95 % normal quantile.
Z95 = 1.959963984540054
#: Fewest holds per unknown for a fit.
MIN_HOLDS_PER_UNKNOWN = 1.5


@dataclass
class RunData:
    """What a calibration takes from one run."""

    path: Path
    grasp: str
    design: str
    tendon_names: list[str]
    tensions_n: np.ndarray  # (k, n): hold-mean tensions above the pretension
    wrenches: np.ndarray  # (k, 6): hold-mean JR3 wrenches (N, N·m)
    plan_tensions_n: np.ndarray  # (m, n): every planned step, above the pretension
    jacobians: list[np.ndarray]
    moment_arms: list[np.ndarray]
    points_m: list[np.ndarray]
    analysis: RunAnalysis


class CalibrationError(ValueError):
    """A run cannot be calibrated; the message says why and what to do."""


def run_data(path: str | Path, study: Study) -> RunData:
    """Read one run for calibration: its valid holds, their tensions and wrenches.

    Only a valid run is calibrated from (an invalid one would teach the model its faults),
    and only one whose plan names the design's tendons in the channel map's order (the
    model's columns are the design's tendons: another order would swap their
    efficiencies); anything else is a :class:`CalibrationError` saying why."""
    try:
        bag = read_bag(path, ANALYSED_TOPICS)
    except (OSError, ValueError) as err:
        raise CalibrationError(f"{path}: unreadable bag: {err}") from err
    run = analyze_bag(bag)
    if run.prediction is None or run.holds is None or not len(run.holds.windows):
        why = "; ".join(run.reasons) or "no valid hold"
        raise CalibrationError(f"{path}: no holds to calibrate from ({why})")
    if not run.valid:
        raise CalibrationError(
            f"{path}: the run is invalid ({'; '.join(run.reasons)}); a calibration from it"
            " would learn its faults: calibrate from valid runs only"
        )
    try:
        plan = read_plan(bag)
    except ValueError as err:  # a valid run has a readable plan: this is the analysis' word
        raise CalibrationError(f"{path}: {err}") from None
    names = list(plan.tendon_names)
    grasp, design = run.prediction.grasp, run.prediction.design
    if design not in study.designs:
        raise CalibrationError(
            f"{path}: design '{design}' is not in the study {study.path}; give the study the"
            " run used (--study)"
        )
    grasps = {g.name: g for g in study.grasps}
    if grasp not in grasps:
        raise CalibrationError(
            f"{path}: grasp '{grasp}' is not in the study {study.path}; give the study the"
            " run used (--study)"
        )
    d = study.designs[design]
    expected = [n for k in range(2) for n in finger_tendon_names(k, d.tendon_count)]
    if names != expected:
        raise CalibrationError(
            f"{path}: the plan's tendons {names} are not the design '{design}''s"
            f" {expected} in the channel map's order: the efficiencies would be"
            " assigned to the wrong tendons"
        )
    samples = tension_samples(bag, names, True)
    if samples is None:
        raise CalibrationError(f"{path}: no /tendons/tension samples of the plan's tendons")
    times, T = samples
    settle = run.rules.settle_s
    rows = []
    for w in run.holds.windows:
        sel = (times >= w.start_s + settle) & (times <= w.end_s)
        if not np.any(sel):
            raise CalibrationError(f"{path}: hold of step {w.step} has no tension samples")
        rows.append(T[sel].mean(axis=0))
    tensions = np.asarray(rows) - plan.pretension_n
    if not np.all(np.isfinite(tensions)):
        raise CalibrationError(f"{path}: hold-mean tensions that are not finite")
    geometry = grasp_geometry(study, grasps[grasp])
    return RunData(
        Path(path),
        grasp,
        design,
        names,
        tensions,
        np.asarray(run.holds.mean, dtype=float),
        np.array([s.tensions_n for s in plan.steps], dtype=float) - plan.pretension_n,
        [g.jacobian for g in geometry],
        [d.moment_arms for _ in geometry],
        [np.asarray(g.point_m, dtype=float) for g in geometry],
        run,
    )


@dataclass(frozen=True)
class Estimate:
    """A fitted value and its 95 % confidence half-width (same shape)."""

    value: np.ndarray
    ci95: np.ndarray

    def as_dict(self) -> dict:
        return {"value": self.value.tolist(), "ci95": self.ci95.tolist()}


@dataclass
class RunCalibration:
    """The fitted model of one run and the predictions it makes."""

    data: RunData
    efficiencies: Estimate  # (n,)
    contact_offsets_m: Estimate  # (fingers, 3)
    jr3_rotation_deg: Estimate  # (3,)
    zero_wrench: Estimate  # (6,) N, N·m
    rms_residual_n: float
    holds: int
    predicted_quality: float
    predicted_volume_root: float
    calibrated_quality: float
    calibrated_volume_root: float
    measured_quality: float
    measured_volume_root: float

    def as_dict(self) -> dict:
        d = self.data
        return {
            "run": str(d.path),
            "grasp": d.grasp,
            "design": d.design,
            "holds": self.holds,
            "tendon_names": d.tendon_names,
            "efficiencies": self.efficiencies.as_dict(),
            "contact_offsets_m": self.contact_offsets_m.as_dict(),
            "jr3_rotation_deg": self.jr3_rotation_deg.as_dict(),
            "zero_wrench": self.zero_wrench.as_dict(),
            "rms_residual_n": self.rms_residual_n,
            "predicted_quality": self.predicted_quality,
            "calibrated_quality": self.calibrated_quality,
            "measured_quality": self.measured_quality,
            "predicted_volume_root": self.predicted_volume_root,
            "calibrated_volume_root": self.calibrated_volume_root,
            "measured_volume_root": self.measured_volume_root,
        }


class RigModel:
    """The calibration model of one run's fingers (see the module docstring)."""

    def __init__(self, data: RunData) -> None:
        self.G = [np.linalg.solve(J.T, R) for J, R in zip(data.jacobians, data.moment_arms)]
        self.points = data.points_m
        self.sizes = [G.shape[1] for G in self.G]
        self.n = sum(self.sizes)
        self.fingers = len(self.G)
        self.L = data.analysis.prediction.torque_scale_m
        if self.n != data.tensions_n.shape[1]:
            raise CalibrationError(
                f"{data.path}: the plan has {data.tensions_n.shape[1]} tendons, the design"
                f" '{data.design}' {self.n}: give the study the run used (--study)"
            )

    @property
    def unknowns(self) -> int:
        return self.n + 3 * self.fingers + 3 + 6

    def split(self, x: np.ndarray):
        n, f = self.n, self.fingers
        return x[:n], x[n : n + 3 * f].reshape(f, 3), x[n + 3 * f : n + 3 * f + 3], x[-6:]

    def wrenches(self, x: np.ndarray, tensions: np.ndarray, zero: bool = True) -> np.ndarray:
        """Model wrenches (k, 6) in the JR3 frame for tensions (k, n) above the tare's."""
        e, c, rpy, b = self.split(x)
        Q = Rotation.from_euler("xyz", rpy, degrees=True).as_matrix()
        F = np.zeros((len(tensions), 3))
        tau = np.zeros((len(tensions), 3))
        k = 0
        for i, G in enumerate(self.G):
            m = G.shape[1]
            Fi = (tensions[:, k : k + m] * e[k : k + m]) @ G.T
            F += Fi
            tau += np.cross(self.points[i] + c[i], Fi)
            k += m
        out = np.hstack([F @ Q, tau @ Q])
        return out + b if zero else out

    def start(self) -> np.ndarray:
        return np.concatenate([np.ones(self.n), np.zeros(3 * self.fingers + 3 + 6)])


def _scaled(W: np.ndarray, L: float) -> np.ndarray:
    out = np.array(W, dtype=float, copy=True)
    out[:, 3:] /= L
    return out


def calibrate_run(data: RunData) -> RunCalibration:
    """Fit the model of one run by least squares over its holds; predictions beside it.

    A fit that does not converge, or gives a value or a prediction that is not a finite
    number, is a :class:`CalibrationError` saying so, not numbers to print: the same for
    any error of the fit itself."""
    try:
        return _calibrate_run(data)
    except CalibrationError:
        raise
    except Exception as err:  # the fit's libraries raise their own types
        raise CalibrationError(
            f"{data.path}: the calibration failed ({type(err).__name__}: {err})"
        ) from err


def _calibrate_run(data: RunData) -> RunCalibration:
    model = RigModel(data)
    k = len(data.tensions_n)
    if k * 6 < MIN_HOLDS_PER_UNKNOWN * model.unknowns:
        raise CalibrationError(
            f"{data.path}: {k} holds cannot fit {model.unknowns} unknowns; calibrate from a"
            f" run of at least {int(np.ceil(MIN_HOLDS_PER_UNKNOWN * model.unknowns / 6))}"
            " steps (a full plan is best)"
        )
    target = _scaled(data.wrenches, model.L)

    def residual(x: np.ndarray) -> np.ndarray:
        return (_scaled(model.wrenches(x, data.tensions_n), model.L) - target).ravel()

    fit = least_squares(residual, model.start(), x_scale="jac", method="lm")
    if not fit.success or not np.all(np.isfinite(fit.x)) or not np.all(np.isfinite(fit.fun)):
        raise CalibrationError(
            f"{data.path}: the fit of {model.unknowns} unknowns over {k} holds did not"
            f" converge ({fit.message}): no calibration from this run"
        )
    dof = max(1, fit.fun.size - fit.x.size)
    s2 = float(fit.fun @ fit.fun) / dof
    JTJ = fit.jac.T @ fit.jac
    cov = np.linalg.pinv(JTJ) * s2
    half = Z95 * np.sqrt(np.clip(np.diag(cov), 0.0, None))
    unseen = np.abs(np.diag(JTJ)) < 1e-12 * max(1.0, np.abs(np.diag(JTJ)).max())
    half[unseen] = np.inf  # a parameter the holds do not move: unknown
    e, c, rpy, b = model.split(fit.x)
    he, hc, hr, hb = model.split(half)
    pred = data.analysis.prediction
    d = pred.dimension
    cal = experimental_quality(
        model.wrenches(fit.x, data.plan_tensions_n, zero=False), pred.basis, pred.torque_scale_m
    )
    run = data.analysis
    if not (np.isfinite(cal.quality) and np.isfinite(cal.volume) and cal.volume >= 0):
        raise CalibrationError(
            f"{data.path}: the calibrated model predicts quality {cal.quality}, volume"
            f" {cal.volume}: not a prediction"
        )
    return RunCalibration(
        data,
        Estimate(e, he),
        Estimate(c, hc),
        Estimate(rpy, hr),
        Estimate(b, hb),
        float(np.sqrt(fit.fun @ fit.fun / fit.fun.size)),
        k,
        float(run.reference_quality),
        float(run.volume_root(False)),
        cal.quality,
        cal.volume ** (1.0 / d),
        float(run.measured_quality),
        float(run.volume_root(True)),
    )


def _weighted_mean(values: list[np.ndarray], halves: list[np.ndarray]) -> np.ndarray:
    """Inverse-variance weighted mean of estimates (an infinite half-width weighs nothing;
    with no finite one, the plain mean)."""
    V, H = np.asarray(values, dtype=float), np.asarray(halves, dtype=float)
    w = np.where(np.isfinite(H) & (H > 0), 1.0 / np.maximum(H, 1e-300) ** 2, 0.0)
    total = w.sum(axis=0)
    plain = V.mean(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = (w * V).sum(axis=0) / total
    return np.where(total > 0, mean, plain)


#: What a transmission efficiency can be (the losses file's range: ``design.losses``).
EFFICIENCY_RANGE = (0.0, 1.5)


def determined(est: Estimate) -> np.ndarray:
    """Which efficiencies of ``est`` a run measured: the whole 95 % interval inside
    :data:`EFFICIENCY_RANGE` (a tendon the holds barely pull has an interval of tens, and
    an estimate that says nothing of it)."""
    low, high = EFFICIENCY_RANGE
    v, h = np.asarray(est.value, dtype=float), np.asarray(est.ci95, dtype=float)
    with np.errstate(invalid="ignore"):
        return np.isfinite(h) & (v - h > low) & (v + h <= high)


def combine(calibrations: list[RunCalibration]) -> RigLosses:
    """The rig's losses from calibrated runs: per design and tendon, per grasp and finger,
    weighted means; the wraps model :math:`e = e_0 e_j^{w-1}` fitted to every tendon. Only
    the efficiencies a run determined (:func:`determined`) are kept per tendon."""
    if not calibrations:
        raise CalibrationError("no calibrated run to combine")
    by_design: dict[str, list[RunCalibration]] = {}
    by_grasp: dict[str, list[RunCalibration]] = {}
    for c in calibrations:
        by_design.setdefault(c.data.design, []).append(c)
        by_grasp.setdefault(c.data.grasp, []).append(c)
    tendons = {}
    for design, cs in by_design.items():
        names = cs[0].data.tendon_names
        mean = _weighted_mean(
            [c.efficiencies.value for c in cs], [c.efficiencies.ci95 for c in cs]
        )
        seen = np.any([determined(c.efficiencies) for c in cs], axis=0)
        # a tendon no run pulled, or pulled too little to tell, is left to the wraps model
        tendons[design] = {n: float(e) for n, e, s in zip(names, mean, seen) if s}
    offsets = {
        grasp: [
            tuple(float(x) for x in row)
            for row in _weighted_mean(
                [c.contact_offsets_m.value for c in cs], [c.contact_offsets_m.ci95 for c in cs]
            )
        ]
        for grasp, cs in by_grasp.items()
    }
    rotation = _weighted_mean(
        [c.jr3_rotation_deg.value for c in calibrations],
        [c.jr3_rotation_deg.ci95 for c in calibrations],
    )
    base, per_joint = _wraps_fit(calibrations)
    return RigLosses(
        base_efficiency=base,
        per_joint_efficiency=per_joint,
        tendon_efficiencies=tendons,
        contact_offsets_m=offsets,
        jr3_rotation_deg=tuple(float(x) for x in rotation),  # type: ignore[arg-type]
        runs=tuple(str(c.data.path) for c in calibrations),
    )


def _wraps_fit(calibrations: list[RunCalibration]) -> tuple[float, float]:
    """Weighted least squares of ``log e = log e0 + (w - 1) log ej`` over every tendon."""
    w, y, weight = [], [], []
    for c in calibrations:
        wraps = np.concatenate([np.count_nonzero(R, axis=0) for R in c.data.moment_arms])
        e, h = c.efficiencies.value, c.efficiencies.ci95
        ok = determined(c.efficiencies) & (h > 0)
        w.extend(wraps[ok] - 1)
        y.extend(np.log(e[ok]))
        weight.extend((e[ok] / h[ok]) ** 2)  # 1 / var(log e)
    if not y:
        return 1.0, 1.0
    X = np.column_stack([np.ones(len(w)), np.asarray(w, dtype=float)])
    sw = np.sqrt(np.asarray(weight))
    if np.ptp(w) == 0:  # every tendon wraps as many joints: no slope to fit
        return float(np.exp(np.average(y, weights=weight))), 1.0
    coef, *_ = np.linalg.lstsq(X * sw[:, None], np.asarray(y) * sw, rcond=None)
    return float(np.exp(coef[0])), float(np.exp(coef[1]))
