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
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

PREDICTION_RECORD = "tendon_grasp_ros.prediction"
PLAN_RECORD = "tendon_grasp_ros.plan"
RESULT_RECORD = "tendon_grasp_ros.result"
RULES_RECORD = "tendon_grasp_ros.hold_rules"
#: The rig's pre-flight before the motors were enabled (JSON: passed, override, checks).
PREFLIGHT_RECORD = "tendon_grasp_ros.preflight"
PHASE_TOPIC = "/experiment/phase"
WRENCH_TOPIC = "/jr3/wrench"
SATURATED_TOPIC = "/jr3/wrench_saturated"
TENSION_TOPIC = "/tendons/tension"
#: The keys of a prediction record.
_PREDICTION_KEYS = ("grasp", "design", "quality", "volume", "dimension", "basis",
                    "torque_scale_m", "vertices")  # fmt: skip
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
        """The prediction of a bag's record; ``ValueError`` naming what is wrong with it.

        Every field is checked (finite numbers, a ``6 x dimension`` orthonormal basis, ``k x
        6`` vertices): a prediction the measurement is compared with and that does not hold
        together would make any comparison meaningless, and must not pass as one."""
        d = record_object(record, PREDICTION_RECORD)
        missing = [k for k in _PREDICTION_KEYS if k not in d]
        if missing:
            raise ValueError(f"the {PREDICTION_RECORD} record lacks {missing}")
        for key in ("grasp", "design"):
            if not isinstance(d[key], str) or not d[key]:
                raise ValueError(
                    f"the {PREDICTION_RECORD} record's {key} is not a name: {d[key]!r}"
                )
        quality = finite_number(d["quality"], f"{PREDICTION_RECORD} quality", low=0.0)
        volume = finite_number(d["volume"], f"{PREDICTION_RECORD} volume", low=0.0)
        dimension = d["dimension"]
        if (
            isinstance(dimension, bool)
            or not isinstance(dimension, int)
            or not 1 <= dimension <= 6
        ):
            raise ValueError(
                f"the {PREDICTION_RECORD} record's dimension is {dimension!r}, not 1 to 6"
            )
        scale = finite_number(d["torque_scale_m"], f"{PREDICTION_RECORD} torque_scale_m")
        if not scale > 0:
            raise ValueError(
                f"the {PREDICTION_RECORD} record's torque_scale_m is {scale}, not > 0"
            )
        basis = finite_array(d["basis"], f"{PREDICTION_RECORD} basis", (6, dimension))
        if not np.allclose(basis.T @ basis, np.eye(dimension), atol=1e-6):
            raise ValueError(f"the {PREDICTION_RECORD} record's basis is not orthonormal")
        vertices = finite_array(d["vertices"], f"{PREDICTION_RECORD} vertices", (None, 6))
        return cls(d["grasp"], d["design"], quality, volume, dimension, basis, scale, vertices)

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
    """Decode a phase marker; ``ValueError`` naming what is wrong with it.

    Every field the analysis places a hold by is checked for its type: a step and an
    attempt are integers, a pair two integers or null, a time a finite number, so that a
    damaged marker is reported as unreadable instead of failing (or misplacing a hold) later.
    """
    try:
        d = json.loads(text)
    except (json.JSONDecodeError, TypeError) as err:
        raise ValueError(f"phase marker is not JSON: {str(text)[:60]!r}") from err
    if not isinstance(d, dict) or d.get("phase") not in PHASES or "step" not in d:
        raise ValueError(f"phase marker lacks a known phase or a step: {text[:80]!r}")
    if not _is_int(d["step"]) or not _is_int(d.get("attempt", 1)) or d.get("attempt", 1) < 1:
        raise ValueError(f"phase marker's step or attempt is not an integer: {text[:80]!r}")
    pair = d.get("pair")
    if pair is not None and not (
        isinstance(pair, list) and len(pair) == 2 and all(_is_int(v) and v >= 0 for v in pair)
    ):
        raise ValueError(f"phase marker's pair is not two vertex indices: {text[:80]!r}")
    if "t" in d and not (_is_number(d["t"]) and math.isfinite(d["t"])):
        raise ValueError(f"phase marker's time is not a finite number: {text[:80]!r}")
    return d


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def record_object(record: Any, name: str) -> dict[str, Any]:
    """The JSON object under key ``json`` of a metadata record named ``name``; ``ValueError``
    saying that the record has no such key, is not JSON (``NaN`` and ``Infinity``, which
    Python's encoder writes for numbers that are not finite, are not JSON either), or is
    not an object."""
    if not isinstance(record, dict) or not isinstance(record.get("json"), str):
        raise ValueError(f"the {name} record has no 'json' text")

    def not_finite(literal: str) -> None:
        raise ValueError(f"the {name} record holds {literal}, not a finite number")

    try:
        data = json.loads(record["json"], parse_constant=not_finite)
    except json.JSONDecodeError as err:
        raise ValueError(f"the {name} record is not JSON ({err})") from None
    if not isinstance(data, dict):
        raise ValueError(f"the {name} record is not a JSON object: {record['json'][:60]!r}")
    return data


def finite_number(value: Any, what: str, low: float | None = None) -> float:
    """``value`` as a float if it is a finite number (not a bool), at least ``low`` if
    given; ``ValueError`` naming ``what`` otherwise."""
    if not _is_number(value) or not math.isfinite(value):
        raise ValueError(f"{what} is not a finite number: {value!r}")
    if low is not None and value < low:
        raise ValueError(f"{what} is {value}, below {low}")
    return float(value)


def finite_array(value: Any, what: str, shape: tuple[int | None, ...]) -> np.ndarray:
    """``value`` as a float array of ``shape`` (None: any length), every entry a finite
    number; ``ValueError`` naming ``what`` otherwise."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{what} is not an array of numbers") from None
    if a.ndim != len(shape) or any(n is not None and n != m for n, m in zip(shape, a.shape)):
        want = " x ".join("k" if n is None else str(n) for n in shape)
        raise ValueError(f"{what} has shape {a.shape}, expected {want}")
    if _holds_bool(value) or not np.all(np.isfinite(a)):
        raise ValueError(f"{what} holds values that are not finite numbers")
    return a


def _holds_bool(value: Any) -> bool:
    if isinstance(value, bool):
        return True
    if isinstance(value, (list, tuple)):
        return any(_holds_bool(v) for v in value)
    return False
