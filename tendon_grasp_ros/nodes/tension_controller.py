"""tension_controller: the 100 Hz PI tension loop of the motor array over CAN.

Topics: sub ``/tendons/setpoint`` (JointState, effort = N); pub ``/tendons/tension``
(JointState, effort = N, stamp = telemetry time), ``/tendons/motor_command`` (JointState,
effort = A), ``/tendons/controller_state`` (Float64MultiArray, rows STATE_FIELDS x tendons),
``/diagnostics``, ``/tension_controller/state`` (String, JSON, latched: rig id, enabled, fault,
achieved loop rate, lifecycle state; sent at once on every change and each diagnostics
period). Services: ``~/enable`` (SetBool), ``~/release``, ``~/emergency_stop``,
``~/clear_fault``.

Only an authorised source commands the motors: ``~/enable`` opens a set-point *session* and
answers with its token (``enabled: session session-<16 hex digits> ...``); the controller
follows only set-points whose ``header.frame_id`` is that token. A replayed bag (its
set-points carry an ended session's token), ``ros2 topic pub`` without the token, or a
second experiment are refused and counted (``refused_setpoints`` in ``~/state``). The
session ends at ``~/release`` (the trial's end), at a disable, at any fault, and after
``session_timeout_s`` with no set-point of it; the tendons then hold the pretension, the
motors still enabled (taut), until a new ``~/enable``. An operator commands by hand the
same way: call ``~/enable``, then publish with its token as the frame_id.

A latched fault (an e-stop, a driver trip) is sticky: it is kept by the node across every
lifecycle transition (cleanup, configure, activate) and an e-stop while unconfigured latches
too; only ``~/clear_fault`` releases it.

A managed (lifecycle) node, as ROS 2 hardware drivers are: *configure* checks the parameters
against the rig's limits and opens the CAN bus, *activate* starts the 100 Hz loop and its
streams (the motors still wait for ``~/enable``), *deactivate* zeroes and disables every
motor and stops the loop (no command goes out), *cleanup* closes the bus, and *shutdown*
from any state zeroes the motors first. With ``autostart`` (the default) the node configures
and activates itself at start; with ``-p autostart:=false`` it waits, unconfigured, for
``ros2 lifecycle set /tension_controller configure`` (or a manager). The e-stop service and
topic act in every state.
"""

from __future__ import annotations

import contextlib
import json
import threading
from dataclasses import replace

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty, Float64MultiArray, String
from std_srvs.srv import SetBool, Trigger

from tendon_grasp_ros.control import (
    FixedRateLoop,
    PiConfig,
    PiController,
    SetpointRefused,
    TensionLoop,
    loop_clock_of,
)
from tendon_grasp_ros.hardware import DriverError, DriverFaultError, make_motor_array
from tendon_grasp_ros.nodes import ros_common as rc
from tendon_grasp_ros.nodes.managed import ManagedDeviceNode
from tendon_grasp_ros.nodes.params import TENSION_CONTROLLER_PARAMS as PARAMS

#: How often the controller looks for other set-point publishers on the graph (s).
SETPOINT_GRAPH_PERIOD_S = 0.5
#: At shutdown, how long (s) the zero command waits to reach its subscribers.
ZERO_ACK_WAIT_S = 0.2
STATE_FIELDS = ("setpoint_n", "error_n", "integral_a", "output_a", "saturated")


