"""What a trial bag holds besides its topics, shared by the writer and the readers.

A trial bag carries, as MCAP metadata records:

* ``tendon_grasp_ros.prediction`` — key ``json``: the predicted grasp wrench set of the
  trial (grasp, design, quality, volume, dimension, the orthonormal ``basis`` (6 x d) of its
  subspace and the torque-scaling length), written when the trial starts;
* ``tendon_grasp_ros.plan`` — key ``json``: the trial plan, steps in the order run;
* ``tendon_grasp_ros.result`` — key ``json``: the measured quality at the end (absent if
  the run was interrupted);
* ``tendon_grasp_ros.hold_rules`` — key ``json``: the rules a hold had to meet to count
  (:class:`~tendon_grasp_ros.analysis.hold_validation.HoldRules`), so an offline analysis
  judges the holds as the trial did.

Phase markers are ``std_msgs/String`` messages on ``/experiment/phase`` whose ``data`` is
a JSON object ``{"step": k, "phase": "ramp_up" | "hold" | "ramp_down" | "idle" |
"paused" | "done" | "aborted", "pair": [i, j], "attempt": a, "t": s}``, published when a
phase begins: ``attempt`` counts the runs of the step (a step whose hold was rejected is run
again), ``t`` is the time the phase began on the stamps' time base (s), so hold windows are
placed on the samples' own stamps rather than on receive times.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

PREDICTION_RECORD = "tendon_grasp_ros.prediction"
PLAN_RECORD = "tendon_grasp_ros.plan"
RESULT_RECORD = "tendon_grasp_ros.result"
RULES_RECORD = "tendon_grasp_ros.hold_rules"
PHASE_TOPIC = "/experiment/phase"
WRENCH_TOPIC = "/jr3/wrench"
SATURATED_TOPIC = "/jr3/wrench_saturated"
TENSION_TOPIC = "/tendons/tension"
PHASES = ("ramp_up", "hold", "ramp_down", "idle", "paused", "done", "aborted")


@dataclass(frozen=True)
class Prediction:
    """The predicted grasp wrench set summary stored in a bag."""

    grasp: str
    design: str
    quality: float
    volume: float
    dimension: int
    basis: np.ndarray
    torque_scale_m: float
    vertices: np.ndarray

    def to_record(self) -> dict[str, str]:
        return {
            "json": json.dumps(
                {
                    "grasp": self.grasp,
                    "design": self.design,
                    "quality": self.quality,
                    "volume": self.volume,
                    "dimension": self.dimension,
                    "basis": np.asarray(self.basis).tolist(),
                    "torque_scale_m": self.torque_scale_m,
                    "vertices": np.asarray(self.vertices).tolist(),
                }
            )
        }

    @classmethod
    def from_record(cls, record: dict[str, str]) -> Prediction:
        d = json.loads(record["json"])
        return cls(
            d["grasp"],
            d["design"],
            float(d["quality"]),
            float(d["volume"]),
            int(d["dimension"]),
            np.asarray(d["basis"], dtype=float),
            float(d["torque_scale_m"]),
            np.asarray(d["vertices"], dtype=float),
        )

    @classmethod
    def from_evaluation(cls, grasp: str, design: str, evaluation: Any) -> Prediction:
        return cls(
            grasp,
            design,
            float(evaluation.quality),
            float(evaluation.volume),
            int(evaluation.dimension),
            np.asarray(evaluation.basis),
            float(evaluation.torque_scale_m),
            np.asarray(evaluation.vertices),
        )


def phase_marker(
    step: int,
    phase: str,
    pair: tuple[int, int] | None = None,
    *,
    attempt: int = 1,
    t_s: float | None = None,
) -> str:
    """The ``data`` of a phase marker message."""
    if phase not in PHASES:
        raise ValueError(f"unknown phase '{phase}'; expected one of {PHASES}")
    marker = {
        "step": int(step),
        "phase": phase,
        "pair": None if pair is None else [int(pair[0]), int(pair[1])],
        "attempt": int(attempt),
    }
    if t_s is not None:
        marker["t"] = round(float(t_s), 6)
    return json.dumps(marker)


def parse_phase_marker(text: str) -> dict[str, Any]:
    """Decode a phase marker; ``ValueError`` naming what is wrong with it."""
    try:
        d = json.loads(text)
    except json.JSONDecodeError as err:
        raise ValueError(f"phase marker is not JSON: {text[:60]!r}") from err
    if not isinstance(d, dict) or d.get("phase") not in PHASES or "step" not in d:
        raise ValueError(f"phase marker lacks a known phase or a step: {text[:80]!r}")
    return d
