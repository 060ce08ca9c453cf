"""The ``sim_rig`` node: the simulated rig's fault injector as ROS parameters.

It runs in the sim_rig process beside tension_controller and jr3_node. Every parameter is
read-write and applied to the rig at once:

* ``fault_broken_tendons`` (string array): tendons broken (tension zero, motor runs free);
* ``fault_frozen_load_cells`` (string array): load cells frozen at their present reading;
* ``fault_silent_tendons`` (string array): tendons whose telemetry stops;
* ``fault_drop_probability`` (double, 0..1): every telemetry frame is dropped with it;
* ``fault_bus_off`` (bool): the drivers go bus-off;
* ``fault_external_wrench`` (6 doubles, N and N·m): an external load on the object (beyond
  the JR3 full scale it saturates the sensor).

A string array names tendons of this rig (``[]`` or ``['']`` means none). Faults only add
up: a tendon cannot be taken out of a list, nor ``fault_bus_off`` set back to false (a
broken tendon in particular is mended only by clearing); ``~/clear_faults`` (Trigger)
clears every fault at once and resets the parameters. The drop probability and the
external wrench can be set back to 0. The tension controller's own latched fault stays
until ``/tension_controller/clear_fault``. Examples::

    ros2 param set /sim_rig fault_broken_tendons "[f1_t3]"
    ros2 param set /sim_rig fault_external_wrench "[0.0, 0.0, 500.0, 0.0, 0.0, 0.0]"
    ros2 service call /sim_rig/clear_faults std_srvs/srv/Trigger

``rig_id`` (read-only): the identity the process gives its nodes; by default
``sim-<hostname>-<pid>``, unique per process ('' means the same).

The rig's build settings are read-only parameters of the same node (:data:`SETTINGS`:
study, grasp, design, sim and rig configs, real-time factor, telemetry rate), so they can
come from a params file or ``-p sim_rig:grasp:=grasp_2``; ``sim_rig``'s command-line options
map onto them (and win over ``--ros-args``).
"""

from __future__ import annotations

import json
import math
import os
import socket
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String
from std_srvs.srv import Trigger

from tendon_grasp_ros.hardware.sim.faults import FaultInjector
from tendon_grasp_ros.nodes import ros_common as rc
from tendon_grasp_ros.nodes.params import Param

#: What the simulated rig is built from; read once, at start (read-only).
SETTINGS = (
    Param("study", "", "study YAML path; empty: the package's config/study.yaml"),
    Param("grasp", "grasp_1", "grasp of the study whose fingers are mounted"),
    Param("design", "", "design of the study; empty: the study's own design"),
    Param("sim_config", "", "sim YAML path; empty: the package's config/sim.yaml"),
    Param("rig_config", "", "rig YAML path; empty: the package's config/rig.yaml"),
    Param("real_time_factor", 1.0, "simulated s per wall s: 1 real time, > 1 faster", 0.01, 1e3),
    Param(
        "telemetry_rate_hz",
        0.0,
        "load-cell telemetry rate of the simulated drivers (Hz); 0: the sim config's",
        0.0,
        10000.0,
    ),
    Param(
        "clock_lag_limit_s",
        0.05,
        "at a real-time factor <= 1, the simulated clock this far (wall s) behind the wall"
        " clock is a lag: diagnostics ERROR, /sim_rig/state lagging; a trial during which it"
        " lasts over a second, or time is given up, is invalid",
        0.001,
        10.0,
    ),
)
#: Wall period (s) of ``/sim_rig/state``; ``/diagnostics`` goes out every second.
STATE_PERIOD_S = 0.25
#: Time given up within this window (wall s) keeps the rig's state and diagnostics lagging.
LAG_WINDOW_S = 10.0

#: tendon-list parameters: the injector's method and what the fault does
TENDON_FAULTS = {
    "fault_broken_tendons": ("break_tendon", "tendons broken: tension zero, motor runs free"),
    "fault_frozen_load_cells": ("freeze_load_cell", "load cells frozen at their reading"),
    "fault_silent_tendons": ("silence", "tendons whose telemetry stops (drivers run on)"),
}
NONE: dict[str, Any] = {
    **{name: [] for name in TENDON_FAULTS},
    "fault_drop_probability": 0.0,
    "fault_bus_off": False,
    "fault_external_wrench": [0.0] * 6,
}
TYPES = {
    **{name: Parameter.Type.STRING_ARRAY for name in TENDON_FAULTS},
    "fault_drop_probability": Parameter.Type.DOUBLE,
    "fault_bus_off": Parameter.Type.BOOL,
    "fault_external_wrench": Parameter.Type.DOUBLE_ARRAY,
}


