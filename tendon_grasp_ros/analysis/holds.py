"""Hold phases of a trial from its phase markers, and the JR3 wrench over each hold.

Times are seconds on the samples' stamp time base: a marker's ``t`` (the time its phase
began, as the experiment stamped it) and the header stamps of the samples. Bags written
before markers carried ``t`` fall back to log (receive) times for both.
"""

from __future__ import annotations

from collections import Counter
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
    #: markers that repeat another one exactly (the same message recorded twice)
    repeated_markers: int = 0
    #: markers without a stamp time among markers with one (no time base holds them all)
    unstamped_markers: int = 0
    #: where the markers do not follow a step's ramp-up, hold, ramp-down: a marker lost,
    #: or markers of another run (see :func:`hold_windows`)
    sequence_errors: list[str] = field(default_factory=list)

    def holds(self) -> dict[tuple[int, int], list[HoldWindow]]:
        """The segments of each hold by (step, attempt), in time order (a hold resumed
        after a pause has several)."""
        out: dict[tuple[int, int], list[HoldWindow]] = {}
        for w in self.windows:
            out.setdefault((w.step, w.attempt), []).append(w)
        return out


def hold_windows(markers: list[tuple[int, str]]) -> HoldReport:
    """Hold windows from ``(log_time_ns, marker_json)`` phase markers in time order
    (markers that all carry stamp times are taken in the order of those).

    A hold ends at the next marker (its ramp-down, or a pause). A hold with no marker
    after it (the run stopped during the hold) is incomplete and not used.

    The markers of a run follow each step's phases: a hold begins after the ramp-up of the
    same step and attempt (or after a pause, resumed), and ends at its ramp-down (or at a
    pause, or at an abort); nothing but idle follows the done marker. A hold whose
    neighbours are anything else was placed on the wrong span (a ramp-down marker lost
    stretches a hold over the ramp-down): each such hold, and each marker after the done
    one, is listed in ``sequence_errors``, as markers repeated exactly and markers without
    a stamp time among stamped ones are counted, for the analysis to judge.
    """
    report = HoldReport()
    parsed = []
    texts: Counter[str] = Counter()
    for t, text in markers:
        try:
            parsed.append((t, parse_phase_marker(text)))
        except ValueError:
            report.bad_markers += 1
            continue
        texts[text] += 1
    report.repeated_markers = sum(n - 1 for n in texts.values())
    stamped = sum(1 for _, m in parsed if "t" in m)
    report.stamp_time = bool(parsed) and stamped == len(parsed)
    if stamped and not report.stamp_time:
        report.unstamped_markers = len(parsed) - stamped
    if report.stamp_time:  # the time line of the stamps, whatever delayed their logging
        parsed.sort(key=lambda tm: float(tm[1]["t"]))

    def when(t_ns: int, m: dict) -> float:
        return float(m["t"]) if report.stamp_time else t_ns * 1e-9

    steps = set()
    begun: set[tuple[int, int]] = set()
    for k, (t, m) in enumerate(parsed):
        if report.done and m["phase"] not in ("done", "idle"):
            report.sequence_errors.append(
                f"a {m['phase']} marker of step {m['step']} after the done marker"
            )
        steps.add(m["step"])
        report.aborted |= m["phase"] == "aborted"
        report.done |= m["phase"] == "done"
        if m["phase"] != "hold":
            continue
        key = (int(m["step"]), int(m.get("attempt", 1)))
        prev = parsed[k - 1][1] if k > 0 else None
        nxt = parsed[k + 1] if k + 1 < len(parsed) else None
        _check_sequence(report, key, key in begun, prev, None if nxt is None else nxt[1])
        begun.add(key)
        if nxt is None:
            report.incomplete_steps.append(int(m["step"]))
            continue
        pair = tuple(m["pair"]) if m.get("pair") is not None else None
        report.windows.append(HoldWindow(key[0], key[1], pair, when(t, m), when(*nxt)))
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


def _check_sequence(
    report: HoldReport, key: tuple[int, int], resumed: bool, prev: dict | None, nxt: dict | None
) -> None:
    """A hold marker of ``key`` (step, attempt) between markers ``prev`` and ``nxt``: where
    it does not sit between its ramp-up (a pause, when ``resumed``) and its ramp-down (a
    pause, an abort), the sequence error goes to ``report``."""

    def same(m: dict | None, *phases: str) -> bool:
        return m is not None and m["phase"] in phases and (m["step"], m.get("attempt", 1)) == key

    def what(m: dict | None) -> str:
        return "nothing" if m is None else f"a {m['phase']} marker of step {m['step']}"

    label = f"the hold of step {key[0]} (attempt {key[1]})"
    if key[0] < 0:
        report.sequence_errors.append(f"a hold marker of step {key[0]}, which no plan has")
    before_ok = (
        (prev is not None and prev["phase"] == "paused") if resumed else same(prev, "ramp_up")
    )
    if not before_ok:
        expected = "a pause" if resumed else "its ramp-up"
        report.sequence_errors.append(f"{label} follows {what(prev)}, not {expected}")
    if nxt is None:
        return  # cut short: reported as incomplete
    aborting = nxt["step"] == -1 and nxt["phase"] in ("ramp_down", "aborted")
    if not (same(nxt, "ramp_down") or nxt["phase"] == "paused" or aborting):
        report.sequence_errors.append(f"{label} ends at {what(nxt)}, not at its ramp-down")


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
