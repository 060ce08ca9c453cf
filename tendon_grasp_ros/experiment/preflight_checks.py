"""The pre-flight check of a rig before a trial: what was observed, and each check's verdict.

A probe (``nodes/preflight_probe.py``) watches the rig's nodes for a window and runs an
emergency-stop round trip; :func:`run_checks` judges what it saw, the same way on the real
rig and on the simulated one. Each :class:`Check` passes or fails with what was seen and,
when it fails, what to do. The rig passes only when every check passes; the checks that
could not be made (nothing seen) fail, never pass.

The checks, in order:

1. ``can_bus``: the motor array's CAN bus is up, error-active, with no error frames and no
   lost telemetry frames during the window;
2. ``telemetry``: every tendon's load cell reported, at no less than
   :attr:`PreflightRules.min_rate_fraction` of the controller's rate;
3. ``slack``: with the motors disabled, every load cell within
   :attr:`PreflightRules.slack_n` of zero (a tare or a load-cell fault shows here);
4. ``jr3``: the JR3 node is active, streams at no less than that fraction of its rate, and
   no sample was saturated;
5. ``limits``: the controller reports the limits in force and the file they came from;
6. ``estop``: an emergency stop requested, zero commands seen on every channel after it,
   the fault latched, then cleared;
7. ``prediction``: the chosen design and grasp have a prediction and a plan that spans it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from tendon_grasp_ros.experiment.sequencer import SupervisionRules

#: The check names, in the order they are made and printed.
CHECKS = ("can_bus", "telemetry", "slack", "jr3", "limits", "estop", "prediction")


@dataclass(frozen=True)
class PreflightRules:
    """Thresholds of the checks: ``window_s`` watched (s), ``slack_n`` the largest load-cell
    reading with slack tendons (N), ``min_rate_fraction`` of the streams' rates (on their
    own stamps). A half, as the trial's supervision takes it (``SupervisionRules``): below
    half its rate a stream is starved or failing; above it, a loaded machine drops samples
    a trial's hold checks still judge."""

    window_s: float = 2.0
    slack_n: float = 0.5
    min_rate_fraction: float = SupervisionRules.min_controller_rate_fraction

    def __post_init__(self) -> None:
        if not 0.5 <= self.window_s <= 60.0:
            raise ValueError(f"window_s must be in [0.5, 60] s, got {self.window_s}")
        if not 0.0 < self.slack_n <= 5.0:
            raise ValueError(f"slack_n must be in (0, 5] N, got {self.slack_n}")
        if not 0.0 < self.min_rate_fraction <= 1.0:
            raise ValueError(f"min_rate_fraction must be in (0, 1], got {self.min_rate_fraction}")


@dataclass
class EstopTrip:
    """The emergency-stop round trip: each answer (ok, message), whether zero commands were
    seen on every channel after the request (the channels that were not), the fault the
    controller latched, and its state after the clear."""

    requested: tuple[bool, str] | None = None
    zero_missing: list[str] | None = None  # None: no command seen after the request
    latched_fault: str | None = None
    cleared: tuple[bool, str] | None = None
    fault_after_clear: str | None = "not seen"


@dataclass
class Observation:
    """What the probe saw of the rig during its window."""

    window_s: float = 0.0
    controller: dict[str, Any] | None = None  # the controller's latest ~/state
    jr3: dict[str, Any] | None = None  # the JR3 node's latest ~/state
    diagnostics: dict[str, tuple[int, str, dict[str, str]]] = field(default_factory=dict)
    #: the motor array's diagnostics at the window's start (the counters' baseline)
    diagnostics_at_start: dict[str, str] | None = None
    tension_names: list[str] = field(default_factory=list)
    tension_counts: dict[str, int] = field(default_factory=dict)  # samples of each tendon
    tension_max_abs: dict[str, float] = field(default_factory=dict)
    #: the span of the samples' header stamps (s of the rig's time: a simulated rig may run
    #: faster or slower than the wall clock); 0: the window's
    tension_span_s: float = 0.0
    wrench_count: int = 0
    wrench_span_s: float = 0.0
    saturated_count: int = 0
    estop: EstopTrip | None = None
    #: the answer to the disable of a controller found enabled without a set-point session
    #: (None: it was not; see ``nodes/preflight_probe.py``)
    disabled_first: tuple[bool, str] | None = None
    prediction: tuple[bool, str] | None = None  # (found, what or why not)


