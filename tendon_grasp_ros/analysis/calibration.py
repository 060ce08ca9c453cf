"""Calibration of the rig's losses from recorded runs: what the theory leaves out, measured.

For each hold ``k`` of a run, the load cells give the tendon tensions ``t_k`` (hold mean, less
the pretension at which the JR3 was tared) and the JR3 the wrench ``w_k``. The model of the
rig is the theory's statics with four kinds of unknowns:

* a transmission efficiency ``a_{qj}`` of each tendon ``j`` at each joint ``q`` it wraps (load-
  cell tension to the tension acting at that joint: the friction of the pulleys passed so far,
  which grows joint by joint, and the load cell's gain error, which divides every joint of
  the tendon alike and cannot be told from it); each tendon's efficiency ``e_j`` is then the
  one number that best gives its fingertip force, the projection of its force column
  :math:`J^{-T}(R_j \\circ a_j)` on the designed :math:`J^{-T} R_j` (what a losses file holds);
* a contact offset ``c_i`` per finger: where its fingertip force acts, against the designed
  contact point (in the object frame, m);
* the JR3's rotation ``Q`` against the object frame (roll, pitch, yaw about fixed x, y, z);
* a constant wrench ``b`` (the tare's error: the zero of the sensor during the run).

.. math::

    F_{ik} = J_i^{-T} (R_i \\circ A_i)\\, t_{ik}, \\qquad
    w_k = \\begin{bmatrix} Q^T \\sum_i F_{ik} \\\\ Q^T \\sum_i (p_i + c_i) \\times F_{ik}
    \\end{bmatrix} + b

The JR3's origin offset ``r`` enters only as ``- r x F``, the same as a common shift of every
contact: with point contacts, the fit sees ``c_i = delta_i - r`` (each finger's seating error
less the sensor's origin offset) and cannot tell the two apart, so that difference is what
it reports.

The fit is weighted nonlinear least squares over all holds: torques scaled by ``1/L`` so that
every residual is in N, as the theory's wrench coordinates, and each of the six wrench
components weighted by its own residual scale (the JR3's force and torque noise differ), found
from a first unweighted fit. A quantity the holds cannot determine is said so, with why, and
given no number: a tendon the plan never loads; parameters whose columns of the Jacobian are
linearly dependent (a singular value of the column-normalised Jacobian below
:data:`CONFOUNDED_BELOW` of the largest: a direction the grasp does not excite, or two
quantities that move the wrench alike), held at their start and named; an efficiency (a
tendon's, or one at a joint) whose interval reaches beyond :data:`EFFICIENCY_RANGE`. The 95 %
intervals are the larger of the Gauss-Newton one, ``s^2 (J^T J)^{-1}``, and a seeded
bootstrap over the holds (holds drawn with replacement, each draw refitted by one
Gauss-Newton step from the estimate; the draws' variance scaled by ``rows / (rows -
unknowns)``, as ``s^2`` is, for they resample the fit's residuals, smaller than the errors
by what the fit absorbed). The linearised interval weighs each wrench component alone; a
hold's load-cell error moves all six of its components together (each tension is a
regressor read with noise), which only the bootstrap, drawing a hold's six together, keeps:
the linearised intervals alone are too narrow for the contact offsets and the JR3's rotation.

:func:`calibrate_joint` fits several runs of one rig in one least squares
(:class:`_Layout`): the JR3's rotation is every run's, the efficiencies and contact offsets
each mounting's (the runs of one design in one grasp), the zero each run's own. Its
bootstrap draws the k-th holds of all the runs together: what the runs share at the same
place of their plans (a drift of the rig with the plan's time; on the simulated rig, a rerun
of one test replays that test's noise) stays together in a draw, which a draw must not
split.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from scipy.linalg import LinAlgError, cho_factor, cho_solve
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
from tendon_grasp_ros.bag.cdr import string_value
from tendon_grasp_ros.bag.reader import read_bag
from tendon_grasp_ros.common.errors import CalibrationError
from tendon_grasp_ros.design.rig_losses import RigLosses
from tendon_grasp_ros.design.study import Study, grasp_geometry
from tendon_grasp_ros.hardware.sim.fingers import finger_tendon_names

#: Two-sided 95 % normal quantile.
Z95 = 1.959963984540054
#: Fewest holds per unknown for a fit.
MIN_HOLDS_PER_UNKNOWN = 1.5
#: Where the rig's controller reports its ``rig_id`` and rig config (:func:`recorded_rig`).
CONTROLLER_STATE_TOPIC = "/tension_controller/state"
SIM_STATE_TOPIC = "/sim_rig/state"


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
    #: what the run recorded of the rig it ran on (:func:`recorded_rig`); None: nothing that
    #: tells it, for the reason in ``rig_unknown``
    rig: dict | None = None
    rig_unknown: str = ""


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
    rig, rig_unknown = recorded_rig(bag)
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
        rig,
        rig_unknown,
    )


def recorded_rig(bag) -> tuple[dict | None, str]:
    """What a bag recorded of the rig its run ran on, and, when that is nothing that tells
    one rig from another, why.

    A simulated rig's run records its configuration
    (:func:`~tendon_grasp_ros.hardware.sim.sim_config.rig_record`, a digest of the whole
    sim config with its seed): the lockstep engine in the trial config's ``extra.rig``, the
    nodes engine's ``sim_rig`` in its ``/sim_rig/state`` (``rig``, of the rig whose
    ``rig_id`` the tension controller reported). Runs of equal records ran on one rig,
    mounted alike. A real rig's run records the ``rig_id`` its nodes reported and the rig
    config they loaded (``/tension_controller/state``): the operator's word for which rig it
    was. A simulated run without its configuration (the lockstep engine's ``rig_id`` is the
    same for every rig it builds, the nodes engine's one per process) tells nothing."""
    try:
        config = yaml.safe_load(bag.metadata["tendon_grasp_ros"]["config_yaml"]) or {}
    except (KeyError, TypeError, yaml.YAMLError):
        config = {}
    extra = config.get("extra") if isinstance(config, dict) else None
    extra = extra if isinstance(extra, dict) else {}
    if isinstance(extra.get("rig"), dict):
        return dict(extra["rig"]), ""
    state = None
    for _, data in bag.messages.get(CONTROLLER_STATE_TOPIC, []):
        try:
            st = json.loads(string_value(data))
        except (ValueError, struct.error, UnicodeDecodeError):
            continue
        if isinstance(st, dict) and isinstance(st.get("rig_id"), str):
            state = st
    if state is not None:
        records = []
        for _, data in bag.messages.get(SIM_STATE_TOPIC, []):
            try:
                st = json.loads(string_value(data))
            except (ValueError, struct.error, UnicodeDecodeError):
                continue
            if isinstance(st, dict) and st.get("rig_id") == state["rig_id"]:
                records.append(st.get("rig"))
        # every state of the rig the trial ran on names one record (a rig is built once)
        if records and all(isinstance(r, dict) for r in records):
            if all(r == records[0] for r in records):
                return dict(records[0]), ""
            return None, f"{SIM_STATE_TOPIC} of rig {state['rig_id']} names two rig records"
    simulated = extra.get("engine") == "lockstep" or (
        state is not None and state["rig_id"].startswith(("sim-", "lockstep"))
    )
    if simulated:
        return None, (
            "a simulated rig's run that does not record the rig's configuration (a run"
            " recorded before its trial config or its /sim_rig/state held it)"
        )
    if state is None:
        return None, f"no {CONTROLLER_STATE_TOPIC} with a rig_id in the bag"
    limits = state.get("limits") if isinstance(state.get("limits"), dict) else {}
    return {"rig_id": state["rig_id"], "rig_config": limits.get("absolute_from")}, ""


@dataclass(frozen=True)
class Estimate:
    """Fitted values and their 95 % confidence half-widths (same shape), and for each value
    the reason it is not identifiable (``None`` where it is). A value that is not
    identifiable is NaN with an infinite half-width: there is no number to give."""

    value: np.ndarray
    ci95: np.ndarray
    why: np.ndarray | None = None  # object array of str | None, the shape of value

    def __post_init__(self) -> None:
        why = self.why
        if why is None:
            why = np.full(np.shape(self.value), None, dtype=object)
        why = np.asarray(why, dtype=object).reshape(np.shape(self.value))
        value = np.array(self.value, dtype=float)
        ci = np.array(self.ci95, dtype=float)
        unknown = why != None  # noqa: E711 (elementwise over an object array)
        value[unknown], ci[unknown] = np.nan, np.inf
        object.__setattr__(self, "value", value)
        object.__setattr__(self, "ci95", ci)
        object.__setattr__(self, "why", why)

    @property
    def identifiable(self) -> np.ndarray:
        return (self.why == None) & np.isfinite(self.value) & np.isfinite(self.ci95)  # noqa: E711

    def as_dict(self) -> dict:
        """JSON: ``null`` for a value (and its interval) that is not identifiable, with its
        reason in ``not_identifiable`` (``null`` where it is identifiable)."""

        def nested(a, f):
            return np.vectorize(f, otypes=[object])(a).tolist() if np.size(a) else []

        ok = self.identifiable
        return {
            "value": nested(np.where(ok, self.value, np.nan), _number),
            "ci95": nested(np.where(ok, self.ci95, np.nan), _number),
            "not_identifiable": nested(self.why, lambda w: w),
        }

    def __getitem__(self, k) -> Estimate:
        return Estimate(self.value[k], self.ci95[k], self.why[k])


def _number(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None


@dataclass
class RunCalibration:
    """The fitted model of one run and the predictions it makes."""

    data: RunData
    efficiencies: Estimate  # (n,): each tendon's efficiency (projection of its joints')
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
    joint_efficiencies: Estimate | None = None  # (entries,): tendon at each joint it wraps
    joint_entries: list[tuple[str, int]] | None = None  # (tendon name, joint row) of each
    bootstrap_refits: int = 0
    notes: list[str] | None = None
    #: with :func:`calibrate_joint`: every run of the fit (the JR3's rotation theirs), and the
    #: runs of this run's mounting (its efficiencies and contact offsets theirs); None alone
    fitted_with: list[str] | None = None
    mounting_runs: list[str] | None = None

    def as_dict(self) -> dict:
        d = self.data
        return {
            "run": str(d.path),
            "grasp": d.grasp,
            "design": d.design,
            "holds": self.holds,
            "tendon_names": d.tendon_names,
            "efficiencies": self.efficiencies.as_dict(),
            "joint_efficiencies": {
                "entries": [{"tendon": n, "joint": q} for n, q in self.joint_entries or []],
                **(self.joint_efficiencies.as_dict() if self.joint_efficiencies else {}),
            },
            "contact_offsets_m": self.contact_offsets_m.as_dict(),
            "jr3_rotation_deg": self.jr3_rotation_deg.as_dict(),
            "zero_wrench": self.zero_wrench.as_dict(),
            "rms_residual_n": self.rms_residual_n,
            "bootstrap_refits": self.bootstrap_refits,
            "notes": list(self.notes or []),
            "joint": None
            if self.fitted_with is None
            else {"runs": self.fitted_with, "same_mounting": self.mounting_runs},
            "predicted_quality": self.predicted_quality,
            "calibrated_quality": self.calibrated_quality,
            "measured_quality": self.measured_quality,
            "predicted_volume_root": self.predicted_volume_root,
            "calibrated_volume_root": self.calibrated_volume_root,
            "measured_volume_root": self.measured_volume_root,
        }


class RigModel:
    """The calibration model of one run's fingers (see the module docstring).

    Its unknowns, in order: the efficiency of each (tendon, joint) entry the tendons wrap
    (finger by finger, tendon by tendon, proximal joint first), each finger's contact
    offset (3), the JR3's roll, pitch, yaw (deg) and the constant wrench (6)."""

    def __init__(self, data: RunData) -> None:
        self.points = data.points_m
        self.fingers = len(data.jacobians)
        self.L = data.analysis.prediction.torque_scale_m
        sizes = [R.shape[1] for R in data.moment_arms]
        self.n = sum(sizes)
        if self.n != data.tensions_n.shape[1]:
            raise CalibrationError(
                f"{data.path}: the plan has {data.tensions_n.shape[1]} tendons, the design"
                f" '{data.design}' {self.n}: give the study the run used (--study)"
            )
        self.tendon = []  # the column of the tension of each entry
        self.finger = []  # its finger
        self.joint = []  # its joint row
        self.U = []  # its fingertip force per unit tension at full efficiency (3,)
        start = 0
        for i, (J, R) in enumerate(zip(data.jacobians, data.moment_arms)):
            JinvT = np.linalg.inv(np.asarray(J, dtype=float).T)
            for j in range(R.shape[1]):
                for q in range(R.shape[0]):
                    if R[q, j] != 0:
                        self.tendon.append(start + j)
                        self.finger.append(i)
                        self.joint.append(q)
                        self.U.append(JinvT[:, q] * R[q, j])
            start += R.shape[1]
        self.tendon = np.asarray(self.tendon)
        self.finger = np.asarray(self.finger)
        self.U = np.asarray(self.U, dtype=float)
        self.entries = len(self.U)
        # each tendon's efficiency: the projection of its force column on the designed one
        self.projection = np.zeros((self.n, self.entries))
        for j in range(self.n):
            sel = self.tendon == j
            u = self.U[sel].sum(axis=0)
            if u @ u > 0:
                self.projection[j, sel] = self.U[sel] @ u / (u @ u)

    @property
    def unknowns(self) -> int:
        return self.entries + 3 * self.fingers + 3 + 6

    def split(self, x: np.ndarray):
        m, f = self.entries, self.fingers
        return x[:m], x[m : m + 3 * f].reshape(f, 3), x[m + 3 * f : m + 3 * f + 3], x[-6:]

    def start(self) -> np.ndarray:
        return np.concatenate([np.ones(self.entries), np.zeros(3 * self.fingers + 3 + 6)])

    def _forces(self, a: np.ndarray, tensions: np.ndarray) -> list[np.ndarray]:
        A = tensions[:, self.tendon] * a  # (k, entries)
        return [A[:, self.finger == i] @ self.U[self.finger == i] for i in range(self.fingers)]

    def wrenches(self, x: np.ndarray, tensions: np.ndarray, zero: bool = True) -> np.ndarray:
        """Model wrenches (k, 6) in the JR3 frame for tensions (k, n) above the tare's."""
        a, c, rpy, b = self.split(x)
        Q = Rotation.from_euler("xyz", rpy, degrees=True).as_matrix()
        Fs = self._forces(a, tensions)
        F = np.sum(Fs, axis=0)
        tau = np.sum([np.cross(self.points[i] + c[i], Fi) for i, Fi in enumerate(Fs)], axis=0)
        out = np.hstack([F @ Q, tau @ Q])
        return out + b if zero else out

    def jacobian(self, x: np.ndarray, tensions: np.ndarray) -> np.ndarray:
        """d wrenches / d x, (k, 6, unknowns), analytic (the rotation's by central
        differences of its matrix)."""
        a, c, rpy, _ = self.split(x)
        k = len(tensions)
        Q = Rotation.from_euler("xyz", rpy, degrees=True).as_matrix()
        Fs = self._forces(a, tensions)
        F = np.sum(Fs, axis=0)
        tau = np.sum([np.cross(self.points[i] + c[i], Fi) for i, Fi in enumerate(Fs)], axis=0)
        out = np.zeros((k, 6, self.unknowns))
        m = self.entries
        # efficiencies: t_j [Q^T u; Q^T (p + c) x u]
        P = np.asarray([self.points[i] + c[i] for i in self.finger])
        t = tensions[:, self.tendon]  # (k, m)
        out[:, :3, :m] = t[:, None, :] * (self.U @ Q).T[None]
        out[:, 3:, :m] = t[:, None, :] * (np.cross(P, self.U) @ Q).T[None]
        # contact offsets: d (c x F) / d c_l = e_l x F
        eye = np.eye(3)
        for i, Fi in enumerate(Fs):
            for lv in range(3):
                out[:, 3:, m + 3 * i + lv] = np.cross(eye[lv], Fi) @ Q
        # rotation
        h = 1e-4
        for lv in range(3):
            d = np.zeros(3)
            d[lv] = h
            dQ = (
                Rotation.from_euler("xyz", rpy + d, degrees=True).as_matrix()
                - Rotation.from_euler("xyz", rpy - d, degrees=True).as_matrix()
            ) / (2 * h)
            col = m + 3 * self.fingers + lv
            out[:, :3, col] = F @ dQ
            out[:, 3:, col] = tau @ dQ
        out[:, np.arange(6), self.unknowns - 6 + np.arange(6)] = 1.0
        return out


def _scaled(W: np.ndarray, L: float) -> np.ndarray:
    out = np.array(W, dtype=float, copy=True)
    out[:, 3:] /= L
    return out


#: A singular value of the column-normalised Jacobian below this fraction of the largest is a
#: linear dependence of its columns: the parameters of that direction are not identifiable.
CONFOUNDED_BELOW = 1e-6
#: A parameter of the singular direction weighing at least this much in it is named in it.
CONFOUNDED_WEIGHT = 0.1
#: Bootstrap draws per run (the holds drawn with replacement, each refitted by one
#: Gauss-Newton step from the estimate); 0: the Gauss-Newton intervals alone.
BOOTSTRAP_REFITS = 200
#: The seed of the bootstrap's draws (a run's intervals are the same on every call).
BOOTSTRAP_SEED = 0


class _Layout:
    """Where the unknowns of each run's :class:`RigModel` sit in the vector of one fit over
    several runs (:func:`calibrate_joint`; one run: the model's own order).

    The runs of one mounting (``group``: the same design in the same grasp on the same rig)
    share their efficiencies and contact offsets, every run shares the JR3's rotation (one
    JR3 bolted on one rig), and each run has its own JR3 zero (its own tare). In order: each
    group's efficiencies and contact offsets, the rotation, then each run's zero."""

    def __init__(self, models: list[RigModel], groups: list[int]) -> None:
        self.models, self.groups = models, list(groups)
        self.group_count = max(self.groups) + 1
        #: the first run of each group (whose model names its unknowns)
        self.first = [self.groups.index(g) for g in range(self.group_count)]
        self.block = []  # start of each group's efficiencies and offsets
        pos = 0
        for g in range(self.group_count):
            m = models[self.first[g]]
            self.block.append(pos)
            pos += m.entries + 3 * m.fingers
        self.rotation = pos
        pos += 3
        self.zero = [pos + 6 * r for r in range(len(models))]
        self.unknowns = pos + 6 * len(models)
        #: each run's unknowns (its model's order) as indices of the joint vector
        self.index = []
        for r, m in enumerate(models):
            b = self.block[self.groups[r]]
            self.index.append(
                np.concatenate(
                    [
                        np.arange(b, b + m.entries + 3 * m.fingers),
                        self.rotation + np.arange(3),
                        self.zero[r] + np.arange(6),
                    ]
                )
            )

    def start(self) -> np.ndarray:
        x = np.zeros(self.unknowns)
        for r, m in enumerate(self.models):
            x[self.index[r]] = m.start()
        return x

    def projection(self, g: int) -> np.ndarray:
        """Group ``g``'s tendon efficiencies as a linear map of the joint vector."""
        m = self.models[self.first[g]]
        T = np.zeros((m.n, self.unknowns))
        T[:, self.block[g] : self.block[g] + m.entries] = m.projection
        return T


class _Fit:
    """Weighted least squares of the runs of a :class:`_Layout` over their holds, with
    unknowns held at fixed values (those that are not identifiable). Each run's six wrench
    components have their own weight (1 / their residual scale in that run)."""

    def __init__(self, layout: _Layout, datas: list[RunData], free: np.ndarray) -> None:
        self.layout, self.datas, self.free = layout, datas, free
        self.tensions = [np.asarray(d.tensions_n, dtype=float) for d in datas]
        self.targets = [_scaled(d.wrenches, m.L) for d, m in zip(datas, layout.models)]
        self.scales = [np.array([1.0] * 3 + [1.0 / m.L] * 3) for m in layout.models]
        self.weights = [np.ones(6) for _ in datas]
        self.holds = [len(t) for t in self.tensions]

    def full(self, z: np.ndarray, x0: np.ndarray) -> np.ndarray:
        x = np.array(x0, dtype=float, copy=True)
        x[self.free] = z
        return x

    def run_residuals(self, x: np.ndarray) -> list[np.ndarray]:
        """Each run's weighted residuals (k, 6)."""
        out = []
        for r, m in enumerate(self.layout.models):
            w = m.wrenches(x[self.layout.index[r]], self.tensions[r]) * self.scales[r]
            out.append((w - self.targets[r]) * self.weights[r])
        return out

    def residual(self, x: np.ndarray) -> np.ndarray:
        return np.concatenate([r.ravel() for r in self.run_residuals(x)])

    def jac(self, x: np.ndarray) -> np.ndarray:
        L = self.layout
        out = np.zeros((6 * sum(self.holds), L.unknowns))
        row = 0
        for r, m in enumerate(L.models):
            Jr = m.jacobian(x[L.index[r]], self.tensions[r])
            Jr = (Jr * (self.scales[r] * self.weights[r])[None, :, None]).reshape(-1, m.unknowns)
            out[row : row + len(Jr), L.index[r]] = Jr
            row += len(Jr)
        return out[:, self.free]

    def solve(self, x0: np.ndarray, max_nfev: int | None = None):
        fit = least_squares(
            lambda z: self.residual(self.full(z, x0)),
            x0[self.free],
            jac=lambda z: self.jac(self.full(z, x0)),
            method="lm",
            x_scale="jac",
            max_nfev=max_nfev,
        )
        return self.full(fit.x, x0), fit


def _names(model: RigModel, data: RunData) -> list[str]:
    """A name for each unknown, for the reasons a quantity is not identifiable."""
    joints = ("abduction", "MCP", "PIP")
    out = [
        f"efficiency of {data.tendon_names[j]} at joint {joints[q] if q < 3 else q}"
        for j, q in zip(model.tendon, model.joint)
    ]
    out += [f"contact offset {ax} of finger {i + 1}" for i in range(model.fingers) for ax in "xyz"]
    out += [f"JR3 {ax}" for ax in ("roll", "pitch", "yaw")]
    out += [f"JR3 zero {ax}" for ax in ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")]
    return out


def _joint_names(layout: _Layout, datas: list[RunData]) -> list[str]:
    """:func:`_names` of the joint vector: a group's unknowns named with its test when
    there are several, each zero with its run when there are several runs."""
    out = [""] * layout.unknowns
    several = layout.group_count > 1
    for r, (m, d) in enumerate(zip(layout.models, datas)):
        names = _names(m, d)
        shared = m.entries + 3 * m.fingers
        for p, i in enumerate(layout.index[r]):
            if p < shared:
                name = f"{names[p]} ({d.design} in {d.grasp})" if several else names[p]
            elif p >= m.unknowns - 6 and len(datas) > 1:
                name = f"{names[p]} of {d.path.name}"
            else:
                name = names[p]
            out[i] = name
    return out


def calibrate_run(
    data: RunData, bootstrap: int = BOOTSTRAP_REFITS, seed: int = BOOTSTRAP_SEED
) -> RunCalibration:
    """Fit the model of one run by least squares over its holds; predictions beside it.

    ``bootstrap`` refits over holds drawn with replacement (seeded by ``seed``) widen each
    interval where the holds scatter more than the linearised one says. A fit that does not
    converge, or gives a value or a prediction that is not a finite number, is a
    :class:`CalibrationError` saying so, not numbers to print: the same for any error of
    the fit itself."""
    return _guarded([data], [0], bootstrap, seed)[0]


def _solve_normal(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The step of normal equations ``A step = b`` (``A`` symmetric, positive semidefinite),
    scaled to a unit diagonal (the unknowns' units differ by orders): by Cholesky, or where a
    draw of the bootstrap leaves a direction (nearly) without holds, the least-squares step
    with the singular values below :data:`NORMAL_RCOND` of the largest cut."""
    d = np.sqrt(np.clip(np.diag(A), 0.0, None))
    d[d == 0] = 1.0
    As, bs = A / d[:, None] / d[None, :], b / d
    try:
        factor = cho_factor(As)
        if np.min(np.abs(np.diag(factor[0]))) ** 2 > NORMAL_RCOND:
            step = cho_solve(factor, bs)
            if np.all(np.isfinite(step)):
                return step / d
    except LinAlgError:
        pass
    return np.linalg.lstsq(As, bs, rcond=NORMAL_RCOND)[0] / d


#: The condition a bootstrap draw's scaled normal equations are solved to (their singular
#: values below this fraction of the largest are directions the draw's holds do not tell).
NORMAL_RCOND = 1e-12


def mounting_groups(datas: list[RunData]) -> list[int]:
    """The mounting of each run for :func:`calibrate_joint`: runs of one design in one grasp
    share a mounting (numbered in the order given); a :class:`CalibrationError` saying why
    when the runs do not share a rig (:func:`recorded_rig`), when one records no rig, or
    when two hold the same measurements (a simulated rerun replays its noise: counted
    twice, they would narrow the intervals for nothing)."""
    if len(datas) < 2:
        raise CalibrationError("a joint fit is of several runs of one rig: give at least two")
    unknown = [f"{d.path} ({d.rig_unknown})" for d in datas if d.rig is None]
    if unknown:
        raise CalibrationError(
            "cannot tell that the runs share a mounting: "
            + "; ".join(unknown)
            + ". Calibrate them one by one (without --joint)"
        )
    rigs: dict[str, list[str]] = {}
    for d in datas:
        rigs.setdefault(json.dumps(d.rig, sort_keys=True), []).append(d.path.name)
    if len(rigs) > 1:
        raise CalibrationError(
            "the runs were recorded on different rigs, so they share no mounting (not the"
            " JR3's, not the fingers'): "
            + "; ".join(f"{', '.join(paths)}: rig {rig}" for rig, paths in rigs.items())
            + ". Give --joint the runs of one rig, or calibrate them one by one"
        )
    keys: list[tuple[str, str]] = []
    groups = []
    for d in datas:
        key = (d.design, d.grasp)
        if key not in keys:
            keys.append(key)
        groups.append(keys.index(key))
    for i in range(len(datas)):
        for j in range(i):
            a, b = datas[i], datas[j]
            if (
                groups[i] == groups[j]
                and a.tensions_n.shape == b.tensions_n.shape
                and np.array_equal(a.tensions_n, b.tensions_n)
                and np.array_equal(a.wrenches, b.wrenches)
            ):
                raise CalibrationError(
                    f"{b.path} and {a.path} hold the same measurements (the same run twice,"
                    " or a simulated rerun that replayed the same noise at the same holds):"
                    " fitted together they would count one run's noise twice"
                )
    return groups


def calibrate_joint(
    datas: list[RunData], bootstrap: int = BOOTSTRAP_REFITS, seed: int = BOOTSTRAP_SEED
) -> list[RunCalibration]:
    """Fit runs of one rig together: one least squares over all their holds.

    What the runs share is one unknown (:class:`_Layout`): the JR3's rotation for every run
    (one JR3 on one rig); each tendon's efficiency at each joint and each finger's contact
    offset for the runs of one mounting (:func:`mounting_groups`: the same design in the
    same grasp); each run keeps its own JR3 zero (its own tare). Each run's holds are drawn
    from its own in the bootstrap. One :class:`RunCalibration` per run, in order: a shared
    quantity has one value and one interval in each of them, the fit's (narrower than a run
    alone gives, by about the square root of the runs that share it). Runs that do not share
    a rig are a :class:`CalibrationError` saying so."""
    groups = mounting_groups(datas)
    return _guarded(list(datas), groups, bootstrap, seed)


def _guarded(datas, groups, bootstrap, seed) -> list[RunCalibration]:
    try:
        return _calibrate(datas, groups, bootstrap, seed)
    except CalibrationError:
        raise
    except Exception as err:  # the fit's libraries raise their own types
        what = datas[0].path if len(datas) == 1 else f"the joint fit of {len(datas)} runs"
        raise CalibrationError(
            f"{what}: the calibration failed ({type(err).__name__}: {err})"
        ) from err


def _calibrate(
    datas: list[RunData], groups: list[int], bootstrap: int, seed: int
) -> list[RunCalibration]:
    models = [RigModel(d) for d in datas]
    layout = _Layout(models, groups)
    holds = [len(d.tensions_n) for d in datas]
    k = sum(holds)
    what = datas[0].path if len(datas) == 1 else f"the joint fit of {len(datas)} runs"
    if k * 6 < MIN_HOLDS_PER_UNKNOWN * layout.unknowns:
        raise CalibrationError(
            f"{what}: {k} holds cannot fit {layout.unknowns} unknowns; calibrate from a"
            f" run of at least {int(np.ceil(MIN_HOLDS_PER_UNKNOWN * layout.unknowns / 6))}"
            " steps (a full plan is best)"
        )
    names = _joint_names(layout, datas)
    why: list[str | None] = [None] * layout.unknowns
    # a tendon no plan of its mounting loads above the pretension: nothing of it reaches
    # the JR3
    for g in range(layout.group_count):
        runs = [r for r in range(len(datas)) if groups[r] == g]
        loaded = np.any([np.abs(datas[r].plan_tensions_n).max(axis=0) > 0 for r in runs], axis=0)
        m = models[layout.first[g]]
        for e, j in enumerate(m.tendon):
            if not loaded[j]:
                why[layout.block[g] + e] = "the plan never loads the tendon above the pretension"
    fit = solver = J = None
    x = layout.start()
    for _ in range(layout.unknowns):  # each round fixes at least one more unknown
        free = np.array([w is None for w in why])
        solver = _Fit(layout, datas, free)
        x, fit = solver.solve(layout.start())
        # each wrench component of each run weighed by its own residual scale, then the
        # fit again
        dof_share = max(1, 6 * k - int(free.sum())) / (6 * k)
        for r, res in enumerate(solver.run_residuals(x)):
            rms = np.sqrt(np.mean(res**2, axis=0) / dof_share)
            solver.weights[r] = 1.0 / np.maximum(rms, 1e-12 * max(1e-300, rms.max()))
        x, fit = solver.solve(x)
        J = solver.jac(x)
        norms = np.linalg.norm(J, axis=0)
        dead = norms <= 1e-12 * max(1e-300, norms.max())
        _, sv, Vt = np.linalg.svd(J / np.where(dead, 1.0, norms), full_matrices=False)
        idx = np.flatnonzero(free)
        newly = [int(idx[i]) for i in np.flatnonzero(dead)]
        for s, v in zip(sv, Vt):
            if s < CONFOUNDED_BELOW * sv[0]:
                group = [int(idx[i]) for i in np.flatnonzero(np.abs(v) >= CONFOUNDED_WEIGHT)]
                for p in group:
                    others = [names[o] for o in group if o != p]
                    why[p] = (
                        f"confounded with {', '.join(others)}: the holds move the wrench"
                        " alike for them"
                        if others
                        else "the holds do not move the wrench along it"
                    )
        for p in newly:
            why[p] = "the holds do not move the wrench along it"
        if all(w is None for w in np.asarray(why)[free]):
            break
    if not fit.success or not np.all(np.isfinite(x)) or not np.all(np.isfinite(fit.fun)):
        raise CalibrationError(
            f"{what}: the fit of {layout.unknowns} unknowns over {k} holds did not"
            f" converge ({fit.message}): no calibration from this run"
        )
    free = solver.free  # the unknowns of the last fit (and of J)
    dof = max(1, fit.fun.size - int(free.sum()))
    s2 = float(fit.fun @ fit.fun) / dof
    cov_free = np.linalg.pinv(J.T @ J) * s2
    cov = np.zeros((layout.unknowns, layout.unknowns))
    cov[np.ix_(free, free)] = cov_free
    # each tendon's efficiency: a linear map of its joints'
    Ts = [layout.projection(g) for g in range(layout.group_count)]
    half = Z95 * np.sqrt(np.clip(np.diag(cov), 0.0, None))
    half_e = [Z95 * np.sqrt(np.clip(np.einsum("ij,jk,ik->i", T, cov, T), 0.0, None)) for T in Ts]
    notes = []
    if bootstrap > 0:
        # one Gauss-Newton step from the estimate per draw of the holds (the one-step
        # bootstrap: the model is near linear over an interval's width, and the step of
        # each draw is a sum of its holds' normal equations, computed once). Of several
        # runs, the k-th holds of all of them are drawn together: what their holds share
        # at the same place of their plans (on the simulated rig, a rerun of one test
        # replays its noise at the same times) stays together in a draw,
        # and the intervals keep what it does not average out.
        # each run's holds touch only its own unknowns: their normal equations are kept
        # on those columns alone (a joint fit of many runs has hundreds of unknowns)
        position = np.full(layout.unknowns, -1)
        position[free] = np.arange(int(free.sum()))
        blocks, row = [], 0
        for ri, n in enumerate(holds):
            cols = position[layout.index[ri]]
            cols = cols[cols >= 0]
            Jr = J[row : row + 6 * n][:, cols].reshape(n, 6, len(cols))
            rr = fit.fun[row : row + 6 * n].reshape(n, 6)
            row += 6 * n
            blocks.append(
                (cols, np.einsum("kip,kiq->kpq", Jr, Jr), np.einsum("kip,ki->kp", Jr, rr))
            )
        rng = np.random.default_rng(seed)
        slots = max(holds)
        draws = []
        for _ in range(bootstrap):
            drawn = np.bincount(rng.integers(0, slots, slots), minlength=slots)
            A = np.zeros((len(position[free]), len(position[free])))
            b = np.zeros(len(A))
            for (cols, H, g), n in zip(blocks, holds):
                A[np.ix_(cols, cols)] += np.tensordot(drawn[:n], H, 1)
                b[cols] += drawn[:n] @ g
            step = _solve_normal(A, -b)
            xb = np.array(x, copy=True)
            xb[free] += step
            draws.append(xb)
        X = np.asarray(draws)
        if np.all(np.isfinite(X)):
            # the draws resample the fit's residuals, which are smaller than the errors by
            # what the fit absorbed: their spread is scaled as s^2 is, by rows / (rows - p)
            spread = Z95 * np.sqrt(fit.fun.size / dof)
            half = np.maximum(half, spread * X.std(axis=0, ddof=1))
            half_e = [
                np.maximum(h, spread * (X @ T.T).std(axis=0, ddof=1)) for h, T in zip(half_e, Ts)
            ]
        else:
            notes.append(
                "the bootstrap's steps are not finite: the intervals are the linearised ones alone"
            )
    whys = np.asarray(why, dtype=object)
    # each group's tendon efficiencies and why any is not identifiable
    low, high = EFFICIENCY_RANGE
    group_e = []
    for gi in range(layout.group_count):
        m = models[layout.first[gi]]
        e = Ts[gi] @ x
        wa = whys[layout.block[gi] : layout.block[gi] + m.entries]
        we = np.full(m.n, None, dtype=object)
        for j in range(m.n):
            parts = [w for w in wa[m.tendon == j] if w is not None]
            if parts:
                we[j] = parts[0]
        he = half_e[gi]
        for j in range(m.n):
            if we[j] is None and not (e[j] - he[j] > low and e[j] + he[j] <= high):
                we[j] = (
                    f"the holds load it too little: its 95 % interval (±{he[j]:.3g}) reaches"
                    f" beyond the efficiencies a tendon can have ({low:g} to {high:g})"
                )
        group_e.append(Estimate(e, he, we))
        # an efficiency at one joint whose interval reaches beyond them is no number
        # either (a tendon's own may still be: its projection weighs that joint little)
        for p in range(layout.block[gi], layout.block[gi] + m.entries):
            if whys[p] is None and not (x[p] - half[p] > low and x[p] + half[p] <= high):
                whys[p] = (
                    f"the holds load it too little: its 95 % interval (±{half[p]:.3g})"
                    f" reaches beyond the efficiencies a joint can have ({low:g} to {high:g})"
                )
    out = []
    fitted_with = [str(d.path) for d in datas] if len(datas) > 1 else None
    for ri, (data, model) in enumerate(zip(datas, models)):
        idx = layout.index[ri]
        xr = x[idx]
        a, c, rpy, b = model.split(xr)
        ha, hc, hr, hb = model.split(half[idx])
        wa, wc, wr, wb = model.split(whys[idx])
        pred = data.analysis.prediction
        d = pred.dimension
        cal = experimental_quality(
            model.wrenches(xr, data.plan_tensions_n, zero=False),
            pred.basis,
            pred.torque_scale_m,
        )
        run = data.analysis
        if not (np.isfinite(cal.quality) and np.isfinite(cal.volume) and cal.volume >= 0):
            raise CalibrationError(
                f"{data.path}: the calibrated model predicts quality {cal.quality}, volume"
                f" {cal.volume}: not a prediction"
            )
        res = model.wrenches(xr, data.tensions_n) * np.array([1.0] * 3 + [1.0 / model.L] * 3)
        res = res - _scaled(data.wrenches, model.L)
        out.append(
            RunCalibration(
                data,
                group_e[groups[ri]],
                Estimate(c, hc, wc),
                Estimate(rpy, hr, wr),
                Estimate(b, hb, wb),
                float(np.sqrt(np.mean(res**2))),
                len(data.tensions_n),
                float(run.reference_quality),
                float(run.volume_root(False)),
                cal.quality,
                cal.volume ** (1.0 / d),
                float(run.measured_quality),
                float(run.volume_root(True)),
                Estimate(a, ha, wa),
                [(data.tendon_names[j], int(q)) for j, q in zip(model.tendon, model.joint)],
                bootstrap,
                list(notes),
                fitted_with,
                [str(datas[o].path) for o in range(len(datas)) if groups[o] == groups[ri]]
                if fitted_with
                else None,
            )
        )
    return out


def _weighted_mean(values: list[np.ndarray], halves: list[np.ndarray]) -> np.ndarray:
    """Inverse-variance weighted mean of estimates (an infinite half-width, or a value that
    is not identifiable, weighs nothing; with no finite one, the plain mean of the finite
    values, and NaN where there is none)."""
    V, H = np.asarray(values, dtype=float), np.asarray(halves, dtype=float)
    known = np.isfinite(V)
    w = np.where(known & np.isfinite(H) & (H > 0), 1.0 / np.maximum(H, 1e-300) ** 2, 0.0)
    total = w.sum(axis=0)
    V0 = np.where(known, V, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = (w * V0).sum(axis=0) / total
        plain = V0.sum(axis=0) / known.sum(axis=0)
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
            tuple(float(x) if np.isfinite(x) else 0.0 for x in row)  # unknown: as designed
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
        jr3_rotation_deg=tuple(float(x) if np.isfinite(x) else 0.0 for x in rotation),  # type: ignore[arg-type]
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


#: The quantities :func:`coverage` checks, as :class:`RunCalibration` holds them.
COVERED = ("efficiencies", "joint_efficiencies", "contact_offsets_m", "jr3_rotation_deg")


def simulated_truth(data: RunData, sim_config=None, study: Study | None = None) -> dict:
    """What the simulated rig applied in the run of ``data``, in the calibration's terms.

    Rebuilt from the simulator's own parts (``sim_config``, a
    :class:`~tendon_grasp_ros.hardware.sim.sim_config.SimConfig` or a path, default
    ``config/sim.yaml``; the study's fingers of the run's design and grasp), not from the
    run: each (tendon, joint) efficiency is the friction's efficiency there over the load
    cell's gain (the cell reads ``g t``: a tension step of ``t`` reads as ``g t``), each
    tendon's the projection of those (:class:`RigModel`), each contact offset the finger's
    seating error less the JR3's origin offset, and the rotation the JR3's. The JR3 zero
    has no truth here: it is this run's tare error, a draw of the sensor's noise."""
    from tendon_grasp_ros.hardware.sim.fingers import sim_fingers
    from tendon_grasp_ros.hardware.sim.physics import LoadCells
    from tendon_grasp_ros.hardware.sim.rig import CALIBRATION_SEED
    from tendon_grasp_ros.hardware.sim.sim_config import SimConfig, load_sim_config
    from tendon_grasp_ros.hardware.sim.statics import rig_statics

    sim = sim_config if isinstance(sim_config, SimConfig) else load_sim_config(sim_config)
    if study is None:
        from tendon_grasp_ros.design.study import load_study

        study = load_study()
    fingers = sim_fingers(study, data.grasp, study.designs[data.design])
    names = [n for f in fingers for n in f.tendon_names]
    if names != list(data.tendon_names):
        raise CalibrationError(
            f"{data.path}: the simulated rig's tendons {names} are not the run's"
        )
    statics = rig_statics(sim, fingers)
    seeds = np.random.SeedSequence(sim.seed).spawn(CALIBRATION_SEED + 1)
    cells = LoadCells(
        len(names),
        sim.load_cell,
        np.random.default_rng(seeds[0]),
        calibration_rng=np.random.default_rng(seeds[CALIBRATION_SEED]),
    )
    model = RigModel(data)
    starts = np.cumsum([0] + [len(f.tendon_names) for f in fingers])
    joint = np.array(
        [
            statics.efficiencies[i][q, j - starts[i]] / cells.gain[j]
            for i, j, q in zip(model.finger, model.tendon, model.joint)
        ]
    )
    r = np.asarray(sim.mounting.jr3_offset_m, dtype=float)
    return {
        "efficiencies": model.projection @ joint,
        "joint_efficiencies": joint,
        "contact_offsets_m": np.array([d - r for d in statics.contact_offsets_m]),
        "jr3_rotation_deg": np.asarray(sim.mounting.jr3_rotation_deg, dtype=float),
    }


def coverage(cal: RunCalibration, truth: dict) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """For each quantity of :data:`COVERED`: which values are identifiable, and which of
    those have a 95 % interval that holds ``truth`` (:func:`simulated_truth`), both as
    boolean arrays of the quantity's shape."""
    out = {}
    for name in COVERED:
        est: Estimate = getattr(cal, name)
        ok = est.identifiable
        with np.errstate(invalid="ignore"):
            covered = ok & (np.abs(est.value - truth[name]) <= est.ci95)
        out[name] = (ok, covered)
    return out
