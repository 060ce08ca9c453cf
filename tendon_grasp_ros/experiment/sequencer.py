"""The one sequencer of a grasp trial: a state machine with no ROS in it.

Both trial engines drive it: the experiment node (over DDS) and the lockstep engine (one
process). Its inputs are the time and what the rig reports; its outputs are the set-points,
phase markers and progress of each control tick, and the requests the engine must carry out
(enable the controller, tare the JR3). The stages::

    idle -> waiting (for one rig on the graph, its tension and JR3 streams flowing)
         -> enabling -> settling (at the pretension)
         -> taring -> running (the plan, holds checked as they end) -> tail -> done

and from any stage after ``idle``: a problem -> abort (the set-points back to the pretension,
and the controller disabled if this trial enabled it, so every motor is at zero at once) ->
tail -> ``aborted``, the reasons kept. A problem is anything that makes the measurement untrue:

* a latched controller fault, or the controller disabled after it was enabled;
* no ``/tendons/tension`` or ``/jr3/wrench`` sample for ``liveness_periods`` control periods;
* the JR3 saturated (a reading beyond its full scale: the sensor overloaded, the wrench
  unknown), by default at the first such sample; with ``saturation_abort_s`` > 0 only when
  it lasts that long (shorter saturation spoils a hold, which is then rejected and retried);
* the controller running below ``min_controller_rate_fraction`` of its rate;
* the rig's graph not what it must be (two rigs, a missing node, a foreign rig id);
* a simulated rig at real time whose clock stayed more than its ``clock_lag_limit_s``
  behind the wall clock for over :data:`LAG_GRACE_S`, or gave time up (the machine did not
  keep up: the run is not the real-time run it claims to be);
* a refused enable or a failed tare.

A hold is checked against :class:`~tendon_grasp_ros.analysis.hold_validation.HoldRules`
once its data is in; a rejected hold is run again up to ``max_retries`` times, then excluded.
"""

from __future__ import annotations

import json
import logging
import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from tendon_grasp_ros.analysis.hold_validation import (
    RATE_SAMPLES,
    HoldRules,
    check_hold,
    check_ranges,
    reference_rate_hz,
)
from tendon_grasp_ros.bag.run_info import phase_marker
from tendon_grasp_ros.control.setpoint_session import session_of
from tendon_grasp_ros.experiment.plan_walker import PlanWalker, Tick

STAGES = (
    "idle",
    "waiting",
    "enabling",
    "settling",
    "taring",
    "running",
    "tail",
    "done",
    "aborted",
)
#: Stages in which the rig is supervised.
SUPERVISED = ("enabling", "settling", "taring", "running")
#: After the enable answer, how long (s) a controller state not showing the trial's
#: set-point session may still be one published before the enable (then it aborts).
SESSION_STATE_GRACE_S = 1.0
#: How much later (s) than the trial's tare answer the JR3's own stamp of a tare may be and
#: still be that tare (this node's clock lags the rig's by at most the clock-lag limit).
TARE_CLOCK_SLACK_S = 0.5
#: Enable and tare requests unanswered for this long (s) abort the trial.
REQUEST_TIMEOUT_S = 10.0
#: The rig's pre-flight (its window and e-stop round trip) unanswered for this long (s of the
#: rig's time) aborts the trial.
PREFLIGHT_TIMEOUT_S = 60.0
#: After a pre-flight, how long (s) the controller's state may still show the fault its
#: e-stop latched (and cleared) before the start is refused for it.
PREFLIGHT_CLEAR_S = 2.0
#: Graph problems that refuse a start at once (others may resolve as nodes come up).
FATAL_GRAPH_PROBLEMS = ("more than one", "rig id")
#: The tail of a trial aborted for its graph (s): time for discovery to identify the other
#: rig's nodes and for its state (its rig id) to arrive, so the reasons name it.
GRAPH_TAIL_S = 3.0
#: First reasons of an abort that a second rig causes, which get that tail.
GRAPH_ABORTS = ("rig graph:", "start refused", "the clock went back", "the clock jumped ahead")
#: A tick this long (s) after the one before is late: its process was held up.
LATE_TICK_S = 0.05
#: Given the wall clock, the rig's time may run ahead of it between two ticks by at most
#: this factor (a simulated rig catches up on a hiccup at twice its real-time factor)...
CLOCK_AHEAD_RATE = 2.0
#: ... plus this much (s of wall time at the rig's factor): /clock delivered late to one
#: tick and on time to the next. More is a clock that jumped: a second rig's /clock ahead of
#: the trial's (one started later at a factor below 1), or a system clock set forward.
CLOCK_JUMP_SLACK_S = 1.0
#: After a clock fault (it went back or jumped), the trial ends at the latest this long
#: (wall s) after it, whatever its tail on the rig's time: twice GRAPH_TAIL_S, so that
#: discovery can name the second rig at half real time too.
CLOCK_FAULT_TAIL_WALL_S = 2 * GRAPH_TAIL_S
#: A simulated rig's clock behind its limit for longer than this (s) spoils the trial.
LAG_GRACE_S = 1.0
#: Stamps kept beyond the RATE_SAMPLES of a hold's reference rate.
RATE_MARGIN = 100