class Watch:
    """What a pre-flight sees of the rig, message by message: the latest states and
    diagnostics, and while :attr:`counting` the samples of each stream on their own stamps
    (s), and the last motor commands with the watcher's time of each. One judgement of the
    messages for both engines: the probe node (``nodes/preflight_probe.py``) feeds it from
    its subscriptions on the wall clock, the lockstep engine from the messages its rig's
    nodes publish, on the rig's clock."""

    def __init__(self) -> None:
        self.controller: dict[str, Any] | None = None
        self.jr3: dict[str, Any] | None = None
        self.diagnostics: dict[str, tuple[int, str, dict[str, str]]] = {}
        self.counting = False
        self.names: list[str] = []
        self.counts: dict[str, int] = {}
        self.max_abs: dict[str, float] = {}
        self.wrenches = self.saturated = 0
        self.spans: dict[str, list[float]] = {}  # stream -> [first, last] stamp (s)
        self.commands: list[tuple[float, list[str], list[float]]] = []

    def on_status(self, name: str, level: int, message: str, values: dict[str, str]) -> None:
        self.diagnostics[name] = (level, message, values)

    def _span(self, stream: str, stamp_s: float) -> None:
        span = self.spans.setdefault(stream, [stamp_s, stamp_s])
        span[0], span[1] = min(span[0], stamp_s), max(span[1], stamp_s)

    def on_tension(self, stamp_s: float, names: list[str], effort: list[float]) -> None:
        if not self.counting or len(effort) != len(names):
            return
        self._span("tension", stamp_s)
        if not self.names:
            self.names = list(names)
        for name, value in zip(names, effort, strict=True):
            self.counts[name] = self.counts.get(name, 0) + 1
            self.max_abs[name] = max(self.max_abs.get(name, 0.0), abs(float(value)))

    def on_command(self, now_s: float, names: list[str], effort: list[float]) -> None:
        self.commands.append((now_s, list(names), list(effort)))
        del self.commands[:-200]

    def on_wrench(self, stamp_s: float) -> None:
        if self.counting:
            self.wrenches += 1
            self._span("wrench", stamp_s)

    def on_saturated(self) -> None:
        if self.counting:
            self.saturated += 1

    def commands_after(self, t_s: float) -> list[tuple[list[str], list[float]]]:
        return [(names, effort) for t, names, effort in self.commands if t > t_s]

    def fill(self, obs: Observation, window_s: float) -> None:
        """``obs`` with what was seen over a window of ``window_s`` (s)."""
        obs.window_s = window_s
        obs.controller, obs.jr3 = self.controller, self.jr3
        obs.diagnostics = dict(self.diagnostics)
        obs.tension_names = list(self.names)
        obs.tension_counts, obs.tension_max_abs = dict(self.counts), dict(self.max_abs)
        obs.wrench_count, obs.saturated_count = self.wrenches, self.saturated
        # the rates on the samples' own time (one sample more than the spans between)
        for stream, attr, count in (
            ("tension", "tension_span_s", max(self.counts.values(), default=0)),
            ("wrench", "wrench_span_s", self.wrenches),
        ):
            first, last = self.spans.get(stream, (0.0, 0.0))
            if count > 1 and last > first:
                setattr(obs, attr, (last - first) * count / (count - 1))


def zero_missing(commands: list[tuple[list[str], list[float]]]) -> list[str] | None:
    """The channels not at zero in the last of ``commands`` (those after an e-stop), and a
    command without one value per channel; None when there is none."""
    if not commands:
        return None
    names, effort = commands[-1]
    missing = [n for n, v in zip(names, effort, strict=False) if v != 0.0]
    if len(effort) != len(names):
        missing.append("(a command without one value per channel)")
    return missing


@dataclass(frozen=True)
class Check:
    """One check: its name, whether it passed, what was seen, and the fix when it failed."""

    name: str
    ok: bool
    detail: str
    fix: str = ""

    def line(self) -> str:
        text = f"{'PASS' if self.ok else 'FAIL'}  {self.name:<10} {self.detail}"
        return text if self.ok or not self.fix else f"{text}\n      fix: {self.fix}"


ARRAY_STATUS = "tension_controller: motor array"
START_THE_RIG = (
    "start the rig's nodes (a rig PC: ros2 launch tendon_grasp_ros rig.launch.py; the "
    "simulated rig: ros2 run tendon_grasp_ros sim_rig) on this ROS_DOMAIN_ID, and activate "
    "them (ros2 lifecycle set /tension_controller configure, then activate)"
)