#: The fault parameters as a table (for the params-file check; declared below).
FAULT_PARAMS = (
    *(Param(name, [""], what, read_only=False) for name, (_, what) in TENDON_FAULTS.items()),
    Param("fault_drop_probability", 0.0, "telemetry drop probability", 0.0, 1.0, read_only=False),
    Param("fault_bus_off", False, "the drivers go bus-off", read_only=False),
    Param("fault_external_wrench", [0.0] * 6, "external load on the object", read_only=False),
)


def default_rig_id() -> str:
    """``sim-<hostname>-<pid>``: unique per process on this host."""
    return f"sim-{socket.gethostname()}-{os.getpid()}"


class SimFaultsNode(Node):
    """Node ``sim_rig``: applies fault parameters to ``faults`` as they are set.

    Parameters
    ----------
    faults : FaultInjector
        The simulated rig's injector.
    **kwargs
        Passed to ``rclpy.node.Node`` (``parameter_overrides``, ``context``).

    Raises
    ------
    ValueError
        If a fault parameter given at start names an unknown tendon or is malformed.
    """

    def __init__(self, faults: FaultInjector | None = None, **kwargs) -> None:
        super().__init__("sim_rig", **kwargs)
        #: the rig's build settings (:data:`SETTINGS`), as given
        self.settings = rc.declare(self, SETTINGS)
        self.faults: FaultInjector | None = None
        #: the rig's time (epoch-based s, as its stamps) of the last fault change, once the
        #: rig's clock is watched; ``None`` before any change
        self.faults_changed_s: float | None = None
        self._now_s: Callable[[], float] | None = None
        self.pub_state = None
        self.rig_id = (
            self.declare_parameter(
                "rig_id",
                default_rig_id(),
                ParameterDescriptor(
                    description="identity of this rig, given to tension_controller and "
                    "jr3_node (default sim-<hostname>-<pid>, unique per process; '' the same)",
                    read_only=True,
                ),
            ).value
            or default_rig_id()
        )
        if faults is not None:
            self.attach(faults)

    def attach(self, faults: FaultInjector) -> None:
        """Take the built rig's fault injector: declare the fault parameters, check and
        apply those given at start (ValueError naming an unknown tendon)."""
        self.faults = faults
        names = ", ".join(faults.tendon_names)
        clear = f"cleared only by {self.get_fully_qualified_name()}/clear_faults"
        for name, (_, what) in TENDON_FAULTS.items():
            self.declare_parameter(
                name,
                Parameter.Type.STRING_ARRAY,
                ParameterDescriptor(
                    description=f"{what}; [] or [''] = none",
                    additional_constraints=f"tendons of this rig: {names}; {clear}",
                ),
            )
        self.declare_parameter(
            "fault_drop_probability",
            0.0,
            ParameterDescriptor(
                description="probability that a telemetry frame is dropped",
                floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1.0)],
            ),
        )
        self.declare_parameter(
            "fault_bus_off",
            False,
            ParameterDescriptor(
                description="the drivers go bus-off (no telemetry, commands unheard)",
                additional_constraints=f"true until {clear}",
            ),
        )
        self.declare_parameter(
            "fault_external_wrench",
            [0.0] * 6,
            ParameterDescriptor(
                description="external load on the object [fx, fy, fz] N, [tx, ty, tz] N·m; "
                "beyond the JR3 full scale it saturates the sensor",
                additional_constraints="6 finite numbers",
            ),
        )
        self.add_pre_set_parameters_callback(self._normalize)
        self.applied: dict[str, Any] = dict(NONE)
        start = self._normalize([self.get_parameter_or(name) for name in NONE])
        problem = self._check(start)
        if problem:
            raise ValueError(f"sim_rig parameters: {problem}")
        self._apply(start)
        self.set_parameters(start)  # the normalized values ([] for none)
        self._clearing = False
        self.add_on_set_parameters_callback(self._on_params)
        self.create_service(Trigger, "~/clear_faults", self._on_clear)

    @staticmethod
    def _normalize(params: list[Parameter]) -> list[Parameter]:
        """What ``ros2 param set`` sends, in the declared types: an empty list of any type
        or ``['']`` is no tendon, integers are doubles where doubles are declared."""
        out = []
        for p in params:
            t, v = p.type_, p.value
            if p.name in TENDON_FAULTS and (
                t is Parameter.Type.NOT_SET or (t.name.endswith("_ARRAY") and len(v) == 0)
            ):
                p = Parameter(p.name, Parameter.Type.STRING_ARRAY, [])
            elif p.name in TENDON_FAULTS and t is Parameter.Type.STRING_ARRAY:
                kept = dict.fromkeys(s.strip() for s in v if s.strip())
                p = Parameter(p.name, t, list(kept))
            elif p.name == "fault_drop_probability" and t is Parameter.Type.INTEGER:
                p = Parameter(p.name, Parameter.Type.DOUBLE, float(v))
            elif p.name == "fault_external_wrench" and t is Parameter.Type.INTEGER_ARRAY:
                p = Parameter(p.name, Parameter.Type.DOUBLE_ARRAY, [float(x) for x in v])
            out.append(p)
        return out

    def _check(self, params: Sequence[Parameter]) -> str | None:
        """Why ``params`` cannot be applied (None: they can). Nothing is applied here."""
        clear = f"{self.get_fully_qualified_name()}/clear_faults"
        for p in params:
            if p.name not in NONE or p.type_ is not TYPES[p.name]:
                continue  # other parameters; wrong types are refused by rclpy, ranges too
            if p.name in TENDON_FAULTS:
                unknown = [t for t in p.value if t not in self.faults.tendon_names]
                if unknown:
                    return (
                        f"{p.name}: unknown tendon {', '.join(map(repr, unknown))}; the "
                        f"rig's tendons are {', '.join(self.faults.tendon_names)}"
                    )
                removed = [t for t in self.applied[p.name] if t not in p.value]
                if removed:
                    return (
                        f"{p.name}: {', '.join(removed)} cannot be taken out: injected faults "
                        f"stay until {clear}, which clears every fault (and mends broken "
                        "tendons)"
                    )
            elif p.name == "fault_bus_off" and self.applied["fault_bus_off"] and not p.value:
                return f"fault_bus_off cannot be set back to false: call {clear}"
            elif p.name == "fault_external_wrench" and (
                len(p.value) != 6 or not all(math.isfinite(x) for x in p.value)
            ):
                return (
                    f"fault_external_wrench must be 6 finite numbers [fx, fy, fz, tx, ty, tz] "
                    f"(N, N·m), got {list(p.value)}"
                )
        return None

    def _apply(self, params: Sequence[Parameter]) -> None:
        before = dict(self.applied)
        self._apply_each(params)
        if self.applied != before:
            self._changed()

    def _changed(self) -> None:
        """The faults changed: when, on the rig's clock, published at once (not at the next
        state period), so the bag holds the moment a fault campaign counts from."""
        if self._now_s is None:  # the faults given at start: no clock watched yet
            return
        self.faults_changed_s = round(self._now_s(), 6)
        if self.pub_state is not None:
            self.publish_state()

    def _apply_each(self, params: Sequence[Parameter]) -> None:
        f = self.faults
        for p in params:
            if p.name not in NONE:
                continue
            old, new = self.applied[p.name], p.value
            if p.name in TENDON_FAULTS:
                method = getattr(f, TENDON_FAULTS[p.name][0])
                for tendon in new:
                    if tendon not in old:
                        method(tendon)
                        self.get_logger().warning(f"fault injected: {p.name} += {tendon}")
                new = list(new)
            elif p.name == "fault_bus_off":
                if new and not old:
                    f.bus_off()
                    self.get_logger().warning("fault injected: bus off")
            elif p.name == "fault_drop_probability":
                if new != old:
                    f.set_drop_probability(new)
                    self.get_logger().warning(f"fault: telemetry drop probability {new}")
            else:
                new = [float(x) for x in new]
                if new != old:
                    f.apply_external_wrench(new)
                    self.get_logger().warning(f"fault: external wrench {new} N, N·m")
            self.applied[p.name] = new

    # -- the simulated clock against the wall clock ------------------------------------------
    def watch_clock(
        self, pace: Callable[[], dict | None], now_s: Callable[[], float] | None = None
    ) -> None:
        """Publish ``pace()`` (:meth:`SimRig.clock_pace`) on ``/sim_rig/state`` (String, JSON,
        latched, every :data:`STATE_PERIOD_S` wall s, and at once when a fault changes, with
        ``faults_changed_s`` from ``now_s``, the rig's time) and in ``/diagnostics`` (1 s).

        At a real-time factor <= 1, a simulated clock more than ``clock_lag_limit_s`` behind
        the wall clock is a lag (``lagging``: the machine did not keep up; the experiment node
        marks a trial that ran through it invalid). Faster than real time the factor is an
        upper bound: the rig runs as fast as the machine lets it, every stamp and limit is
        on the simulated clock, and the achieved factor is reported."""
        self._pace = pace
        self._now_s = now_s
        self._lag_window: deque[tuple[float, float]] = deque()
        self._state: dict[str, Any] | None = None
        self.pub_state = self.create_publisher(String, "/sim_rig/state", rc.LATCHED_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", rc.DIAGNOSTICS_QOS)
        steady = Clock(clock_type=ClockType.STEADY_TIME)  # the wall clock it is compared with
        self.create_timer(STATE_PERIOD_S, self.publish_state, clock=steady)
        self.create_timer(1.0, self.publish_diagnostics, clock=steady)

    def clock_state(self) -> dict[str, Any]:
        """The state of ``/sim_rig/state`` (see :meth:`watch_clock`): the pace, and
        ``lagging`` (at a real-time factor <= 1) while the simulated clock is more than
        ``clock_lag_limit_s`` behind, or when the rig gave time up within the last
        :data:`LAG_WINDOW_S`."""
        pace = self._pace() or {}
        limit = float(self.settings["clock_lag_limit_s"])
        factor = pace.get("real_time_factor", math.inf)
        now = time.monotonic()
        given_up = pace.get("given_up_s", 0.0)
        w = self._lag_window
        w.append((now, given_up))
        while w and w[0][0] < now - LAG_WINDOW_S:
            w.popleft()
        recent = given_up - w[0][1]
        return {
            "rig_id": self.rig_id,
            **{k: round(v, 6) for k, v in pace.items()},
            "recent_given_up_s": round(recent, 6),
            "clock_lag_limit_s": limit,
            "lagging": factor <= 1.0 and (pace.get("behind_s", 0.0) > limit or recent > 0),
            "faults": self.active(),
            "faults_changed_s": self.faults_changed_s,
        }

    def publish_state(self) -> None:
        self._state = self.clock_state()
        self.pub_state.publish(String(data=json.dumps(self._state)))

    def publish_diagnostics(self) -> None:
        """The last ``/sim_rig/state`` (at most :data:`STATE_PERIOD_S` old) as a status."""
        st = self._state or self.clock_state()
        factor = st.get("real_time_factor")
        if factor is None:
            level, text = DiagnosticStatus.OK, "stepped by its owner (no wall-clock pace)"
        elif st["lagging"]:
            level = DiagnosticStatus.ERROR
            text = (
                f"the simulated clock is {st['behind_s'] * 1e3:.0f} ms behind the wall clock"
                f" (limit {st['clock_lag_limit_s'] * 1e3:.0f} ms), and gave up"
                f" {st['recent_given_up_s']:.3f} s in the last {LAG_WINDOW_S:.0f} s: the"
                f" machine does not keep up with real-time factor {factor:g}; a trial that"
                " runs through it is invalid"
            )
        elif factor > 1.0:
            level = DiagnosticStatus.OK
            text = (
                f"x{st['achieved_factor']:.2f} of the requested x{factor:g} (faster than real"
                " time the factor is an upper bound)"
            )
        else:
            level = DiagnosticStatus.OK
            text = (
                f"{st['behind_s'] * 1e3:.0f} ms behind the wall clock (limit"
                f" {st['clock_lag_limit_s'] * 1e3:.0f} ms); {st['given_up_s']:.3f} s given up"
                f" since ready; the physics waited {st.get('host_wait_s', 0.0):.3f} s for the"
                " host's driver to read its frames"
            )
        values = {k: v for k, v in st.items() if k not in ("rig_id", "faults")}
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [rc.diag_status("sim_rig: clock", level, text, self.rig_id, values)]
        self.pub_diag.publish(msg)

    def _on_params(self, params: list[Parameter]) -> SetParametersResult:
        if self._clearing:  # the reset of clear_faults: the injector is clear already
            return SetParametersResult(successful=True)
        problem = self._check(params)
        if problem:
            return SetParametersResult(successful=False, reason=problem)
        self._apply(params)
        return SetParametersResult(successful=True)

    def active(self) -> list[str]:
        """The injected faults, as ``parameter=value`` (nothing: no fault)."""
        return [f"{k}={v}" for k, v in self.applied.items() if v != NONE[k]]

    def _on_clear(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        active = self.active()
        self.faults.clear()
        self.applied = dict(NONE)
        self._clearing = True
        try:
            self.set_parameters([Parameter(k, TYPES[k], v) for k, v in NONE.items()])
        finally:
            self._clearing = False
        if active:
            self._changed()
        self.get_logger().info(f"faults cleared: {', '.join(active) or 'none injected'}")
        res.success = True
        res.message = (
            f"cleared: {'; '.join(active) or 'no fault was injected'} (a fault the tension "
            "controller latched stays until /tension_controller/clear_fault)"
        )
        return res
