"""The pre-flight probe: a node that watches the rig's nodes for a window and runs an
emergency-stop round trip, for :func:`tendon_grasp_ros.experiment.preflight_checks.run_checks`.

It only asks the controller what any operator may: an emergency stop and, after it, the
clear of the fault it latched, and a disable of a controller enabled with no set-point
session (a trial that ended leaves it holding the pretension, commanded by nobody). It
enables nothing, and it leaves a controller whose session is open (a trial's or an
operator's) as it is: the checks that need it disabled then fail, saying why.
"""

from __future__ import annotations

import json
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

from tendon_grasp_ros.experiment.preflight_checks import (
    ARRAY_STATUS,
    EstopTrip,
    Observation,
    PreflightRules,
    Watch,
    zero_missing,
)
from tendon_grasp_ros.nodes import ros_common as rc

DISCOVERY_S = 10.0  # the rig's latched states reach a new node within this (s)
ANSWER_S = 5.0  # a service answer (s)
ZERO_WAIT_S = 1.0  # motor commands after the e-stop's answer (s)
SLACKEN_S = 0.5  # after a disable, for the tendons to go slack (s)


class PreflightProbe(Node):
    """Subscribes to the rig's states and streams, into a
    :class:`~tendon_grasp_ros.experiment.preflight_checks.Watch`; :meth:`observe` runs
    the window."""

    def __init__(self, **kwargs) -> None:
        super().__init__("preflight", **kwargs)
        self.watch = Watch()
        self.create_subscription(
            String, "/tension_controller/state", self._on_controller, rc.LATCHED_QOS
        )
        self.create_subscription(String, "/jr3_node/state", self._on_jr3, rc.LATCHED_QOS)
        self.create_subscription(
            DiagnosticArray, "/diagnostics", self._on_diagnostics, rc.DIAGNOSTICS_QOS
        )
        self.create_subscription(JointState, "/tendons/tension", self._on_tension, rc.STREAM_QOS)
        self.create_subscription(
            JointState, "/tendons/motor_command", self._on_command, rc.STREAM_QOS
        )
        self.create_subscription(WrenchStamped, "/jr3/wrench", self._on_wrench, rc.STREAM_QOS)
        self.create_subscription(
            WrenchStamped, "/jr3/wrench_saturated", self._on_saturated, rc.STREAM_QOS
        )
        self.estop = self.create_client(Trigger, "/tension_controller/emergency_stop")
        self.enable = self.create_client(SetBool, "/tension_controller/enable")
        self.clear = self.create_client(Trigger, "/tension_controller/clear_fault")

    @property
    def controller(self) -> dict | None:
        return self.watch.controller

    @property
    def jr3(self) -> dict | None:
        return self.watch.jr3

    @property
    def diagnostics(self) -> dict:
        return self.watch.diagnostics

    # -- callbacks --------------------------------------------------------------------------
    def _on_controller(self, msg: String) -> None:
        self.watch.controller = json_object(msg.data)

    def _on_jr3(self, msg: String) -> None:
        self.watch.jr3 = json_object(msg.data)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for s in msg.status:
            level = s.level if isinstance(s.level, int) else int.from_bytes(s.level, "little")
            self.watch.on_status(s.name, level, s.message, {v.key: v.value for v in s.values})

    def _on_tension(self, msg: JointState) -> None:
        self.watch.on_tension(_stamp_s(msg.header), msg.name, msg.effort)

    def _on_command(self, msg: JointState) -> None:
        self.watch.on_command(time.monotonic(), msg.name, msg.effort)

    def _on_wrench(self, msg: WrenchStamped) -> None:
        self.watch.on_wrench(_stamp_s(msg.header))

    def _on_saturated(self, _msg: WrenchStamped) -> None:
        self.watch.on_saturated()

    # -- the probe --------------------------------------------------------------------------
    def spin_until(self, executor, done, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if done():
                return True
            executor.spin_once(timeout_sec=0.05)
        return bool(done())

    def call_bool(self, executor, client, data: bool) -> tuple[bool, str] | None:
        return self.call(executor, client, request=SetBool.Request(data=data))

    def call(
        self, executor, client, timeout_s: float = ANSWER_S, request=None
    ) -> tuple[bool, str] | None:
        if not client.wait_for_service(timeout_sec=timeout_s):
            return None
        future = client.call_async(request if request is not None else Trigger.Request())
        if not self.spin_until(executor, future.done, timeout_s):
            return None
        res = future.result()
        return bool(res.success), str(res.message)

    def observe(self, executor, rules: PreflightRules, estop: bool = True) -> Observation:
        """Watch the rig for ``rules.window_s``, then (``estop``) run the round trip."""
        obs = Observation(window_s=rules.window_s)
        self.spin_until(
            executor,
            lambda: self.controller is not None and ARRAY_STATUS in self.diagnostics,
            DISCOVERY_S,
        )
        self.spin_until(executor, lambda: self.jr3 is not None, 1.0)
        c = self.controller or {}
        if c.get("enabled") and not c.get("session_open"):
            # enabled with no session: a trial that ended holds the pretension, nobody
            # commands it; disabled (every motor at zero) so the cells can be checked slack
            obs.disabled_first = self.call_bool(executor, self.enable, False)
            self.spin_until(executor, lambda: not (self.controller or {}).get("enabled"), ANSWER_S)
            t_off = time.monotonic()
            self.spin_until(executor, lambda: time.monotonic() - t_off >= SLACKEN_S, 5.0)
        base = self.diagnostics.get(ARRAY_STATUS)
        obs.diagnostics_at_start = dict(base[2]) if base else None
        self.watch.counting = True
        t0 = time.monotonic()
        self.spin_until(executor, lambda: time.monotonic() - t0 >= rules.window_s, 60.0)
        self.watch.counting = False
        self.watch.fill(obs, time.monotonic() - t0)
        if estop:
            obs.estop = self._estop_round_trip(executor)
        return obs

    def _estop_round_trip(self, executor) -> EstopTrip:
        trip = EstopTrip()
        c = self.controller
        if c is None:
            return trip
        if c.get("enabled"):
            trip.requested = (False, "the controller is enabled (a trial runs): not stopped")
            return trip
        trip.requested = self.call(executor, self.estop)
        if trip.requested is None or not trip.requested[0]:
            return trip
        answered = time.monotonic()
        self.spin_until(
            executor,
            lambda: (
                bool(self.watch.commands_after(answered + 0.05))
                and bool((self.controller or {}).get("fault"))
            ),
            ZERO_WAIT_S + ANSWER_S,
        )
        trip.zero_missing = zero_missing(self.watch.commands_after(answered + 0.05))
        trip.latched_fault = (self.controller or {}).get("fault")
        trip.cleared = self.call(executor, self.clear)
        if trip.cleared is not None and trip.cleared[0]:
            self.spin_until(executor, lambda: not (self.controller or {}).get("fault"), ANSWER_S)
        trip.fault_after_clear = (self.controller or {}).get("fault")
        return trip


def _stamp_s(header) -> float:
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


def json_object(text: str) -> dict | None:
    """The JSON object of ``text``, or None (not JSON, or not an object)."""
    try:
        value = json.loads(text)
    except ValueError:
        return None
    return value if isinstance(value, dict) else None


def observe_rig(rules: PreflightRules, estop: bool = True) -> Observation:
    """Watch the rig on this process's ROS domain with a probe of its own (its own context
    and executor: callable from any thread, beside a node that spins elsewhere)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        probe = PreflightProbe(context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(probe)
        try:
            return probe.observe(executor, rules, estop)
        finally:
            executor.remove_node(probe)
            probe.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def preflight_checks(settings, rules: PreflightRules) -> list:
    """The pre-flight of the rig on this domain for a trial of ``settings`` (a
    :class:`~tendon_grasp_ros.experiment.request.TrialSettings`): every check, in order."""
    from tendon_grasp_ros.experiment.preflight_checks import prediction_of, run_checks

    obs = observe_rig(rules)
    obs.prediction = prediction_of(settings)
    return run_checks(obs, rules)