def run_checks(obs: Observation, rules: PreflightRules) -> list[Check]:
    """Every check of :data:`CHECKS` on ``obs``, in order."""
    return [
        _can_bus(obs),
        _telemetry(obs, rules),
        _slack(obs, rules),
        _jr3(obs, rules),
        _limits(obs),
        _estop(obs),
        _prediction(obs),
    ]


def _int(values: dict[str, str], key: str) -> int | None:
    try:
        return int(values[key])
    except (KeyError, ValueError):
        return None


def _can_bus(obs: Observation) -> Check:
    diag = obs.diagnostics.get(ARRAY_STATUS)
    if diag is None:
        return Check("can_bus", False, "no motor-array diagnostics seen", START_THE_RIG)
    level, message, values = diag
    state = values.get("bus_state", "unknown")
    problems = []
    if state != "ACTIVE":
        problems.append(f"bus {state}")
    base = obs.diagnostics_at_start or {}
    for key in ("can_error_frames", "frames_lost"):
        now, before = _int(values, key), _int(base, key)
        if now is None:
            problems.append(f"{key} not reported")
        elif before is not None and now > before:
            problems.append(f"{now - before} {key.replace('_', ' ')} in the window")
    if level >= 2:
        problems.append(f"diagnostics level ERROR: {message}")
    detail = f"bus {state}, {values.get('can_error_frames', '?')} error frames"
    if problems:
        return Check(
            "can_bus",
            False,
            "; ".join(problems),
            "check the CAN cabling, termination and bit rate (ip -details link show can0);"
            " a bus-off needs the interface restarted (ip link set can0 down, then up)",
        )
    return Check("can_bus", True, detail)


def _not_active(check: str, state: dict | None, what: str, node: str) -> Check | None:
    """The failed ``check`` when a managed node's ``state`` is missing or not active."""
    if state is None:
        return Check(check, False, f"no {what} state seen", START_THE_RIG)
    if state.get("lifecycle") != "active":
        return Check(
            check,
            False,
            f"the {what} is {state.get('lifecycle')}, not active",
            f"ros2 lifecycle set /{node} configure, then activate",
        )
    return None


def _telemetry(obs: Observation, rules: PreflightRules) -> Check:
    c = obs.controller
    inactive = _not_active("telemetry", c, "controller", "tension_controller")
    if inactive is not None:
        return inactive
    rate = float(c.get("rate_hz") or 0.0)
    span = obs.tension_span_s or obs.window_s
    need = rules.min_rate_fraction * rate * span
    names = obs.tension_names
    if not names:
        return Check("telemetry", False, "no /tendons/tension sample in the window", START_THE_RIG)
    slow = [n for n in names if obs.tension_counts.get(n, 0) < need]
    if slow:
        got = ", ".join(f"{n} {obs.tension_counts.get(n, 0)}" for n in slow[:6])
        return Check(
            "telemetry",
            False,
            f"{len(slow)} of {len(names)} channels below {need:.0f} samples in"
            f" {span:.1f} s ({got})",
            "a silent channel: check its driver's power and CAN node id (config/rig.yaml);"
            " a slow one: the rig PC is overloaded",
        )
    low = min(obs.tension_counts[n] for n in names) / span
    return Check("telemetry", True, f"{len(names)} channels, at least {low:.0f} Hz each")


def _slack(obs: Observation, rules: PreflightRules) -> Check:
    c = obs.controller
    if c is None or not obs.tension_max_abs:
        return Check("slack", False, "no tensions seen", START_THE_RIG)
    if obs.disabled_first is not None and not obs.disabled_first[0]:
        return Check(
            "slack",
            False,
            f"the controller, enabled with no session, refused the disable:"
            f" {obs.disabled_first[1]}",
            "ros2 service call /tension_controller/enable std_srvs/srv/SetBool '{data: false}'",
        )
    if c.get("enabled"):
        return Check(
            "slack",
            False,
            "the controller is enabled (a trial or an operator holds the tendons): the"
            " load cells cannot be checked slack",
            "end that trial, or disable: ros2 service call /tension_controller/enable"
            " std_srvs/srv/SetBool '{data: false}'",
        )
    worst = max(obs.tension_max_abs, key=obs.tension_max_abs.get)
    value = obs.tension_max_abs[worst]
    bad = sorted(n for n, v in obs.tension_max_abs.items() if not v <= rules.slack_n)
    if bad:
        return Check(
            "slack",
            False,
            f"{len(bad)} load cell(s) read beyond {rules.slack_n} N with the motors"
            f" disabled (largest {worst} {value:.2f} N: {', '.join(bad[:6])})",
            "slacken those tendons by hand; a cell that reads with its tendon slack needs"
            " its offset recalibrated (config/rig.yaml) or is faulty",
        )
    first = ", disabled first (it held the pretension, no session)" if obs.disabled_first else ""
    return Check("slack", True, f"every load cell within {value:.2f} N of zero ({worst}){first}")