@dataclass(frozen=True)
class SupervisionRules:
    """What the sequencer requires of the rig while a trial runs (times in s).

    ``liveness_periods`` (20: 0.2 s at 100 Hz): four times the controller's own 50 ms
    stale-telemetry trip, so a rig that the controller still finds healthy is never called
    dead, while a stopped stream ends the trial within a fraction of a hold.
    ``min_controller_rate_fraction`` (0.5): the 100 Hz loop of the simulated rig runs at
    about 80 Hz at twice real time on two cores (missed periods are skipped, not caught up)
    and still tracks every hold; below half its rate the loop is starved. The holds'
    tracking check is what judges the tracking itself.
    """

    control_rate_hz: float = 100.0
    liveness_periods: float = 20.0
    min_controller_rate_fraction: float = 0.5
    rate_window_s: float = 1.0
    saturation_abort_s: float = 0.0
    settle_s: float = 1.0
    tail_s: float = 0.3
    rig_wait_s: float = 60.0
    graph_stable_s: float = 4.0

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {
        "control_rate_hz": (1.0, 1000.0),
        "liveness_periods": (2.0, 1000.0),
        "min_controller_rate_fraction": (0.0, 1.0),
        "rate_window_s": (0.1, 60.0),
        "saturation_abort_s": (0.0, 60.0),
        "settle_s": (0.0, 60.0),
        "tail_s": (0.0, 10.0),
        "rig_wait_s": (0.0, 3600.0),
        "graph_stable_s": (0.0, 60.0),
    }

    def __post_init__(self) -> None:
        check_ranges(self, "supervision rule")

    @property
    def liveness_s(self) -> float:
        return self.liveness_periods / self.control_rate_hz


@dataclass(frozen=True)
class SequencerTick:
    """One control tick: what to publish and what to ask of the rig.

    ``markers``: the phase markers to publish in order (an ``aborted`` marker with the
    reasons when the trial is aborted at this tick, then the plan's marker, if any);
    ``aborted``: the reasons of an abort decided at this tick (empty otherwise).
    """

    tick: Tick
    requests: tuple[str, ...] = ()
    finished: bool = False
    markers: tuple[str, ...] = ()
    aborted: tuple[str, ...] = ()


@dataclass
class _Hold:
    slot: int
    step: int
    attempt: int
    pair: Any
    setpoints_n: np.ndarray
    segments: list[list[float]] = field(default_factory=list)
    ended_s: float | None = None
    #: the streams' reference rates ("tension", "wrench"), taken once a sample stamped at or
    #: after the hold's start has come (the samples before it have come by then)
    rates: dict[str, float | None] = field(default_factory=dict)


