"""The simulated rig's faults as ROS parameters: what the ``sim_rig`` node
(:class:`~tendon_grasp_ros.nodes.sim_rig.SimRigNode`) declares of its rig's fault injector.

Every fault parameter is read-write and applied to the rig at once:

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
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from tendon_grasp_ros.hardware.sim.faults import FaultInjector
from tendon_grasp_ros.nodes.params import SIM_RIG_FAULTS

_WHAT = {p.name: p.description for p in SIM_RIG_FAULTS}
#: tendon-list parameters: the injector's method and what the fault does
TENDON_FAULTS = {
    name: (method, _WHAT[name])
    for name, method in (
        ("fault_broken_tendons", "break_tendon"),
        ("fault_frozen_load_cells", "freeze_load_cell"),
        ("fault_silent_tendons", "silence"),
    )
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


class FaultParameters:
    """The fault parameters of an rclpy node (a mixin: ``class SimRigNode(FaultParameters,
    Node)``): :meth:`attach` declares them for a rig's :class:`FaultInjector`, checks and
    applies those given at start; set later, each is checked and applied at once;
    ``~/clear_faults`` clears them all. :meth:`_changed` is called whenever the applied
    faults change (the node overrides it)."""

    faults: FaultInjector | None = None
    #: the faults applied (parameter -> value; :data:`NONE`: no fault)
    applied: dict[str, Any]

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
        """The applied faults changed (the node's hook)."""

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
