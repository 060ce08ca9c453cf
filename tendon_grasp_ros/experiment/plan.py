"""Trial plans: drive the rig through the predicted grasp wrench set (seed paper Sec. 2.4.3).

Footnote 3 of the paper: the grasp wrench set is found by combining every vertex of finger 1's
feasible object force set with every vertex of finger 2's. Each pair (i, j) is one *step*: the
tendon tensions that produce vertex i on finger 1 and vertex j on finger 2
(``ObjectForceSet.tensions_n``), plus the 1 N pretension on every tendon. A step ramps up
linearly from the pretension to its tensions, holds them, and ramps back down; an optional
``idle`` rest at the pretension follows. The hold phases give the measured wrenches.

Set-points are per tendon name (``f1_t1 .. f1_tn, f2_t1 ..``), in N. Each step also carries
its predicted object wrench, the sum of the two fingers' wrench vertices, in the theory's
coordinates ``[f (N), (p x f) / L (N)]``.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from typing import NamedTuple

import numpy as np

from tendon_grasp_ros.theory import GraspEvaluation

PHASES = ("ramp_up", "hold", "ramp_down", "idle")
PLAN_FORMAT = "tendon_grasp_ros/trial_plan/1"
#: Tensions this far (N) above a ceiling are rounding and clipped; farther is an error.
CEILING_TOL_N = 1e-6
#: Time tolerance (s) at phase boundaries, far below one 100 Hz sample.
TIME_EPS_S = 1e-9


@dataclass(frozen=True)
class PlanStep:
    """One vertex pair: finger-1 vertex ``pair[0]``, finger-2 vertex ``pair[1]``."""

    pair: tuple[int, int]
    tensions_n: list[float]
    predicted_wrench: list[float]
    clipped: bool = False


class PlanSample(NamedTuple):
    """The plan at one instant: time from plan start, phase, step (-1 when done), set-points."""

    t_s: float
    phase: str
    step: int
    tensions_n: np.ndarray


@dataclass(frozen=True)
class TrialPlan:
    """A sequence of ramp-hold-ramp steps over named tendons, sampled at ``rate_hz``."""

    tendon_names: list[str]
    steps: list[PlanStep]
    pretension_n: float = 1.0
    ramp_up_s: float = 1.0
    hold_s: float = 2.0
    ramp_down_s: float = 1.0
    rest_s: float = 0.0
    rate_hz: float = 100.0
    ceilings_n: list[float] = field(default_factory=list)
    torque_scale_m: float = 1.0
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.tendon_names)
        if n == 0 or len(set(self.tendon_names)) != n:
            raise ValueError(f"tendon names must be non-empty and unique, got {self.tendon_names}")
        for key in ("ramp_up_s", "hold_s", "ramp_down_s"):
            if not getattr(self, key) > 0:
                raise ValueError(f"{key} must be > 0 s, got {getattr(self, key)}")
        if not self.rest_s >= 0 or not self.rate_hz > 0 or not self.pretension_n >= 0:
            raise ValueError("rest_s and pretension_n must be >= 0 and rate_hz > 0")
        if len(self.ceilings_n) != n:
            raise ValueError(f"{len(self.ceilings_n)} ceilings for {n} tendons; give one each")
        for k, s in enumerate(self.steps):
            t = np.asarray(s.tensions_n)
            if t.shape != (n,) or not np.all(np.isfinite(t)):
                raise ValueError(f"step {k}: need {n} finite tensions, got {s.tensions_n}")
            if np.any(t < self.pretension_n - CEILING_TOL_N) or np.any(
                t > np.asarray(self.ceilings_n) + CEILING_TOL_N
            ):
                raise ValueError(f"step {k}: tensions outside [pretension, ceiling] N")
            if len(s.predicted_wrench) != 6:
                raise ValueError(f"step {k}: predicted_wrench needs 6 components")

    # ------------------------------------------------------------------- timing

    @property
    def step_duration_s(self) -> float:
        return self.ramp_up_s + self.hold_s + self.ramp_down_s + self.rest_s

    @property
    def duration_s(self) -> float:
        return len(self.steps) * self.step_duration_s

    def hold_windows(self) -> list[tuple[int, float, float]]:
        """(step, start_s, end_s) of every hold phase, from plan start."""
        out = []
        for k in range(len(self.steps)):
            start = k * self.step_duration_s + self.ramp_up_s
            out.append((k, start, start + self.hold_s))
        return out

    def setpoints_at(self, t_s: float) -> PlanSample:
        """Phase, step and tension set-points (N, in ``tendon_names`` order) at ``t_s``."""
        if t_s < -TIME_EPS_S:
            raise ValueError(f"t_s = {t_s} s is before the plan starts (0 s)")
        base = np.full(len(self.tendon_names), float(self.pretension_n))
        k = int((t_s + TIME_EPS_S) // self.step_duration_s)
        if k >= len(self.steps):
            return PlanSample(float(t_s), "idle", -1, base)
        local = t_s - k * self.step_duration_s
        target = np.asarray(self.steps[k].tensions_n, dtype=float)
        if local < self.ramp_up_s - TIME_EPS_S:
            return PlanSample(t_s, "ramp_up", k, base + (target - base) * local / self.ramp_up_s)
        local -= self.ramp_up_s
        if local < self.hold_s - TIME_EPS_S:
            return PlanSample(t_s, "hold", k, target)
        local -= self.hold_s
        if local < self.ramp_down_s - TIME_EPS_S:
            frac = local / self.ramp_down_s
            return PlanSample(t_s, "ramp_down", k, target + (base - target) * frac)
        return PlanSample(t_s, "idle", k, base)

    def samples(self):
        """Every sample at ``rate_hz`` from 0 to the end (inclusive), as :class:`PlanSample`."""
        count = round(self.duration_s * self.rate_hz)
        for i in range(count + 1):
            yield self.setpoints_at(i / self.rate_hz)

    def setpoint_dict(self, sample: PlanSample) -> dict[str, float]:
        """Set-points of a sample by tendon name."""
        return dict(zip(self.tendon_names, map(float, sample.tensions_n)))

    # ------------------------------------------------------------------- JSON

    def to_json(self) -> str:
        """The plan as JSON (stored in the bag; :meth:`from_json` replays it)."""
        data = asdict(self)
        data["format"] = PLAN_FORMAT
        data["steps"] = [dict(asdict(s), pair=list(s.pair)) for s in self.steps]
        return json.dumps(data, indent=1)

    @classmethod
    def from_json(cls, text: str) -> TrialPlan:
        data = json.loads(text)
        if data.pop("format", None) != PLAN_FORMAT:
            raise ValueError(f"not a trial plan: expected format '{PLAN_FORMAT}'")
        steps = [dict(s, pair=tuple(s["pair"])) for s in data.pop("steps")]
        return cls(steps=[PlanStep(**s) for s in steps], **data)


def _selection(counts: tuple[int, int], pairs, max_steps, shuffle_seed) -> list[tuple[int, int]]:
    every = [(i, j) for i in range(counts[0]) for j in range(counts[1])]
    if pairs is not None:
        chosen = [tuple(int(x) for x in p) for p in pairs]
        bad = [p for p in chosen if not (0 <= p[0] < counts[0] and 0 <= p[1] < counts[1])]
        if bad:
            raise ValueError(f"pairs {bad} are out of range: the sets have {counts} vertices")
    else:
        chosen = every
    if shuffle_seed is not None:
        order = np.random.default_rng(shuffle_seed).permutation(len(chosen))
        chosen = [chosen[k] for k in order]
    if max_steps is not None:
        if max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {max_steps}")
        chosen = chosen[: int(max_steps)]
    return chosen


def build_plan(
    evaluation: GraspEvaluation,
    tendon_names: list[list[str]],
    pretension_n: float = 1.0,
    ramp_up_s: float = 1.0,
    hold_s: float = 2.0,
    ramp_down_s: float = 1.0,
    rest_s: float = 0.0,
    rate_hz: float = 100.0,
    pairs: list[tuple[int, int]] | None = None,
    max_steps: int | None = None,
    shuffle_seed: int | None = None,
    rig_ceilings_n: dict[str, float] | None = None,
    info: dict | None = None,
) -> TrialPlan:
    """The plan of a two-finger grasp: one step per vertex pair of the object force sets.

    Parameters
    ----------
    evaluation : the grasp's :class:`GraspEvaluation` (two fingers).
    tendon_names : per finger, the names of its tendons (``finger_tendon_names``).
    pairs : explicit (i, j) vertex pairs, in order; default all, finger 1 major.
    max_steps : keep only the first ``max_steps`` (after shuffling, if seeded).
    shuffle_seed : shuffle the order with this seed (with ``max_steps``: a random subset).
    rig_ceilings_n : optional lower ceilings of the rig by tendon name (N); tensions above
        ``min(F_max + pretension, rig ceiling)`` are clipped and the step marked ``clipped``.
    """
    sets = evaluation.object_force_sets
    if len(sets) != 2 or len(tendon_names) != 2:
        raise ValueError(f"a trial plan needs two fingers, got {len(sets)} force sets")
    names = [n for finger in tendon_names for n in finger]
    ceilings = []
    for ofs, finger in zip(sets, tendon_names):
        fmax = ofs.feasible.max_tensions_n
        if len(finger) != len(fmax):
            raise ValueError(f"{len(finger)} tendon names for a finger of {len(fmax)} tendons")
        ceilings.extend(np.asarray(fmax) + pretension_n)
    ceilings = np.asarray(ceilings, dtype=float)
    for k, name in enumerate(names):
        if rig_ceilings_n and name in rig_ceilings_n:
            ceilings[k] = min(ceilings[k], float(rig_ceilings_n[name]))
    if np.any(ceilings < pretension_n):
        raise ValueError(f"a tendon ceiling is below the {pretension_n} N pretension")
    wv = evaluation.finger_wrench_vertices
    steps = []
    for i, j in _selection((len(wv[0]), len(wv[1])), pairs, max_steps, shuffle_seed):
        t = np.concatenate([sets[0].tensions_n[i], sets[1].tensions_n[j]]) + pretension_n
        over = t - ceilings
        clipped = bool(np.any(over > CEILING_TOL_N))
        t = np.clip(t, pretension_n, ceilings)
        w = wv[0][i] + wv[1][j]
        steps.append(PlanStep((i, j), t.tolist(), w.tolist(), clipped))
    meta = dict(info or {})
    meta.update(
        selection={"pairs": pairs is not None, "max_steps": max_steps, "seed": shuffle_seed},
        vertex_counts=[len(wv[0]), len(wv[1])],
    )
    return TrialPlan(
        names, steps, float(pretension_n), float(ramp_up_s), float(hold_s), float(ramp_down_s),
        float(rest_s), float(rate_hz), ceilings.tolist(), float(evaluation.torque_scale_m), meta,
    )  # fmt: skip


def plan_from_study(study, grasp: str, design=None, **kwargs) -> TrialPlan:
    """:func:`build_plan` for one grasp of a study (default: its selected design)."""
    from tendon_grasp_ros.design.study import evaluate_design
    from tendon_grasp_ros.hardware.sim.fingers import finger_tendon_names

    design = design or study.selected
    evaluations = evaluate_design(study, design)
    if grasp not in evaluations:
        raise ValueError(f"grasp '{grasp}' is not in the study; choose one of {list(evaluations)}")
    names = [finger_tendon_names(k, design.tendon_count) for k in range(2)]
    info = dict(kwargs.pop("info", {}) or {}, grasp=grasp, design=design.name)
    return build_plan(evaluations[grasp], [list(n) for n in names], info=info, **kwargs)


def informative_pairs(evaluation: GraspEvaluation, count: int) -> list[tuple[int, int]]:
    """A small set of vertex pairs whose hull keeps most of the grasp's quality.

    For quick trials. Starts from the extreme pairs along every axis of the spanned
    subspace, then repeatedly adds the pair that reaches farthest beyond the nearest facet
    of the hull chosen so far (the facet that sets its quality), until ``count`` pairs.
    """
    d = evaluation.dimension
    if count < d + 1:
        raise ValueError(
            f"a quick trial needs at least {d + 1} steps to span the {d}-D grasp wrench set,"
            f" got {count}"
        )
    from scipy.spatial import ConvexHull, QhullError

    V1, V2 = evaluation.finger_wrench_vertices
    pairs = [(i, j) for i in range(len(V1)) for j in range(len(V2))]
    coords = np.array([V1[i] + V2[j] for i, j in pairs]) @ evaluation.basis
    chosen: list[int] = []
    for axis in range(d):
        for v in (int(np.argmax(coords[:, axis])), int(np.argmin(coords[:, axis]))):
            if v not in chosen:
                chosen.append(v)
    while len(chosen) < min(count, len(pairs)):
        try:
            hull = ConvexHull(coords[chosen])
            normals = hull.equations[:, :-1]
            order = np.argsort(-hull.equations[:, -1])  # nearest facet first
        except QhullError:  # still flat: push along a direction it does not span
            _, _, vt = np.linalg.svd(coords[chosen] - coords[chosen].mean(axis=0))
            normals, order = np.vstack([vt[-1], -vt[-1]]), np.array([0, 1])
        added = False
        for f in order:
            support = coords @ normals[f]
            for v in np.argsort(-support):
                if int(v) not in chosen:
                    chosen.append(int(v))
                    added = True
                    break
            if added:
                break
        if not added:
            break
    return [pairs[k] for k in chosen[:count]]