class TrialSequencer:
    """Sequences one trial of ``walker``'s plan; call from one thread.

    Parameters
    ----------
    walker : PlanWalker
        The plan's walker (set-points and phase markers in time).
    hold_rules : HoldRules
        When a hold counts, and how often a rejected one is retried.
    rules : SupervisionRules
        What the rig must do while the trial runs.
    require_rig : bool
        Wait for :meth:`on_graph` to report a proper rig before enabling (the nodes engine);
        the lockstep engine builds its own rig and passes False.
    logger : logging.Logger, optional
    """

    def __init__(
        self,
        walker: PlanWalker,
        hold_rules: HoldRules,
        rules: SupervisionRules,
        *,
        require_rig: bool = True,
        preflight: bool = False,
        preflight_override: bool = False,
        logger: logging.Logger | None = None,
    ) -> None:
        self.walker = walker
        #: whether the rig's pre-flight must pass before the motors are enabled (the nodes
        #: engine; :meth:`on_preflight_result`), and whether the operator overrode a failed
        #: one (then the trial runs, and its result is invalid, saying why)
        self.require_preflight = preflight
        self.preflight_override = preflight_override
        self.preflight: dict[str, Any] | None = None
        self.plan = walker.plan
        self.hold_rules = hold_rules
        self.rules = rules
        self.require_rig = require_rig
        self.log = logger or logging.getLogger(__name__)
        self.stage = "idle"
        self.reasons: list[str] = []
        self.rejected_holds: list[dict[str, Any]] = []
        self.accepted_holds: dict[int, int] = {}  # step -> attempt
        self._accepted_new: list[tuple[int, int]] = []  # (step, attempt), drained by take
        self.excluded_steps: list[int] = []
        self.rig_id: str | None = None
        self._stage_at = 0.0
        self._pending: set[str] = set()
        self._requests: list[str] = []  # drained by the next tick
        self._enable_requested = False
        self._disable_requested = False
        self._finish_now = False
        self._terminal_at: float | None = None
        self._abort_marks: list[tuple[float, str]] = []
        self._abort_marked = False
        # what the rig reported, on the engine's clock
        self._graph: list[str] | None = None if require_rig else []
        self._graph_ok_since: float | None = None if require_rig else -math.inf
        self._fatal_since: float | None = None
        self._controller: dict[str, Any] | None = None
        self._seen_enabled = False
        self._enable_confirmed = False
        self._enable_confirmed_at = math.inf
        #: the set-point session the controller's enable answer opened: every set-point of
        #: the trial carries it (as header.frame_id); None before the enable
        self.setpoint_session: str | None = None
        self._release_requested = False
        self._jr3: dict[str, Any] | None = None
        self._tared_at: float | None = None  # when the trial's tare was answered
        self._tares_before: int | None = None  # the JR3's tare count before the trial's
        self._jr3_filter: Any = None  # the JR3 filter stage the trial was tared with
        self._last_tension = -math.inf
        self._last_wrench = -math.inf
        self._saturated_since: float | None = None
        self._rig_clock: dict[str, Any] | None = None
        self._given_up0: float | None = None  # the rig clock's given-up time at the start
        self._lag_since: float | None = None
        self._cycles: deque[float] = deque()  # controller period stamps, last rate window
        self._running_since: float | None = None
        self._last_tick: float | None = None
        self._last_wall: float | None = None  # the wall clock at that tick (None: not given)
        self._clock_fault_wall: float | None = None  # the wall clock at the first clock fault
        # samples for the hold checks, on the samples' stamps
        self._t_stamps: list[float] = []
        self._t_values: list[np.ndarray] = []
        self._w_stamps: list[float] = []
        self._sat_stamps: list[float] = []
        # the streams' latest stamps: the RATE_SAMPLES before a hold's start, and room for
        # those stamped after it that come before its rate is taken
        self._t_rate: deque[float] = deque(maxlen=RATE_SAMPLES + RATE_MARGIN)
        self._w_rate: deque[float] = deque(maxlen=RATE_SAMPLES + RATE_MARGIN)
        self._hold: _Hold | None = None
        self._checks: list[_Hold] = []

    # -- commands ---------------------------------------------------------------------------
    def start(self, now_s: float) -> None:
        """Begin the trial (the ``~/start`` service or autostart).

        Raises
        ------
        RuntimeError
            If the trial was started already.
        """
        if self.stage != "idle":
            raise RuntimeError(f"cannot start: the trial is {self.stage}")
        self._enter("waiting", now_s)

    def pause(self, now_s: float) -> None:
        self._running_only("pause")
        self.walker.pause(now_s)

    def resume(self, now_s: float) -> None:
        self._running_only("resume")
        self.walker.resume(now_s)

    def _running_only(self, what: str) -> None:
        if self.stage != "running":
            raise RuntimeError(f"cannot {what}: the trial is {self.stage}")

    def abort(self, now_s: float, reason: str, *, at_once: bool = False) -> None:
        """Abort with ``reason``: the set-points back to the pretension and, if this trial
        asked the controller to enable, a request to disable it (motors at zero: an aborted
        trial leaves no motor driven); then end ``aborted``.

        ``at_once``: end now (the rig is gone, nothing would carry a request out).
        """
        if self.stage in ("done", "aborted"):
            return
        if reason not in self.reasons:
            self.reasons.append(reason)
            self.log.error("trial aborted: %s", reason)
        if not self._abort_marks:
            self._abort_marks.append((now_s, reason))
        if self.stage == "idle":
            self._enter("aborted", now_s)
            return
        if self.walker.state in ("running", "paused"):
            self.walker.abort(now_s)
        if self._enable_requested and not self._disable_requested and not at_once:
            self._disable_requested = True
            self._requests.append("disable")
        if self.stage != "tail":
            self._enter("tail", now_s)
        self._finish_now |= at_once

    # -- what the engine reports ------------------------------------------------------------
    def on_graph(self, now_s: float, problems: list[str], rig_id: str | None = None) -> None:
        """The graph check of the engine: the problems found (empty: one proper rig)."""
        self._graph = list(problems)
        if rig_id is not None and self.stage in ("idle", "waiting"):
            self.rig_id = rig_id  # the rig the trial runs on, fixed once it is enabled
        if problems:
            self._graph_ok_since = None
        elif self._graph_ok_since is None:
            self._graph_ok_since = now_s

    def on_controller_state(self, now_s: float, state: dict[str, Any]) -> None:
        """The controller's published condition (enabled, fault, rig id)."""
        self._controller = state
        if state.get("enabled") and self._enable_confirmed:
            self._seen_enabled = True

    def on_jr3_state(self, now_s: float, state: dict[str, Any]) -> None:
        """The JR3 node's published condition (its tares, filter stage, rig id)."""
        self._jr3 = state
        if self._tared_at is not None and self._jr3_filter is None:
            self._jr3_filter = state.get("filter_stage")

    def on_rig_clock(self, now_s: float, state: dict[str, Any]) -> None:
        """A simulated rig's clock against the wall clock (``/sim_rig/state``: its
        ``real_time_factor``, ``behind_s`` and ``clock_lag_limit_s``)."""
        self._rig_clock = state

    def on_controller_cycle(self, now_s: float, stamp_s: float) -> None:
        """One controller period: a ``/tendons/motor_command`` message, stamped by the loop.

        The rate is counted on those stamps, the loop's own time, so a delivery that comes
        in bursts (a busy network or a busy experiment node) is not a slow controller."""
        c = self._cycles
        c.append(stamp_s)
        while c and c[0] < stamp_s - self.rules.rate_window_s:
            c.popleft()

    def on_tension(self, now_s: float, stamp_s: float, tensions_n) -> None:
        self._last_tension = max(now_s, stamp_s)
        self._t_rate.append(stamp_s)
        if self._hold is not None:
            _take_rate(self._hold, "tension", self._t_rate)
        if self._collecting():
            self._t_stamps.append(stamp_s)
            self._t_values.append(np.asarray(tensions_n, dtype=float))

    def on_wrench(self, now_s: float, stamp_s: float) -> None:
        self._last_wrench = max(now_s, stamp_s)
        self._saturated_since = None
        self._w_rate.append(stamp_s)
        if self._hold is not None:
            _take_rate(self._hold, "wrench", self._w_rate)
        if self._collecting():
            self._w_stamps.append(stamp_s)

    def on_saturated(self, now_s: float, stamp_s: float) -> bool:
        """A saturated JR3 sample. True when it aborts the trial at the next tick (the first
        such sample, with ``saturation_abort_s`` 0): an engine ticking on a timer of its
        own ticks at once, so the motors stop without waiting for it."""
        self._last_wrench = max(now_s, stamp_s)  # the sensor is talking
        if self._saturated_since is None:
            self._saturated_since = now_s
        if self._collecting():
            self._sat_stamps.append(stamp_s)
        return self.rules.saturation_abort_s == 0 and self.stage in SUPERVISED

    def take_accepted(self) -> list[tuple[int, int]]:
        """The holds accepted since the last call, as (step, attempt), in order."""
        out, self._accepted_new = self._accepted_new, []
        return out

    def on_preflight_result(self, now_s: float, checks: list[dict[str, Any]]) -> None:
        """The rig's pre-flight (each check a dict with ``name``, ``ok``, ``detail``,
        ``fix``): the motors are enabled when every check passed, or when the operator
        overrode the failure (then the result is invalid, naming the failed checks);
        otherwise the start is refused."""
        if self.stage != "preflight":
            return
        failed = (
            [c for c in checks if not c.get("ok")]
            if checks
            else [{"name": "preflight", "detail": "no check was made"}]
        )
        self.preflight = {
            "passed": not failed,
            "override": bool(failed) and self.preflight_override,
            "checks": list(checks),
        }
        if failed and not self.preflight_override:
            what = "; ".join(f"{c.get('name')}: {c.get('detail')}" for c in failed)
            self.abort(now_s, f"start refused: the pre-flight failed ({what})")
            return
        # back to the rig's checks: the enable follows once the controller's state shows the
        # pre-flight's e-stop cleared (see :data:`PREFLIGHT_CLEAR_S`)
        self._enter("waiting", now_s)

    def on_enable_result(self, now_s: float, ok: bool, message: str) -> None:
        self._pending.discard("enable")
        if self.stage != "enabling":
            return
        if not ok:
            self.abort(now_s, f"the tension controller refused to enable: {message}")
            return
        token = session_of(message)
        if token is None:  # its set-points would be refused: the trial could not drive
            self.abort(
                now_s,
                "the tension controller's enable answer carries no set-point session"
                f" ({message!r}); it would refuse this trial's set-points",
            )
            return
        self.setpoint_session = token
        self._enable_confirmed = True
        self._enable_confirmed_at = now_s
        if self._controller and self._controller.get("enabled"):
            self._seen_enabled = True
        self._enter("settling", now_s)

    def on_release_result(self, now_s: float, ok: bool, message: str) -> None:
        """The answer to the release at the trial's end (the session would lapse anyway)."""
        if not ok:
            self.log.error("the tension controller did not release the session: %s", message)

    def on_disable_result(self, now_s: float, ok: bool, message: str) -> None:
        """The answer to the disable request of an abort (the trial is aborted already)."""
        if not ok:
            self.log.error("the tension controller refused to disable: %s", message)

    def on_tare_result(self, now_s: float, ok: bool, message: str) -> None:
        self._pending.discard("tare")
        if self.stage != "taring":
            return
        if not ok:
            self.abort(now_s, f"the JR3 tare failed: {message}")
            return
        self._tared_at = now_s  # the trial's own tare happened before this answer
        self._jr3_filter = (self._jr3 or {}).get("filter_stage")
        tares = (self._jr3 or {}).get("tares")
        self._tares_before = tares if isinstance(tares, int) else None
        self.walker.start(now_s)
        self._running_since = now_s
        self._enter("running", now_s)

    # -- the tick ---------------------------------------------------------------------------
    def tick(self, now_s: float, wall_s: float | None = None) -> SequencerTick:
        """Advance to ``now_s``: supervise, check holds, step the plan.

        ``wall_s``: the engine's wall clock (monotonic s) where the rig's time follows it
        (the nodes over DDS): a clock that jumps ahead of it is caught before the plan
        steps to the jumped time (see :data:`CLOCK_JUMP_SLACK_S`)."""
        # A tick long after the last one: this process was held up, and the samples it
        # missed meanwhile are still waiting to be read; judge the rig at the next tick.
        late = self._last_tick is not None and now_s - self._last_tick > LATE_TICK_S
        went_back = self._last_tick is not None and now_s < self._last_tick - 1e-6
        # (before: the graph check refuses). In the tail too: a second rig's clock ahead of
        # this rig's jumps the plan to its end in one tick, and the next goes back.
        if went_back and self.stage in (*SUPERVISED, "tail"):
            back = self._last_tick - now_s
            reason = f"the clock went back by {back:.3f} s (more than one /clock?)"
            self._clock_abort(now_s, wall_s, reason)
        jumped = self._jumped_ahead(now_s, wall_s)
        if jumped and self.stage in (*SUPERVISED, "tail"):
            # Not the rig's time: the abort and this tick are at the last one's, so the plan
            # does not step there, the abort's ramp and the tail run on the rig's time, and
            # the rig's next tick is no "went back".
            now_s = self._last_tick
            self._clock_abort(now_s, wall_s, jumped)
        self._last_tick, self._last_wall = now_s, wall_s
        if self.stage == "waiting" and not late:
            self._wait_for_rig(now_s)
        if self.stage in SUPERVISED and not late:
            self._supervise(now_s)
        elif self.stage == "tail" and self._graph:
            # still recording: a second rig (or a rig gone) is a reason, whether the plan
            # ended or another check aborted it first (its clock or its load may be what
            # tripped that check: it is named anyway)
            graph = "; ".join(self._graph)
            if not any(graph in r for r in self.reasons):
                self.reasons.append("rig graph: " + graph)
        if self.stage == "preflight" and now_s - self._stage_at > PREFLIGHT_TIMEOUT_S:
            self.abort(now_s, f"no pre-flight result in {PREFLIGHT_TIMEOUT_S:.0f} s")
        if self.stage == "enabling":
            if now_s - self._stage_at > REQUEST_TIMEOUT_S:
                self.abort(now_s, f"no answer to the enable request in {REQUEST_TIMEOUT_S} s")
        elif self.stage == "settling" and now_s - self._stage_at >= self.rules.settle_s - 1e-9:
            self._enter("taring", now_s)
            self._request("tare")
        elif self.stage == "taring" and now_s - self._stage_at > REQUEST_TIMEOUT_S:
            self.abort(now_s, f"no answer to the JR3 tare request in {REQUEST_TIMEOUT_S} s")
        tick = self.walker.tick(now_s)
        self._follow_holds(now_s, tick)
        self._run_checks(now_s)
        if self.stage == "running" and tick.state in ("done", "aborted"):
            self._enter("tail", now_s)
        finished = False
        terminal = self.walker.state in ("done", "aborted", "ready")
        if self.stage == "tail" and self._terminal_at is None and terminal:
            self._terminal_at = now_s
        # aborted for the graph (or for a clock that went back, a second rig's /clock): stay
        # a little longer, so discovery can name the other rig
        tail_s = self.rules.tail_s
        if self.reasons and self.reasons[0].startswith(GRAPH_ABORTS):
            tail_s = max(tail_s, GRAPH_TAIL_S)
        # Which clock is the rig's is not known once two disagree: the tail is bounded in
        # wall time too (a second clock behind the rig's that stops would hold it forever).
        clock_fault_over = (
            wall_s is not None
            and self._clock_fault_wall is not None
            and wall_s - self._clock_fault_wall >= CLOCK_FAULT_TAIL_WALL_S
        )
        if self.stage == "tail" and (
            self._finish_now
            or clock_fault_over
            or (self._terminal_at is not None and now_s - self._terminal_at >= tail_s - 1e-9)
        ):
            self._run_checks(now_s, final=True)
            ok = self.walker.state == "done" and not self.reasons
            self._enter("done" if ok else "aborted", now_s)
            if ok and self.setpoint_session is not None and not self._release_requested:
                # the tendons stay at the pretension, and no later set-point is followed
                self._release_requested = True
                self._requests.append("release")
        if self.stage in ("done", "aborted"):
            finished = True
        markers, aborted = [], ()
        if self._abort_marks and not self._abort_marked:
            # the moment of the abort, with its reason (the plan's own marker follows when
            # the ramp to the pretension has ended)
            self._abort_marked = True
            t_abort, _ = self._abort_marks[0]
            aborted = tuple(self.reasons)
            markers.append(_with_reasons(phase_marker(-1, "aborted", t_s=t_abort), aborted))
        if tick.marker is not None:
            marker = tick.marker
            if self.reasons and '"aborted"' in marker:
                marker = _with_reasons(marker, self.reasons)
            markers.append(marker)
        requests, self._requests = tuple(self._requests), []
        return SequencerTick(tick, requests, finished, tuple(markers), aborted)

    @property
    def state(self) -> str:
        """The trial's state for progress reports: the stage, or the walker's state."""
        if self.stage in ("running", "tail"):
            return self.walker.state
        return self.stage

    @property
    def finished(self) -> bool:
        return self.stage in ("done", "aborted")

    def summary(self) -> dict[str, Any]:
        """The sequencer's account of the trial for the result."""
        return {
            "state": self.stage if self.finished else self.state,
            "abort_reasons": list(self.reasons),
            "rejected_holds": list(self.rejected_holds),
            "excluded_steps": sorted(self.excluded_steps),
            "retries": sum(1 for a in self.walker.attempts if a > 1),
            "rig_id": self.rig_id,
            # the limits in force on the controller, as its last state said (None: never)
            "limits": (self._controller or {}).get("limits"),
            # the rig's pre-flight before the enable (None: not run, as on the lockstep engine)
            "preflight": self.preflight,
        }

    def _jr3_problem(self) -> str | None:
        """A change of the JR3's zero or filter after the trial's tare: every hold after it
        would be measured against another reference than the trial's."""
        j = self._jr3 or {}
        if self._tared_at is None or not j:
            return None
        tares, at = j.get("tares"), j.get("tared_at_s")
        before = self._tares_before
        counted = isinstance(tares, int) and before is not None and tares > before + 1
        # (this node's clock may lag the rig's by up to the clock-lag limit: a tare stamped
        # later than the answer by more than that is another's)
        late = isinstance(at, (int, float)) and at > self._tared_at + TARE_CLOCK_SLACK_S
        if counted or late:
            at = at if isinstance(at, (int, float)) else float("nan")
            return (
                f"the JR3 was tared again at t = {at:.3f} s, not by this trial (its tare was"
                f" answered at {self._tared_at:.3f} s): the holds after it would be measured"
                " from another zero"
            )
        f = j.get("filter_stage")
        if self._jr3_filter is not None and f is not None and f != self._jr3_filter:
            return (
                f"the JR3 filter stage changed from {self._jr3_filter} to {f} during the"
                " trial: the holds after it would be measured through another filter"
            )
        return None

    # -- internals --------------------------------------------------------------------------
    def _enter(self, stage: str, now_s: float) -> None:
        self.stage, self._stage_at = stage, now_s

    def _request(self, what: str) -> None:
        self._enable_requested |= what == "enable"
        self._pending.add(what)
        self._requests.append(what)

    def _collecting(self) -> bool:
        return self._hold is not None or bool(self._checks)

    def _wait_for_rig(self, now_s: float) -> None:
        problems = self._graph
        if problems is None:
            problems = ["no graph check yet"]
        extra = [p for p in problems if p.startswith(FATAL_GRAPH_PROBLEMS)]
        if not extra:
            self._fatal_since = None
        elif self._fatal_since is None:
            self._fatal_since = now_s
        # A second rig refuses the start once the graph has shown it for graph_stable_s:
        # by then discovery has named its nodes and its rig id is in.
        if extra and now_s - self._fatal_since >= self.rules.graph_stable_s - 1e-9:
            self.abort(now_s, "start refused: " + "; ".join(extra))
            return
        if extra:
            return
        # both sensor streams flowing before the motors are enabled (a JR3 node activated
        # with the trial may start its stream after the controller's)
        tension_alive = now_s - self._last_tension <= self.rules.liveness_s
        wrench_alive = now_s - self._last_wrench <= self.rules.liveness_s
        alive = tension_alive and wrench_alive
        stable = (
            self._graph_ok_since is not None
            and now_s - self._graph_ok_since >= self.rules.graph_stable_s - 1e-9
        )
        if not problems and stable and alive and self._controller is not None:
            fault = self._controller.get("fault")
            if fault and self.preflight is not None and now_s - self._stage_at < PREFLIGHT_CLEAR_S:
                return  # the pre-flight's e-stop, cleared: its state on the way
            if fault:
                self.abort(now_s, f"start refused: the controller has a latched fault: {fault}")
                return
            if self.require_preflight and self.preflight is None:
                self._enter("preflight", now_s)
                self._request("preflight")
                return
            self._enter("enabling", now_s)
            self._request("enable")
            return
        if now_s - self._stage_at > self.rules.rig_wait_s:
            missing = list(problems)
            if not tension_alive:
                missing.append("no /tendons/tension samples")
            if not wrench_alive:
                missing.append("no /jr3/wrench samples")
            if self._controller is None:
                missing.append("no /tension_controller/state")
            self.abort(
                now_s,
                f"the rig did not come up in {self.rules.rig_wait_s:.0f} s: " + "; ".join(missing),
            )

    def _supervise(self, now_s: float) -> None:
        r = self.rules
        if self._graph:
            self.abort(now_s, "rig graph: " + "; ".join(self._graph))
            return
        c = self._controller or {}
        if c.get("fault"):
            self.abort(now_s, f"controller fault: {c['fault']}")
            return
        if self._seen_enabled and not c.get("enabled"):
            self.abort(now_s, "the tension controller was disabled during the trial")
            return
        if (
            self._seen_enabled
            and c.get("session_open") is False
            and now_s - self._enable_confirmed_at > SESSION_STATE_GRACE_S
        ):
            self.abort(
                now_s,
                "the tension controller ended this trial's set-point session (no longer"
                " following its set-points)",
            )
            return
        problem = self._jr3_problem()
        if problem:
            self.abort(now_s, problem)
            return
        age = now_s - self._last_tension
        if age > r.liveness_s:
            self.abort(
                now_s, f"no /tendons/tension sample for {_age(age)} (limit {r.liveness_s} s)"
            )
            return
        if self.stage != "enabling":
            age = now_s - self._last_wrench
            if age > r.liveness_s:
                self.abort(
                    now_s, f"no /jr3/wrench sample for {_age(age)} (limit {r.liveness_s} s)"
                )
                return
        if self._saturated_since is not None:
            span = now_s - self._saturated_since
            if span >= r.saturation_abort_s:
                how = (
                    f"for {span:.3f} s (limit {r.saturation_abort_s} s)"
                    if r.saturation_abort_s > 0
                    else "(a reading beyond its full scale; saturation_abort_s 0)"
                )
                self.abort(now_s, f"the JR3 saturated {how}")
                return
        lag = self._clock_lag(now_s)
        if lag is not None:
            self.abort(now_s, lag)
            return
        c = self._cycles
        started = self._running_since is not None and now_s - self._running_since
        if self.stage == "running" and started and started >= r.rate_window_s and len(c) > 1:
            span = c[-1] - c[0]
            rate = (len(c) - 1) / max(span, r.rate_window_s)
            if rate < r.min_controller_rate_fraction * r.control_rate_hz:
                self.abort(
                    now_s,
                    f"the tension controller ran at {rate:.1f} Hz of"
                    f" {r.control_rate_hz:.0f} Hz over its last {r.rate_window_s:.1f} s",
                )
                return

    def _clock_abort(self, now_s: float, wall_s: float | None, reason: str) -> None:
        """Abort for the clock: once per kind (went back, jumped ahead), with its first
        figures (two clocks alternating would give each tick a reason of its own); the
        first one's wall time starts :data:`CLOCK_FAULT_TAIL_WALL_S`."""
        kind = reason.split(" by ", 1)[0]
        if not any(r.startswith(kind) for r in self.reasons):
            self.abort(now_s, reason)
        if self._clock_fault_wall is None:
            self._clock_fault_wall = wall_s

    def _jumped_ahead(self, now_s: float, wall_s: float | None) -> str | None:
        """The rig's time ran further ahead of the wall clock since the last tick than a rig
        does (at most :data:`CLOCK_AHEAD_RATE` times its real-time factor, and
        :data:`CLOCK_JUMP_SLACK_S` of delivery); None when it did not, or without a wall
        clock or a bound (a rig as fast as possible)."""
        if wall_s is None or self._last_wall is None or self._last_tick is None:
            return None
        factor = (self._rig_clock or {}).get("real_time_factor", 1.0)
        if not isinstance(factor, (int, float)) or not math.isfinite(factor):
            return None
        wall_dt = wall_s - self._last_wall
        ahead = now_s - self._last_tick
        allowed = max(1.0, factor) * (CLOCK_AHEAD_RATE * max(wall_dt, 0.0) + CLOCK_JUMP_SLACK_S)
        if ahead <= allowed:
            return None
        return (
            f"the clock jumped ahead by {ahead:.3f} s in {wall_dt:.3f} s of wall time"
            " (more than one /clock?)"
        )

    def _clock_lag(self, now_s: float) -> str | None:
        """Why the simulated rig's clock spoils the trial (None: it does not): time it gave
        up during the trial (it fell too far behind to catch up), or a lag beyond its limit
        that lasted over :data:`LAG_GRACE_S` (a hiccup it caught up on sooner is jitter)."""
        st = self._rig_clock
        if not st or "behind_s" not in st or st.get("real_time_factor", math.inf) > 1.0:
            return None  # a real rig, or faster than real time (the factor is a bound)
        limit = float(st.get("clock_lag_limit_s", 0.05))
        behind, given_up = float(st["behind_s"]), float(st.get("given_up_s", 0.0))
        if self._given_up0 is None:
            self._given_up0 = given_up
        what = (
            f"(limit {limit * 1e3:.0f} ms, real-time factor {st['real_time_factor']:g}): the"
            " machine did not keep up"
        )
        if given_up > self._given_up0:
            return (
                f"the simulated rig fell too far behind the wall clock to catch up and gave up"
                f" {given_up - self._given_up0:.3f} s during the trial {what}"
            )
        if behind <= limit:
            self._lag_since = None
            return None
        if self._lag_since is None:
            self._lag_since = now_s
        if now_s - self._lag_since <= LAG_GRACE_S:
            return None
        return (
            f"the simulated rig's clock was {behind * 1e3:.0f} ms behind the wall clock for"
            f" over {LAG_GRACE_S:.0f} s {what}"
        )

    def _follow_holds(self, now_s: float, tick: Tick) -> None:
        """Open a hold when one begins, close its segment when it is left."""
        walker = self.walker
        in_hold = tick.phase == "hold" and tick.step >= 0
        h = self._hold
        if h is not None and h.segments[-1][1] < 0 and not (in_hold and walker.slot == h.slot):
            h.segments[-1][1] = now_s
            if tick.phase == "paused":
                pass  # the hold resumes in the same slot
            elif tick.phase == "ramp_down" and tick.step == h.step:
                h.ended_s = now_s
                self._checks.append(h)
                self._hold = None
            else:  # aborted during the hold: not a measurement
                self._hold = None
        if in_hold:
            h = self._hold
            if h is None or h.slot != walker.slot:
                if not self._checks:
                    self._prune(now_s)
                self._hold = _Hold(
                    walker.slot, tick.step, walker.attempt, None, tick.setpoints_n.copy()
                )
                h = self._hold
            if h.segments == [] or h.segments[-1][1] >= 0:
                h.segments.append([now_s, -1.0])
            _take_rate(h, "tension", self._t_rate)
            _take_rate(h, "wrench", self._w_rate)

    def _prune(self, now_s: float) -> None:
        self._t_stamps, self._t_values = [], []
        self._w_stamps, self._sat_stamps = [], []

    def _run_checks(self, now_s: float, final: bool = False) -> None:
        if not self._checks:
            return
        last_t = self._t_stamps[-1] if self._t_stamps else -math.inf
        last_w = max(
            self._w_stamps[-1] if self._w_stamps else -math.inf,
            self._sat_stamps[-1] if self._sat_stamps else -math.inf,
        )
        wait = 0.8 * self.plan.ramp_down_s
        remaining = []
        for h in self._checks:
            complete = last_t >= h.ended_s and last_w >= h.ended_s
            if not (complete or final or now_s - h.ended_s >= wait):
                remaining.append(h)
                continue
            self._decide(now_s, h)
        self._checks = remaining

    def _decide(self, now_s: float, h: _Hold) -> None:
        _take_rate(h, "tension", self._t_rate, now=True)
        _take_rate(h, "wrench", self._w_rate, now=True)
        values = np.vstack(self._t_values) if self._t_values else np.zeros((0, len(h.setpoints_n)))
        reasons = check_hold(
            [(s, e) for s, e in h.segments],
            h.setpoints_n,
            np.asarray(self._t_stamps),
            values,
            np.asarray(self._w_stamps),
            np.asarray(self._sat_stamps),
            self.hold_rules,
            tension_rate_hz=h.rates.get("tension"),  # None (no stamps yet): not counted
            wrench_rate_hz=h.rates.get("wrench"),
            names=list(self.plan.tendon_names),
        )
        if not reasons:
            if h.step not in self.accepted_holds:
                self.accepted_holds[h.step] = h.attempt
                self._accepted_new.append((h.step, h.attempt))
            return
        entry = {
            "step": h.step,
            "attempt": h.attempt,
            "pair": list(self.plan.steps[h.step].pair),
            "reasons": reasons,
        }
        self.rejected_holds.append(entry)
        retry = h.attempt <= self.hold_rules.max_retries and self.walker.state in (
            "running",
            "paused",
        )
        if retry:
            self.walker.retry(h.step)
            self.log.warning(
                "hold of step %d (attempt %d) rejected, running it again: %s",
                h.step,
                h.attempt,
                "; ".join(reasons),
            )
        else:
            if h.step not in self.accepted_holds and h.step not in self.excluded_steps:
                self.excluded_steps.append(h.step)
            self.log.warning(
                "hold of step %d (attempt %d) rejected, step excluded: %s",
                h.step,
                h.attempt,
                "; ".join(reasons),
            )


def _take_rate(h: _Hold, stream: str, stamps: deque[float], now: bool = False) -> None:
    """Fix ``h``'s reference rate of ``stream`` (see
    :func:`~tendon_grasp_ros.analysis.hold_validation.reference_rate_hz`) from the recent
    ``stamps`` once one is at or after the hold's start (or ``now``, when it is judged)."""
    if stream in h.rates or not h.segments or not stamps:
        return
    start = h.segments[0][0]
    if now or stamps[-1] >= start:
        h.rates[stream] = reference_rate_hz(np.asarray(stamps), start)


def _with_reasons(marker: str, reasons) -> str:
    data = json.loads(marker)
    data["reasons"] = list(reasons)
    return json.dumps(data)


def _age(age_s: float) -> str:
    return "ever" if math.isinf(age_s) else f"{age_s:.3f} s"
