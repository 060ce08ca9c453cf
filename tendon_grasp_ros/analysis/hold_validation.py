"""When a hold phase counts: the rules both the experiment (online) and the analysis apply.

A hold measures one vertex pair of the grasp wrench set only if, over its analysed window
(the hold after ``settle_s``, on the samples' own header stamps):

* every tendon's load-cell tension tracked its set-point: the RMS error is within
  ``tension_tolerance_n + tension_tolerance_fraction * set-point``;
* the load cells and the JR3 delivered at least ``min_sample_fraction`` of the samples
  their rates promise over the window;
* no JR3 sample of the whole hold was saturated (a saturated sample is not a measurement,
  and the mean of the others would hide the load that saturated it).

Default sample fraction, one half: the controller publishes a new tension only at the
ticks that found new telemetry, and its 100 Hz loop beats against the drivers' 100 Hz
frames, so over a 0.3 s window the tension stream of a healthy run on a busy 2-core machine
carries from about two thirds to more than all of the samples its rate before the hold
promises, without long gaps. Every other sample missing is still a beat; fewer than half
is a stream that lost samples. A stream silent for longer than the experiment's liveness
limit aborts the trial (``SupervisionRules``) whatever this fraction.

Default tolerance: the simulated rig tracks a hold with an RMS error of about 0.01 N
(``bench/bench_loop_timing.py``) over 0.01 N of load-cell noise, and the paper's 100 Hz loop
settles in well under its 2 s holds; 0.3 N (+3 % of the set-point) is ten times the noise
and still far below the 1 N pretension every vertex sits on, so a broken, slipping or frozen
channel, or a disturbed hold, is rejected while a normal one never is.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any, ClassVar

import numpy as np

#: Default part of each hold dropped before it is analysed: the tensions settle (s).
DEFAULT_SETTLE_S = 0.3
#: Samples of a stream, the last ones stamped before a hold begins, whose rate is what the
#: stream promises over that hold (:func:`reference_rate_hz`).
RATE_SAMPLES = 400


@dataclass(frozen=True)
class HoldRules:
    """The acceptance rules of a hold, and of a run by its share of valid holds.

    ``min_valid_fraction``: a run whose valid holds are fewer than this fraction of its
    planned steps is invalid. ``max_retries``: how often the experiment repeats a step whose
    hold was rejected before it excludes it.
    """

    settle_s: float = DEFAULT_SETTLE_S
    tension_tolerance_n: float = 0.3
    tension_tolerance_fraction: float = 0.03
    min_sample_fraction: float = 0.5
    min_valid_fraction: float = 0.9
    max_retries: int = 1

    #: (low, high) of each field, inclusive.
    RANGES: ClassVar[dict[str, tuple[float, float]]] = {
        "settle_s": (0.0, 60.0),
        "tension_tolerance_n": (0.0, 10.0),
        "tension_tolerance_fraction": (0.0, 1.0),
        "min_sample_fraction": (0.0, 1.0),
        "min_valid_fraction": (0.0, 1.0),
        "max_retries": (0, 10),
    }

    def __post_init__(self) -> None:
        check_ranges(self, "hold rule")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> HoldRules:
        """Rules from a mapping; unknown keys are an error naming the known ones."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown hold rule(s) {unknown}; known: {sorted(known)}")
        return cls(**data)


def check_ranges(rules: Any, what: str) -> None:
    """Every field of the dataclass ``rules`` a finite number within ``rules.RANGES``
    (inclusive); ValueError naming ``what``, the field, the value and the range."""
    for f in fields(rules):
        value = getattr(rules, f.name)
        low, high = rules.RANGES[f.name]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{what} {f.name}: expected a number, got {value!r}")
        if not (math.isfinite(value) and low <= value <= high):
            raise ValueError(
                f"{what} {f.name} = {value}: expected a finite value in [{low}, {high}]"
            )


def rate_hz(stamps_s: np.ndarray) -> float | None:
    """A stream's mean rate over its stamps (None with < 3 samples).

    The mean, not the median interval: a stream that skips samples regularly (telemetry
    and control at the same nominal rate beat against each other, so the controller
    publishes a new tension at about 80 % of its ticks) promises only what it delivers on
    average, and a hold is judged against that."""
    stamps_s = np.asarray(stamps_s, dtype=float)
    if stamps_s.size < 3:
        return None
    span = float(stamps_s.max() - stamps_s.min())
    return (stamps_s.size - 1) / span if span > 0 else None