def _jr3(obs: Observation, rules: PreflightRules) -> Check:
    j = obs.jr3
    inactive = _not_active("jr3", j, "JR3 node", "jr3_node")
    if inactive is not None:
        return inactive
    rate = float(j.get("rate_hz") or 0.0)
    span = obs.wrench_span_s or obs.window_s
    got = obs.wrench_count / span if span > 0 else 0.0
    problems = []
    if not got >= rules.min_rate_fraction * rate:
        problems.append(f"{got:.0f} Hz of its {rate:.0f} Hz")
    if obs.saturated_count:
        problems.append(f"{obs.saturated_count} saturated sample(s)")
    if problems:
        return Check(
            "jr3",
            False,
            "; ".join(problems),
            "a saturated JR3: unload the object or lower the tensions; a slow one: check"
            " the receiver card and the filter stage (jr3_node filter_stage)",
        )
    return Check("jr3", True, f"streaming at {got:.0f} Hz of {rate:.0f} Hz, none saturated")


def _limits(obs: Observation) -> Check:
    c = obs.controller or {}
    lim = c.get("limits")
    if not isinstance(lim, dict) or not lim.get("absolute_from"):
        return Check(
            "limits",
            False,
            "the controller reports no limits in force",
            "configure the controller (its limits come from config/rig.yaml)",
        )
    ceiling = lim.get("tension_ceiling_n") or []
    top = max(ceiling) if ceiling else math.nan
    absolute = lim.get("absolute") or {}
    return Check(
        "limits",
        True,
        f"tension ceiling {top:g} N (absolute {absolute.get('tension_ceiling_n')} N),"
        f" current {lim.get('driver_current_limit_a')} A, from {lim.get('absolute_from')}",
    )


def _estop(obs: Observation) -> Check:
    e = obs.estop
    fix = "look at the controller's log; the e-stop must work before any trial"
    if e is None:
        return Check("estop", False, "no round trip made", START_THE_RIG)
    if e.requested is None or not e.requested[0]:
        why = "no answer" if e.requested is None else e.requested[1]
        return Check("estop", False, f"the e-stop request failed: {why}", fix)
    if e.zero_missing is None:
        return Check("estop", False, "no motor command seen after the e-stop", fix)
    if e.zero_missing:
        return Check(
            "estop",
            False,
            f"channels not at zero after the e-stop: {', '.join(e.zero_missing[:6])}",
            "stop the rig at its hardware e-stop and check those drivers",
        )
    if not e.latched_fault:
        return Check("estop", False, "the e-stop latched no fault", fix)
    if e.cleared is None or not e.cleared[0]:
        why = "no answer" if e.cleared is None else e.cleared[1]
        return Check(
            "estop",
            False,
            f"the fault did not clear: {why}",
            "ros2 service call /tension_controller/clear_fault std_srvs/srv/Trigger",
        )
    if e.fault_after_clear is not None:
        return Check(
            "estop",
            False,
            f"still faulted after the clear: {e.fault_after_clear}",
            "ros2 service call /tension_controller/clear_fault std_srvs/srv/Trigger",
        )
    return Check("estop", True, f"zero on every channel, latched ({e.latched_fault}), cleared")


def _prediction(obs: Observation) -> Check:
    if obs.prediction is None:
        return Check("prediction", False, "not computed", "give --grasp and --design")
    ok, what = obs.prediction
    if not ok:
        return Check(
            "prediction",
            False,
            what,
            "choose a design and grasp of the study (tendon-grasp routings lists them)",
        )
    return Check("prediction", True, what)


def prediction_of(settings) -> tuple[bool, str]:
    """Whether ``settings`` (a :class:`~tendon_grasp_ros.experiment.request.TrialSettings`)
    plan a trial with a prediction: (True, its quality and plan) or (False, why not)."""
    from tendon_grasp_ros.experiment.trial_session import plan_trial

    try:
        planning = plan_trial(settings)
    except (ValueError, KeyError, FileNotFoundError) as err:
        return False, f"no prediction: {err}"
    p = planning.prediction
    return True, (
        f"{p.grasp}, design {p.design}: predicted quality {p.quality:.4f} N,"
        f" {len(planning.plan.steps)} steps planned"
    )