class TensionControllerNode(ManagedDeviceNode):
    """PI tension control of every tendon; the loop runs on its own thread while active."""

    def __init__(
        self,
        *,
        loop_class: type = FixedRateLoop,
        driver_options: dict | None = None,
        **kwargs,
    ) -> None:
        """``loop_class``: the loop runner (a :class:`~tendon_grasp_ros.control.SteppedLoop`
        when a lockstep engine steps the node); ``driver_options``: for the motor array (the
        lockstep engine runs it without receive and watchdog threads, and polls it)."""
        super().__init__("tension_controller", **kwargs)
        self.array = self.loop = self.runner = self.clock = None
        #: the latched fault, held by the node across lifecycle transitions (None: none)
        self.latched: str | None = None
        try:
            self._setup(loop_class, driver_options)
        except BaseException:
            self.destroy_node()  # a refused parameter: nothing of this node is left
            raise

    def _setup(self, loop_class: type, driver_options: dict | None) -> None:
        p = self.p = rc.declare(self, PARAMS)
        self._loop_class, self._driver_options = loop_class, dict(driver_options or {})
        self.names: tuple[str, ...] = ()
        self.lifecycle = "unconfigured"
        self.configure_error: Exception | None = None
        self.last_stamp_s = -np.inf
        self.pub_t = self.create_publisher(JointState, "/tendons/tension", rc.STREAM_QOS)
        self.published = rc.PublishedCounts(("/tendons/tension", "/tendons/motor_command"))
        self.pub_cmd = self.create_publisher(JointState, "/tendons/motor_command", rc.STREAM_QOS)
        self.pub_state = self.create_publisher(
            Float64MultiArray, "/tendons/controller_state", rc.STREAM_QOS
        )
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", rc.DIAGNOSTICS_QOS)
        self.create_subscription(
            JointState, "/tendons/setpoint", self.on_setpoint, rc.SETPOINT_QOS
        )
        self.pub_status = self.create_publisher(String, "~/state", rc.LATCHED_QOS)
        self._status_lock = threading.Lock()
        self._status_key: tuple | None = None
        self.setpoint_publishers: list[str] = []
        self.create_timer(SETPOINT_GRAPH_PERIOD_S, self._check_setpoint_publishers)
        # KEEP_ALL: a burst of requests is answered, none dropped
        qos = dict(qos_profile=rc.SERVICE_QOS)
        self.create_service(SetBool, "~/enable", self.on_enable, **qos)
        self.create_service(Trigger, "~/release", self.on_release, **qos)
        self.create_service(Trigger, "~/emergency_stop", self.on_emergency_stop, **qos)
        self.create_service(Trigger, "~/clear_fault", self.on_clear_fault, **qos)
        # any node or button: motors to zero and the fault latched within this callback
        self.create_subscription(
            Empty, rc.ESTOP_TOPIC, lambda _msg: self.emergency_stop(), rc.ESTOP_QOS
        )
        self.create_timer(p["diagnostics_period_s"], self.publish_diagnostics)
        self.add_on_set_parameters_callback(self._on_params)
        self._autostarting = bool(p["autostart"])
        if p["autostart"]:
            rc.configure_and_activate(self)  # refused: the node destroyed, the error raised
            self._autostarting = False
        else:
            self.publish_status()
            self.get_logger().info(
                "unconfigured: waiting for the lifecycle transitions (configure, activate)"
            )

    # -- lifecycle ---------------------------------------------------------------------------
    def _configure(self) -> None:
        p = self.p
        rc.raise_process_priority(p, "tension_controller", rc.std_logger(self))
        if p["thread_priority"] and not p["process_priority"]:
            self.get_logger().warning(
                f"thread_priority {p['thread_priority']} with process_priority 0: the loop"
                " waits for Python's lock whenever a thread of normal priority holding it is"
                " preempted, and those threads starve beside busy processes; set"
                " process_priority too (e.g. 10)"
            )
        names = [n for n in p["tendon_names"] if n]
        chans = [c for c in p["motor_channels"] if c >= 0]
        cfg = rc.rig_config(p["rig_config"], names, chans, p["can_interface"], p["can_channel"])
        if p["telemetry_timeout_s"] > 0:
            cfg = replace(
                cfg, motor=replace(cfg.motor, telemetry_timeout_s=p["telemetry_timeout_s"])
            )
        # checked against the rig's absolute limits before any motor is touched
        pi_config = PiConfig.from_flat(self._values(), limits=cfg.limits)
        options = dict(self._driver_options, receive_priority=p["thread_priority"])
        self.array = make_motor_array(p["driver"], cfg, rc.std_logger(self), **options)
        self.names = self.array.tendon_names
        self.array.on_trip = self._publish_trip
        if self.latched is not None:  # a fault latched before: it stays until clear_fault
            self.array.trip(self.latched)
        self.loop = TensionLoop(
            self.array,
            PiController(len(self.names), pi_config),
            stale_telemetry_s=p["stale_telemetry_s"],
            setpoint_timeout_s=p["setpoint_timeout_s"],
            session_timeout_s=p["session_timeout_s"],
            logger=rc.std_logger(self),
        )
        self.clock = loop_clock_of(self.array.clock, p["spin_margin_s"])
        self.runner = self._loop_class(
            self._tick,
            p["rate_hz"],
            self.clock,
            "tension-loop",
            rc.std_logger(self),
            priority=p["thread_priority"],
        )

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start the control loop and its streams; the motors stay disabled until enabled."""
        self.runner.start()
        self._became("active")
        self.get_logger().info(
            f"controlling {len(self.names)} tendons at {self.p['rate_hz']} Hz "
            f"({self.p['driver']} driver); disabled until ~/enable"
        )
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Every motor to zero and disabled, then the loop stopped: no command goes out."""
        self._zero()
        self.runner.stop()
        self._became("inactive")
        return super().on_deactivate(state)

    def _zero(self) -> None:
        """Disable the loop (currents to zero, drivers disabled) and say so at once."""
        if self.loop is None:
            return
        try:
            self.loop.disable()
        except DriverError as err:  # the bus is gone: the drivers' heartbeat stops them
            self.get_logger().error(f"could not disable the motors: {err}")
        self._publish_zero()

    def _release(self) -> None:
        """Motors to zero first (the zero command published and, for a short while, waited
        on until its subscribers have it), then the loop stopped and the bus closed."""
        if self.loop is not None and self.loop.enabled:
            self._zero()
            # (a context already gone: the zero went out or not; the drivers stop anyway)
            with contextlib.suppress(Exception):
                self.pub_cmd.wait_for_all_acked(Duration(seconds=ZERO_ACK_WAIT_S))
        if self.runner is not None:
            self.runner.stop()
        if self.array is not None:
            self.latched = self.array.fault or self.latched  # kept across the cleanup
            self.array.close()  # zero current, disable, close the bus
        self.array = self.loop = self.runner = None

    def _became(self, label: str) -> None:
        self.lifecycle = label
        self.publish_status()

    def _values(self) -> dict:
        """The PI parameters as they are now (a flat dict of PiConfig's fields)."""
        return {n: self.get_parameter(n).value for n in self.p}

    def _tick(self, now_s: float, dt_s: float) -> None:
        if not self.context.ok():  # shutting down: the loop stops next
            return
        s = self.loop.tick(now_s, dt_s)
        if s.stamp_s > self.last_stamp_s:  # new telemetry only: stamps strictly increase
            self.last_stamp_s = s.stamp_s
            t = self.clock.epoch_offset_s + s.stamp_s
            self.pub_t.publish(rc.joint_state_cdr(self.names, s.tension_n, t))
            self.published.add("/tendons/tension", t)
        t = self.clock.epoch_offset_s + now_s
        self.pub_cmd.publish(rc.joint_state_cdr(self.names, s.current_a, t))
        self.published.add("/tendons/motor_command", t)
        rows = np.vstack([s.setpoint_n, s.error_n, s.integral_a, s.current_a, s.saturated])
        self.pub_state.publish(rc.state_array_cdr(rows, STATE_FIELDS, self.names))
        if (s.enabled, s.fault, self.loop.session is not None) != self._status_key:
            self.publish_status()

    def status(self) -> dict:
        """The controller's condition as published on ``~/state``."""
        loop, runner = self.loop, self.runner
        return {
            "node": self.get_fully_qualified_name(),
            "rig_id": self.p["rig_id"],
            "lifecycle": self.lifecycle,
            "enabled": loop.enabled if loop is not None else False,
            "fault": loop.fault if loop is not None else self.latched,
            "session_open": loop is not None and loop.session is not None,
            "refused_setpoints": loop.refused_setpoints if loop is not None else 0,
            "rate_hz": self.p["rate_hz"],
            "achieved_rate_hz": (
                rc.achieved_rate_hz(runner.timing.snapshot()) if runner is not None else None
            ),
            "setpoint_publishers": list(self.setpoint_publishers),
            "realtime": runner is not None and runner.realtime,
            "published": self.published.snapshot(),
            "limits": self.limits_in_force(),
        }

    def limits_in_force(self) -> dict | None:
        """Every limit and watchdog that protects the rig as it is set now, beside the rig's
        absolute limits and the file they came from (None while unconfigured). Each value
        was checked against those absolute limits when it was set."""
        loop = self.loop
        if loop is None:
            return None
        c, cfg = loop.controller.config, self.array.config
        lim = loop.controller.limits
        return {
            "tension_ceiling_n": loop.controller.clip_setpoints(
                np.full(len(self.names), np.finfo(float).max)
            ).tolist(),
            "pretension_n": c.pretension_n,
            "output_min_a": c.output_min_a,
            "output_max_a": c.output_max_a,
            "max_output_step_a": c.max_output_step_a,
            "driver_current_limit_a": min(cfg.motor.current_limit_a, lim.current_limit_a),
            "stale_telemetry_s": loop.stale_telemetry_s,
            "telemetry_timeout_s": cfg.motor.telemetry_timeout_s,
            "heartbeat_period_s": cfg.motor.heartbeat_period_s,
            "setpoint_timeout_s": loop.setpoint_timeout_s,
            "session_timeout_s": loop.session_timeout_s,
            "absolute": {
                "tension_ceiling_n": lim.tension_ceiling_n,
                "current_limit_a": lim.current_limit_a,
                "drivers_can_push": lim.drivers_can_push,
            },
            "absolute_from": str(lim.source),
            "operating_from": f"{self.get_fully_qualified_name()} parameters, {cfg.source}",
        }

    def publish_status(self) -> None:
        """Publish :meth:`status` on ``~/state`` (latched): at once on a change of enable or
        fault, and every diagnostics period."""
        with self._status_lock:
            st = self.status()
            self._status_key = (st["enabled"], st["fault"], st["session_open"])
            self.pub_status.publish(String(data=json.dumps(st)))

    def _check_setpoint_publishers(self) -> None:
        """More than one node publishing set-points is a second experiment (or a second
        rig's) on this graph: warn, and with ``exclusive_setpoints`` refuse them all."""
        infos = self.get_publishers_info_by_topic("/tendons/setpoint")
        names = sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos)
        if names != self.setpoint_publishers:
            self.setpoint_publishers = names
            self.publish_status()
        if len(names) > 1:
            action = "refused" if self.p["exclusive_setpoints"] else "mixed"
            self.get_logger().warning(
                f"{len(names)} nodes publish /tendons/setpoint ({', '.join(names)}): set-points"
                f" {action}; stop all but one",
                throttle_duration_sec=5.0,
            )

    def on_setpoint(self, msg: JointState) -> None:
        """Take a set-point message (the subscription's callback)."""
        if self.lifecycle != "active":
            return
        if self.p["exclusive_setpoints"] and len(self.setpoint_publishers) > 1:
            return
        if len(msg.effort) != len(msg.name):
            self.get_logger().warning(
                f"set-point ignored: {len(msg.name)} names but "
                f"{len(msg.effort)} efforts; give one tension (N) per name",
                throttle_duration_sec=1.0,
            )
            return
        try:
            self.loop.set_setpoints(
                dict(zip(msg.name, msg.effort)), self.clock.now_s(), msg.header.frame_id
            )
        except SetpointRefused as err:
            # (a disabled controller drives nothing, and the ended session's last messages
            # are still in flight: nothing to say)
            if self.loop.enabled and not err.late:
                self.get_logger().warning(str(err), throttle_duration_sec=5.0)
        except ValueError as err:
            self.get_logger().warning(f"set-point ignored: {err}", throttle_duration_sec=1.0)

    def on_enable(self, req: SetBool.Request, res: SetBool.Response) -> SetBool.Response:
        if self.lifecycle != "active":
            if not req.data:
                res.success, res.message = True, f"disabled ({self.lifecycle}: no motor driven)"
                return res
            me = self.get_fully_qualified_name()
            step = "configure" if self.loop is None else "activate"
            res.success = False
            res.message = (
                f"enable refused: the controller is {self.lifecycle}; activate it first"
                f" (ros2 lifecycle set {me} {step})"
            )
            return res
        try:
            if req.data:
                token = self.loop.enable(self.clock.now_s())
                res.message = (
                    f"enabled: session {token}; set-points are followed only with"
                    f" header.frame_id '{token}', until ~/release, a disable, a fault or"
                    f" {self.loop.session_timeout_s} s without one"
                )
            else:
                self.loop.disable()
                res.message = "disabled"
            res.success = True
        except DriverFaultError:
            res.success, res.message = False, self.enable_refused()
        except DriverError as err:
            res.success, res.message = False, str(err)
        return res

    def enable_refused(self) -> str:
        """Why ``~/enable`` is refused while a fault is latched, and the services that
        clear it (the driver's own message names its Python methods)."""
        me = self.get_fully_qualified_name()
        return (
            f"enable refused: motor array tripped: {self.loop.fault}; motors are at zero. Fix"
            f" the cause, then call {me}/clear_fault and {me}/enable"
        )

    def emergency_stop(self) -> None:
        """Motors to zero and the fault latched (its zero command published at once, see
        :meth:`_publish_trip`). In every lifecycle state: unconfigured, no motor is driven
        and the node latches it, so the next configure comes up tripped."""
        if self.loop is None:
            if self.latched is None:
                self.latched = "emergency stop requested"
                self.publish_status()
            return
        self.loop.emergency_stop()

    def _publish_trip(self, reason: str) -> None:
        """A fault just latched (an e-stop, or a fault the driver found in any of its
        threads): the zero command it sent is published at once, not at the next control
        period, so the record shows when the motors were stopped. The node keeps the fault
        too, across lifecycle transitions, until ``~/clear_fault``."""
        self.latched = self.latched or reason
        if self.clock is not None:  # (tripped while being configured: no record yet)
            self._publish_zero()

    def _publish_zero(self) -> None:
        """The zero motor command, stamped now, published at once."""
        t = self.clock.epoch_offset_s + self.clock.now_s()
        self.pub_cmd.publish(rc.joint_state_cdr(self.names, np.zeros(len(self.names)), t))
        self.published.add("/tendons/motor_command", t)

    def on_release(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        """End the set-point session: the tendons hold the pretension, still enabled."""
        token = self.loop.release() if self.loop is not None else None
        res.success = True
        res.message = (
            f"released {token}: the tendons hold the pretension; a new ~/enable opens a session"
            if token
            else "no set-point session was open"
        )
        return res

    def on_emergency_stop(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        self.emergency_stop()
        if self.loop is None:
            res.success = True
            res.message = f"emergency stop: {self.lifecycle}, no motor driven, fault latched"
        else:
            res.success, res.message = True, "emergency stop: motors at zero, fault latched"
        return res

    def on_clear_fault(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        fault = self.loop.clear_fault() if self.loop is not None else None
        still = self.loop.fault if self.loop is not None else None
        if still is not None:  # the safe state is not confirmed: the bus refuses its frames
            res.success = False
            res.message = (
                f"not cleared: {still}; the motors' zero commands have not all gone out (the"
                " CAN bus refuses them): fix the bus, then call clear_fault again"
            )
            self.publish_status()
            return res
        fault, self.latched = fault or self.latched, None
        res.success, res.message = True, f"cleared: {fault}" if fault else "no fault latched"
        self.publish_status()
        return res

    def _on_params(self, params: list) -> SetParametersResult:
        if self.loop is None:  # checked against the rig's limits at configure
            return SetParametersResult(successful=True)
        values = {
            **self.loop.controller.config.flat(),
            "setpoint_timeout_s": self.loop.setpoint_timeout_s,
        } | {q.name: q.value for q in params}
        try:
            config = PiConfig.from_flat(values, limits=self.loop.controller.limits)
            self.loop.configure(config, values["setpoint_timeout_s"])
        except (ValueError, TypeError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def publish_diagnostics(self) -> None:
        if self.loop is None:  # nothing to tell but the state
            self.publish_status()
            return
        msg = rc.controller_diagnostics(self.runner.timing.snapshot(), self.loop)
        # the loop clock's time: the same base as every data stamp, simulated or not
        msg.header.stamp = rc.stamp(self.clock.epoch_offset_s + self.clock.now_s())
        self.pub_diag.publish(msg)
        self.publish_status()

    def destroy_node(self) -> None:
        self._release()  # loop stopped, zero current, disable, close the bus
        rc.destroy_lifecycle_node(self, super().destroy_node)


def main(args: list[str] | None = None) -> None:
    rc.spin_node(TensionControllerNode, args)


if __name__ == "__main__":
    main()