def reference_rate_hz(
    stamps_s: np.ndarray, before_s: float, n: int = RATE_SAMPLES
) -> float | None:
    """The rate a hold beginning at ``before_s`` is counted against: the mean rate
    (:func:`rate_hz`) of the last ``n`` samples stamped before it.

    A definition on the stamps alone, so that the experiment (judging each hold as it ends)
    and the offline analysis (judging the bag) count every hold against the same rate: a
    rate over the run so far, or over the whole run, differs between the two whenever a
    stream thins during the run (a busy machine), and they would judge a hold differently.
    The samples before the hold, not those of it, so that a stream thinning during the hold
    does not lower what it is judged against."""
    s = np.asarray(stamps_s, dtype=float)
    if s.size > 1 and np.any(s[1:] < s[:-1]):
        s = np.sort(s, kind="stable")
    k = int(np.searchsorted(s, before_s, side="left"))
    return rate_hz(s[max(0, k - n) : k])


def check_hold(
    segments: list[tuple[float, float]],
    setpoints_n: np.ndarray,
    tension_stamps_s: np.ndarray,
    tensions_n: np.ndarray,
    wrench_stamps_s: np.ndarray,
    saturated_stamps_s: np.ndarray,
    rules: HoldRules,
    *,
    tension_rate_hz: float | None,
    wrench_rate_hz: float | None,
    names: list[str] | None = None,
) -> list[str]:
    """The reasons a hold does not count; empty when it does.

    ``segments``: the (start_s, end_s) stamp-time spans of the hold (one, or several when
    the trial was paused during it); the first ``rules.settle_s`` of the first is not
    analysed. ``tensions_n`` is k x n (one row per tension sample at ``tension_stamps_s``),
    ``setpoints_n`` the n set-points of the hold. The rates are the streams' rates before
    the hold (see :func:`reference_rate_hz`); None skips that count. A hold without a
    single sample of either stream in its analysed window never counts, whatever the
    rates: nothing of it was checked.
    """
    reasons: list[str] = []
    spans = analysed_spans(segments, rules.settle_s)
    window = sum(hi - lo for lo, hi in spans)
    if not window > 0:
        length = sum(e - s for s, e in segments)
        return [f"hold of {length:.3f} s is not longer than the settle time"]
    ts = np.asarray(tension_stamps_s, dtype=float)
    sel = _within_spans(ts, spans)
    sp = np.atleast_1d(np.asarray(setpoints_n, dtype=float))
    T = np.asarray(tensions_n, dtype=float).reshape(len(ts), sp.size)[sel]  # (0, n) for none
    wrench_count = int(np.count_nonzero(_within_spans(wrench_stamps_s, spans)))
    for what, count, rate in (
        ("tension", int(sel.sum()), tension_rate_hz),
        ("JR3", wrench_count, wrench_rate_hz),
    ):
        if rate and count < rules.min_sample_fraction * window * rate - 1:
            reasons.append(
                f"{count} {what} samples in {window:.2f} s, expected about"
                f" {window * rate:.0f} at {rate:.0f} Hz"
            )
        elif count == 0:  # no rate to count against, or a rule that asks for no sample
            reasons.append(f"no {what} sample in the {window:.2f} s analysed: nothing to check")
    if len(T):
        with np.errstate(invalid="ignore"):
            rms = np.sqrt(np.mean((T - sp) ** 2, axis=0))
        tol = rules.tension_tolerance_n + rules.tension_tolerance_fraction * np.abs(sp)
        bad = np.flatnonzero(~(rms <= tol))
        if bad.size:
            label = names or [f"tendon {k}" for k in range(len(sp))]
            worst = ", ".join(
                f"{label[k]} {rms[k]:.3f} N (tolerance {tol[k]:.3f})" for k in bad[:4]
            )
            more = f" and {bad.size - 4} more" if bad.size > 4 else ""
            reasons.append(f"tension off its set-point (RMS error): {worst}{more}")
    sat = int(np.count_nonzero(_within_spans(saturated_stamps_s, segments)))
    if sat:
        reasons.append(f"{sat} saturated JR3 sample(s) during the hold")
    return reasons


def analysed_spans(
    segments: list[tuple[float, float]], settle_s: float
) -> list[tuple[float, float]]:
    """The parts of a hold's segments that are analysed: the first ``settle_s`` dropped."""
    spans = []
    for k, (start, end) in enumerate(segments):
        lo = start + (settle_s if k == 0 else 0.0)
        if end > lo:
            spans.append((lo, end))
    return spans


def _within_spans(stamps_s, spans) -> np.ndarray:
    s = np.asarray(stamps_s, dtype=float)
    mask = np.zeros(s.shape, dtype=bool)
    for lo, hi in spans:
        mask |= (s >= lo) & (s < hi)
    return mask
