"""The pre-flight of the lockstep engine's rig: the probe's window and e-stop round trip
(``nodes/preflight_probe.py``) on the rig's own clock, stepped with the trial.

The lockstep engine steps its rig, controller and JR3 node in one process, so no probe node
can watch them on the wall clock; this watches the messages those nodes publish (the same
:class:`~tendon_grasp_ros.experiment.preflight_checks.Watch`) and asks the controller
through its own service handlers what the probe asks over DDS: a disable of a controller
enabled with no session, an e-stop, the clear of the fault it latched. The checks are then
judged by :func:`~tendon_grasp_ros.experiment.preflight_checks.run_checks`, as on the rig
path, and reach the sequencer as the experiment node's do.
"""

from __future__ import annotations

from typing import Any

from std_srvs.srv import SetBool, Trigger

from tendon_grasp_ros.bag.cdr import header_stamp_s, joint_state_values
from tendon_grasp_ros.experiment.preflight_checks import (
    ARRAY_STATUS,
    EstopTrip,
    Observation,
    PreflightRules,
    Watch,
    prediction_of,
    run_checks,
    zero_missing,
)
from tendon_grasp_ros.nodes.preflight_probe import (
    ANSWER_S,
    DISCOVERY_S,
    SLACKEN_S,
    ZERO_WAIT_S,
    json_object,
)

#: After the e-stop's answer, commands sent within this are not counted (s): as the probe.
AFTER_ANSWER_S = 0.05


class SteppedPreflight:
    """One pre-flight, begun at ``now_s`` (the rig's time, s): feed it every message the
    rig's nodes publish (:meth:`on_message`) and call :meth:`step` at every experiment
    tick until it returns the checks (a list of dicts: ``name``, ``ok``, ``detail``,
    ``fix``)."""

    def __init__(self, ctrl, settings, rules: PreflightRules, now_s: float) -> None:
        self.ctrl = ctrl
        self.settings = settings
        self.rules = rules
        self.watch = Watch()
        self.obs = Observation(window_s=rules.window_s)
        self.trip = EstopTrip()
        self.stage = "start"
        self.since = now_s
        self.answered = now_s

    # -- what the rig's nodes publish ------------------------------------------------------
    def on_message(self, topic: str, msg: Any, data: bytes, now_s: float) -> None:
        w = self.watch
        if topic == "/tendons/tension":
            stamp, names, effort = joint_state_values(data)
            w.on_tension(stamp, list(names), list(effort))
        elif topic == "/tendons/motor_command":
            _, names, effort = joint_state_values(data)
            w.on_command(now_s, list(names), list(effort))
        elif topic == "/jr3/wrench":
            w.on_wrench(header_stamp_s(data))
        elif topic == "/jr3/wrench_saturated":
            w.on_saturated()
        elif topic == "/tension_controller/state":
            w.controller = json_object(msg.data)
        elif topic == "/jr3_node/state":
            w.jr3 = json_object(msg.data)
        elif topic == "/diagnostics":
            for s in getattr(msg, "status", ()):
                level = s.level if isinstance(s.level, int) else int.from_bytes(s.level, "little")
                w.on_status(s.name, level, s.message, {v.key: v.value for v in s.values})

    # -- the round ---------------------------------------------------------------------------
    def _enter(self, stage: str, now_s: float) -> None:
        self.stage, self.since = stage, now_s

    def step(self, now_s: float) -> list[dict] | None:
        """Advance to ``now_s``; the checks once done, else None."""
        w, waited = self.watch, now_s - self.since
        controller = w.controller or {}
        if self.stage == "start":
            if controller.get("enabled") and not controller.get("session_open"):
                res = self.ctrl.on_enable(SetBool.Request(data=False), SetBool.Response())
                self.obs.disabled_first = (bool(res.success), str(res.message))
                self._enter("slacken", now_s)
            else:
                self._enter("discover", now_s)
        elif self.stage == "slacken":
            if (waited >= SLACKEN_S and not controller.get("enabled")) or waited >= ANSWER_S:
                self._enter("discover", now_s)
        elif self.stage == "discover":
            seen = w.controller is not None and ARRAY_STATUS in w.diagnostics
            if (seen and w.jr3 is not None) or waited >= DISCOVERY_S:
                base = w.diagnostics.get(ARRAY_STATUS)
                self.obs.diagnostics_at_start = dict(base[2]) if base else None
                w.counting = True
                self._enter("window", now_s)
        elif self.stage == "window":
            if waited >= self.rules.window_s - 1e-9:
                w.counting = False
                w.fill(self.obs, waited)
                self._estop(now_s)
        elif self.stage == "zero":
            after = w.commands_after(self.answered + AFTER_ANSWER_S)
            if (after and controller.get("fault")) or waited >= ZERO_WAIT_S + ANSWER_S:
                self.trip.zero_missing = zero_missing(after)
                self.trip.latched_fault = controller.get("fault")
                res = self.ctrl.on_clear_fault(Trigger.Request(), Trigger.Response())
                self.trip.cleared = (bool(res.success), str(res.message))
                self._enter("clearing" if res.success else "done", now_s)
        elif self.stage == "clearing" and (not controller.get("fault") or waited >= ANSWER_S):
            self.stage = "done"
        return self._done() if self.stage == "done" else None

    def _estop(self, now_s: float) -> None:
        controller = self.watch.controller
        if controller is None:
            self.stage = "done"
            return
        if controller.get("enabled"):
            self.trip.requested = (False, "the controller is enabled (a trial runs): not stopped")
            self.stage = "done"
            return
        res = self.ctrl.on_emergency_stop(Trigger.Request(), Trigger.Response())
        self.trip.requested = (bool(res.success), str(res.message))
        self.answered = now_s
        self._enter("zero" if res.success else "done", now_s)

    def _done(self) -> list[dict]:
        self.trip.fault_after_clear = (self.watch.controller or {}).get("fault")
        self.obs.estop = self.trip
        self.obs.prediction = prediction_of(self.settings)
        return [c.__dict__ for c in run_checks(self.obs, self.rules)]
