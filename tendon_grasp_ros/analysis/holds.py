"""Hold phases of a trial from its phase markers, and the JR3 wrench over each hold.

Times are seconds on the samples' stamp time base: a marker's ``t`` (the time its phase
began, as the experiment stamped it) and the header stamps of the samples. Bags written
before markers carried ``t`` fall back to log (receive) times for both.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tendon_grasp_ros.analysis.hold_validation import DEFAULT_SETTLE_S, analysed_spans
from tendon_grasp_ros.bag.run_info import parse_phase_marker

__all__ = ["DEFAULT_SETTLE_S", "HoldReport", "HoldStatistics", "HoldWindow", "hold_windows"]


@dataclass(frozen=True)
class HoldWindow:
    """One hold segment: its step, attempt, vertex pair, and time span (s)."""

    step: int
    attempt: int
    pair: tuple[int, int] | None
    start_s: float
    end_s: float


@dataclass
class HoldReport:
    """What the markers said: complete holds, and what was missing or cut short."""

    windows: list[HoldWindow] = field(default_factory=list)
    steps_started: int = 0
    incomplete_steps: list[int] = field(default_factory=list)
    bad_markers: int = 0
    aborted: bool = False
    done: bool = False
    stamp_time: bool = True
    notes: list[str] = field(default_factory=list)

    def holds(self) -> dict[tuple[int, int], list[HoldWindow]]:
        """The segments of each hold by (step, attempt), in time order (a hold resumed
        after a pause has several)."""
        out: dict[tuple[int, int], list[HoldWindow]] = {}
        for w in self.windows:
            out.setdefault((w.step, w.attempt), []).append(w)
        return out


def hold_windows(markers: list[tuple[int, str]]) -> HoldReport:
    """Hold windows from ``(log_time_ns, marker_json)`` phase markers in time order.

    A hold ends at the next marker (its ramp-down, or a pause). A hold with no marker
    after it (the run stopped during the hold) is incomplete and not used.
    """
    report = HoldReport()
    parsed = []
    for t, text in markers:
        try:
            parsed.append((t, parse_phase_marker(text)))
        except ValueError:
            report.bad_markers += 1
    report.stamp_time = bool(parsed) and all("t" in m for _, m in parsed)

    def when(t_ns: int, m: dict) -> float:
        return float(m["t"]) if report.stamp_time else t_ns * 1e-9

    steps = set()
    for k, (t, m) in enumerate(parsed):
        steps.add(m["step"])
        report.aborted |= m["phase"] == "aborted"
        report.done |= m["phase"] == "done"
        if m["phase"] != "hold":
            continue
        nxt = parsed[k + 1] if k + 1 < len(parsed) else None
        if nxt is None:
            report.incomplete_steps.append(int(m["step"]))
            continue
        pair = tuple(m["pair"]) if m.get("pair") is not None else None
        report.windows.append(
            HoldWindow(int(m["step"]), int(m.get("attempt", 1)), pair, when(t, m), when(*nxt))
        )
    report.steps_started = len(steps - {-1})
    if not parsed:
        report.notes.append("no phase markers: hold phases cannot be found")
    if report.bad_markers:
        report.notes.append(f"{report.bad_markers} unreadable phase markers skipped")
    if report.incomplete_steps:
        report.notes.append(
            f"{len(report.incomplete_steps)} step(s) cut short during the hold "
            f"(steps {report.incomplete_steps}): not used"
        )
    if report.aborted:
        report.notes.append("the run was aborted")
    return report


@dataclass(frozen=True)
class HoldStatistics:
    """Mean and standard deviation of the wrench over each used hold (N, N·m)."""

    windows: list[HoldWindow]
    mean: np.ndarray
    std: np.ndarray
    samples: np.ndarray
    empty_steps: list[int]


def hold_statistics(
    times_s: np.ndarray,
    wrenches: np.ndarray,
    holds: list[list[HoldWindow]],
    settle_s: float = DEFAULT_SETTLE_S,
) -> HoldStatistics:
    """Average ``wrenches`` (k x 6 at time-ordered ``times_s``) over each hold.

    ``holds``: the segments of each hold (see :meth:`HoldReport.holds`). The first
    ``settle_s`` of a hold is dropped; a hold with no sample left is reported in
    ``empty_steps`` and left out.
    """
    if settle_s < 0:
        raise ValueError(f"settle_s must be >= 0 s, got {settle_s}")
    times_s = np.asarray(times_s, dtype=float)
    W = np.asarray(wrenches, dtype=float).reshape(-1, 6)
    kept, means, stds, counts, empty = [], [], [], [], []
    for group in holds:
        spans = analysed_spans([(w.start_s, w.end_s) for w in group], settle_s)
        blocks = []
        for lo_s, hi_s in spans:
            lo = np.searchsorted(times_s, lo_s, side="left")
            hi = np.searchsorted(times_s, hi_s, side="left")
            if hi > lo:
                blocks.append(W[lo:hi])
        if not blocks:
            empty.append(group[0].step)
            continue
        block = np.vstack(blocks)
        kept.append(group[0])
        means.append(block.mean(axis=0))
        stds.append(block.std(axis=0))
        counts.append(len(block))
    shape = (len(kept), 6)
    return HoldStatistics(
        kept,
        np.array(means).reshape(shape),
        np.array(stds).reshape(shape),
        np.array(counts, dtype=int),
        empty,
    )
