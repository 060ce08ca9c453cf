"""A trial plan walked in time, independent of ROS: start, pause, abort, phase markers.

The experiment node calls :meth:`PlanWalker.tick` at the control rate with the current
time (its ROS clock: simulated when the rig runs faster than real time) and publishes what
comes back: the tension set-points, a phase marker whenever a phase begins, and progress.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tendon_grasp_ros.bag.run_info import phase_marker
from tendon_grasp_ros.experiment.plan import TIME_EPS_S, TrialPlan

STATES = ("ready", "running", "paused", "aborting", "done", "aborted")


@dataclass(frozen=True)
class Tick:
    """What to publish at one control instant."""

    setpoints_n: np.ndarray
    phase: str
    step: int
    marker: str | None
    progress: float
    state: str


class PlanWalker:
    """Walks a :class:`TrialPlan` in time; thread-compatible (call from one thread).

    Paused time does not count: the plan resumes where it stopped. An abort ramps every
    tendon from its current set-point back to the pretension over the plan's ramp-down
    time, then ends in ``aborted``. :meth:`retry` runs a step once more right after the
    one now running (a rejected hold); the plan's time line grows by one step.
    """

    def __init__(self, plan: TrialPlan) -> None:
        self.plan = plan
        self.state = "ready"
        #: The steps in the order they run (a retried step appears again), and the attempt
        #: number of each slot.
        self.order: list[int] = list(range(len(plan.steps)))
        self.attempts: list[int] = [1] * len(plan.steps)
        self.slot = -1
        self._origin_s = 0.0  # plan time = now - origin (while running)
        self._paused_at_s = 0.0
        self._abort_from: tuple[float, np.ndarray] | None = None
        self._last_key: tuple[int, str] | None = None
        self._last = np.full(len(plan.tendon_names), float(plan.pretension_n))
        self._now_s = 0.0

    @property
    def pretension(self) -> np.ndarray:
        return np.full(len(self.plan.tendon_names), float(self.plan.pretension_n))

    def start(self, now_s: float) -> None:
        if self.state != "ready":
            raise RuntimeError(f"cannot start a trial that is {self.state}")
        self._origin_s = now_s
        self.state = "running"

    def pause(self, now_s: float) -> None:
        if self.state != "running":
            raise RuntimeError(f"cannot pause a trial that is {self.state}")
        self._paused_at_s = now_s
        self.state = "paused"

    def resume(self, now_s: float) -> None:
        if self.state != "paused":
            raise RuntimeError(f"cannot resume a trial that is {self.state}")
        self._origin_s += now_s - self._paused_at_s
        self._last_key = None  # re-mark the phase we resume in
        self.state = "running"

    def abort(self, now_s: float) -> None:
        if self.state in ("done", "aborted", "aborting"):
            return
        self._abort_from = (now_s, self._last.copy())
        self.state = "aborting"

    @property
    def duration_s(self) -> float:
        """Length of the time line (s), retries included."""
        return len(self.order) * self.plan.step_duration_s

    def retry(self, step: int) -> int:
        """Run ``step`` again right after the slot now running; returns its attempt number.

        Raises
        ------
        RuntimeError
            If the trial is not running or paused.
        """
        if self.state not in ("running", "paused"):
            raise RuntimeError(f"cannot retry a step of a trial that is {self.state}")
        attempt = 1 + sum(1 for k, s in enumerate(self.order) if s == step)
        at = max(self.slot + 1, 0)
        self.order.insert(at, step)
        self.attempts.insert(at, attempt)
        return attempt

    def plan_time_s(self, now_s: float) -> float:
        if self.state == "paused":
            return self._paused_at_s - self._origin_s
        return max(0.0, now_s - self._origin_s)

    def tick(self, now_s: float) -> Tick:
        """Set-points, phase and marker at ``now_s`` (s)."""
        plan = self.plan
        self._now_s = now_s
        total = max(self.duration_s, 1e-9)
        if self.state == "ready":
            return self._emit(self.pretension, "idle", -1, 0.0, None)
        if self.state == "paused":
            key = (-2, -2, "paused")
            marker = None
            if self._last_key != key:
                self._last_key = key
                marker = phase_marker(-1, "paused", t_s=now_s)
            return Tick(
                self._last.copy(),
                "paused",
                -1,
                marker,
                self.plan_time_s(now_s) / total,
                self.state,
            )
        if self.state == "aborting":
            t0, start = self._abort_from
            frac = min(1.0, (now_s - t0) / plan.ramp_down_s)
            sp = start + (self.pretension - start) * frac
            if frac >= 1.0:
                self.state = "aborted"
                return self._emit(sp, "aborted", -1, self.plan_time_s(t0) / total, None)
            return self._emit(sp, "ramp_down", -1, self.plan_time_s(t0) / total, None)
        if self.state in ("done", "aborted"):
            return self._emit(
                self.pretension,
                self.state,
                -1,
                1.0 if self.state == "done" else self.plan_time_s(now_s) / total,
                None,
            )
        t = self.plan_time_s(now_s)
        span = plan.step_duration_s
        slot = int((t + TIME_EPS_S) // span)
        if slot >= len(self.order):
            self.state = "done"
            self.slot = len(self.order)
            return self._emit(self.pretension, "done", -1, 1.0, None)
        self.slot = slot
        step = self.order[slot]
        sample = plan.setpoints_at(step * span + min(t - slot * span, span - TIME_EPS_S))
        pair = plan.steps[step].pair
        return self._emit(sample.tensions_n, sample.phase, step, t / total, pair)

    @property
    def attempt(self) -> int:
        """Attempt number of the step in the slot now running (1 outside the steps)."""
        return self.attempts[self.slot] if 0 <= self.slot < len(self.order) else 1

    def _emit(self, sp, phase, step, progress, pair) -> Tick:
        """A tick; a phase marker when (slot, phase) changed (not for the idle before start)."""
        self._last = np.asarray(sp, dtype=float)
        key = (self.slot if step >= 0 else -1, step, phase)
        marker = None
        if key != self._last_key and not (phase == "idle" and step < 0):
            attempt = self.attempt if step >= 0 else 1
            marker = phase_marker(step, phase, pair, attempt=attempt, t_s=self._now_s)
        self._last_key = key
        return Tick(self._last.copy(), phase, step, marker, float(progress), self.state)
