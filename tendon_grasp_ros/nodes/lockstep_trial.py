"""A whole grasp trial on the simulated rig in one process, stepped in lockstep.

The rig's physics and motor firmware, the ``tension_controller`` and ``jr3_node`` (the same
node classes, with ``lockstep``: the real MotorArray and JR3 drivers, CAN frames on the
python-can virtual bus, the same PI loop and messages), the plan walker of the experiment
node and its recorder take turns on one thread:

* every physics step the firmware takes the CAN frames sent since, then the physics and
  firmware advance (telemetry frames go out when due);
* every control period the plan walker issues its set-points, the motor array takes the
  telemetry waiting on the bus, the controller ticks (command frames go out), and the JR3
  is read at its own rate; heartbeats and diagnostics keep their periods.

No DDS hop and no thread: the simulated time runs as fast as the machine computes it, and
a run is deterministic for a seed. Each message the nodes publish is recorded as it is
published, serialized to the CDR bytes DDS would carry, stamped with the simulated time,
into the same rosbag2 bag the experiment node writes; the bag is analysed the same way.
Nothing goes out over DDS: to watch a trial with ``ros2 topic``, run it with the nodes.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import math
import os
import signal
import threading
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

from tendon_grasp_ros.bag.cdr import header_stamp_s, joint_state_values, wrench_stamped_values
from tendon_grasp_ros.common.ros_env import ros_environment
from tendon_grasp_ros.control import SteppedLoop
from tendon_grasp_ros.design.study import evaluate_design
from tendon_grasp_ros.experiment.request import TrialFailed, TrialRequest
from tendon_grasp_ros.experiment.trial_session import TrialSession
from tendon_grasp_ros.nodes import ros_common as rc
from tendon_grasp_ros.nodes.experiment_node import (
    PREFLIGHT,
    RATE_HZ,
    STREAMS,
    TAIL_S,
    recorded_qos,
    theory_topics,
    tick_messages,
)
from tendon_grasp_ros.nodes.jr3_node import Jr3Node
from tendon_grasp_ros.nodes.lockstep_preflight import SteppedPreflight
from tendon_grasp_ros.nodes.measured_set_msgs import measured_updates
from tendon_grasp_ros.nodes.params import FRAME_ID, MARKER_SCALE_M_PER_N
from tendon_grasp_ros.nodes.sim_rig import RigOptions, build_rig
from tendon_grasp_ros.nodes.tension_controller import TensionControllerNode
from tendon_grasp_ros.nodes.theory_node import prediction_messages

#: Simulated bound on the first telemetry after start-up (s).
TELEMETRY_WAIT_S = 1.0
#: The rig identity of a lockstep trial's nodes.
LOCKSTEP_RIG_ID = "lockstep"


class _Tap:
    """A publisher stand-in: each message goes to ``sink`` (the recorder) instead of DDS."""

    __slots__ = ("pub", "sink", "topic")

    def __init__(self, pub, topic: str, sink: Callable[[str, Any], None]) -> None:
        self.pub, self.topic, self.sink = pub, topic, sink

    def publish(self, msg) -> None:
        self.sink(self.topic, msg)

    def __getattr__(self, name: str):
        return getattr(self.pub, name)


def _tapped(cls, topics: set[str], sink):
    """A subclass of node class ``cls`` whose publishers of ``topics`` are tapped."""

    def create_publisher(self, msg_type, topic, qos_profile, **kwargs):
        pub = cls.create_publisher(self, msg_type, topic, qos_profile, **kwargs)
        name = pub.topic_name  # "~/state" resolved to "/tension_controller/state"
        return _Tap(pub, name, sink) if name in topics else pub

    return type(f"Lockstep{cls.__name__}", (cls,), {"create_publisher": create_publisher})


class LockstepTrial:
    """One trial; :meth:`run` steps it to the end and returns the result."""

    def __init__(self, req: TrialRequest) -> None:
        opts = RigOptions(
            study=req.study or None,
            design=req.design or None,
            grasp=req.grasp,
            sim_config=req.sim_config or None,
            telemetry_rate_hz=req.telemetry_rate_hz,
        )
        # the rig it runs on, recorded with the trial: runs of one record share a mounting
        # (what `calibrate --joint` checks)
        self.rig, names, rig = build_rig(opts)
        settings = dataclasses.replace(req.settings(), extra={"engine": "lockstep", "rig": rig})
        self.session = None
        self.nodes: list = []
        try:
            self.session = TrialSession(settings)
            rec = self.session.recorder
            self.topics = dict(STREAMS, **theory_topics(req.grasp))
            for topic, msg_type in self.topics.items():
                rec.add_topic(
                    topic,
                    f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}",
                    recorded_qos(topic),
                )
            common = [
                Parameter("driver", value="sim"),
                Parameter("rig_id", value=req.rig_id or LOCKSTEP_RIG_ID),
            ]
            taps = set(self.topics)
            ctrl_cls = _tapped(TensionControllerNode, taps, self._record)
            jr3_cls = _tapped(Jr3Node, taps, self._record)
            self.ctrl = ctrl_cls(
                loop_class=SteppedLoop,
                driver_options=dict(receive_thread=False, watchdog=False),
                parameter_overrides=[
                    *common,
                    Parameter("tendon_names", value=names),
                    Parameter("motor_channels", value=list(self.rig.channels)),
                ],
            )
            self.nodes.append(self.ctrl)
            self.jr3 = jr3_cls(
                loop_class=SteppedLoop,
                parameter_overrides=[
                    *common,
                    Parameter("publish_rate_hz", value=float(req.jr3_rate_hz)),
                ],
            )
            self.nodes.append(self.jr3)
        except BaseException:
            self.close()
            raise
        self.clock = self.ctrl.clock
        self.names = list(self.session.plan.tendon_names)
        if self.names != list(self.ctrl.names):
            self.close()
            raise ValueError(
                f"plan tendons {self.names} differ from the controller's {list(self.ctrl.names)}"
            )
        self.seq = self.session.sequencer(
            RATE_HZ, TAIL_S, require_rig=False, logger=logging.getLogger(__name__)
        )
        self.seq.rig_id = req.rig_id or LOCKSTEP_RIG_ID
        self.ticks = 0
        self.tick = None  # the plan walker's Tick of the last experiment tick
        #: the rig's pre-flight while it runs (the sequencer asked for it)
        self.preflight: SteppedPreflight | None = None

    # -- recording --------------------------------------------------------------------------
    def stamp_ns(self) -> int:
        return round((self.clock.epoch_offset_s + self.rig.clock.now_s()) * 1e9)

    def _record(self, topic: str, msg) -> None:
        seq = getattr(self, "seq", None)
        if seq is None:  # the nodes' first state, as they are configured: before the trial
            return  # (the experiment node gets only the latest latched one, sent again later)
        if self.session.recorder.closed:  # the trial has ended: the experiment node records
            return  # nothing more (the rig's last messages, its zero at shutdown, go unheard)
        stamp_ns = self.stamp_ns()
        data = rc.serialize(msg)
        self.session.recorder.write(topic, data, stamp_ns)
        # what the experiment node would learn from the same message, read as it reads it
        now = stamp_ns * 1e-9
        if self.preflight is not None:  # and its pre-flight probe
            self.preflight.on_message(topic, msg, data, now)
        if topic == "/tendons/tension":
            st, _, effort = joint_state_values(data)
            seq.on_tension(now, st, effort)
        elif topic == "/jr3/wrench":
            seq.on_wrench(now, header_stamp_s(data))
            self.session.live.on_wrench(header_stamp_s(data), wrench_stamped_values(data))
        elif topic == "/jr3/wrench_saturated":
            seq.on_saturated(now, header_stamp_s(data))
        elif topic == "/tendons/motor_command":
            seq.on_controller_cycle(now, header_stamp_s(data))
        elif topic == "/tension_controller/state":
            seq.on_controller_state(now, json.loads(msg.data))
        elif topic == "/jr3_node/state":
            seq.on_jr3_state(now, json.loads(msg.data))

    def _record_predictions(self) -> None:
        s = self.session
        ev = evaluate_design(s.study, s.study.selected)[s.settings.grasp]
        stamp = rc.stamp(self.stamp_ns() * 1e-9)
        for topic, msg in prediction_messages(
            s.settings.grasp, ev, s.study.selected, FRAME_ID, MARKER_SCALE_M_PER_N, stamp
        ):
            self._record(topic, msg)

    # -- stepping ---------------------------------------------------------------------------
    def run(
        self,
        progress: Callable[[dict], None] | None = None,
        on_tick: Callable[[LockstepTrial, float], None] | None = None,
    ) -> dict:
        """Run the trial to its end; returns the result (valid, reasons, qualities).

        ``on_tick(trial, t)``, if given, is called at every experiment tick once its
        messages are recorded, with the tick's time ``t`` on the stamps' base (s) and
        ``trial.tick`` the plan walker's
        :class:`~tendon_grasp_ros.experiment.plan_walker.Tick` (step, phase): e.g. to inject
        a fault into ``trial.rig.faults`` at a chosen step. What it does acts from this
        instant on (the controller ticks next, at the same time).
        """
        rig, ctrl, jr3, seq = self.rig, self.ctrl, self.jr3, self.seq
        dt = rig.dt_s
        per_ctrl = _steps(1.0 / ctrl.p["rate_hz"], dt, "tension_controller rate_hz")
        per_exp = _steps(1.0 / RATE_HZ, dt, "experiment rate")
        per_jr3 = _steps(1.0 / jr3.p["publish_rate_hz"], dt, "jr3_node publish_rate_hz")
        per_beat = _steps(ctrl.array.config.motor.heartbeat_period_s, dt, "heartbeat period")
        per_diag = _steps(ctrl.p["diagnostics_period_s"], dt, "diagnostics period")
        per_jdiag = _steps(jr3.p["diagnostics_period_s"], dt, "JR3 diagnostics period")
        steps_total = len(self.session.plan.steps)
        self._record_predictions()
        ctrl.array.check()  # first heartbeat
        k = 0
        # Telemetry first: the drivers must report before the loop may be enabled.
        limit = round(TELEMETRY_WAIT_S / dt)
        while any(s is None for s in ctrl.array.samples().values()):
            rig.step()
            ctrl.array.poll()
            k += 1
            if k > limit:
                raise TrialFailed("no telemetry from the simulated drivers")
        ctrl.publish_status()
        epoch = self.clock.epoch_offset_s
        seq.start(epoch + rig.clock.now_s())
        while True:
            now = rig.clock.now_s()
            t = epoch + now  # the stamps' time base (the ROS time of the trial)
            if k % per_exp == 0:
                if self.preflight is not None:
                    checks = self.preflight.step(t)
                    if checks is not None:
                        self.preflight = None
                        seq.on_preflight_result(t, checks)
                out = seq.tick(t)
                for what in out.requests:
                    self._carry_out(t, what)
                self.ticks += 1
                sp, prog = tick_messages(
                    out.tick,
                    self.names,
                    t,
                    self.ticks,
                    steps_total,
                    seq.state,
                    out.finished,
                    seq.setpoint_session,
                )
                self._record("/tendons/setpoint", sp)
                ctrl.on_setpoint(sp)
                for marker in out.markers:
                    self._record("/experiment/phase", String(data=marker))
                for topic, msg in measured_updates(self.session.live, seq, out.markers, t):
                    self._record(topic, msg)
                if out.aborted and progress is not None:
                    progress({"event": "abort", "reasons": list(out.aborted)})
                if prog is not None:
                    self._record("/experiment/progress", prog)
                    if progress is not None:
                        progress(json.loads(prog.data))
                self.tick = out.tick
                if on_tick is not None:
                    on_tick(self, t)
                if out.finished:
                    break
            if k % per_ctrl == 0:
                ctrl.array.poll()  # the telemetry waiting on the bus, then the tick
                ctrl.runner.step(now)
            if k % per_jr3 == 0:
                jr3.runner.step(now)
            if k % per_beat == 0:
                ctrl.array.check()
            if k and k % per_diag == 0:
                ctrl.publish_diagnostics()
            if k and k % per_jdiag == 0:
                jr3.publish_diagnostics()
            rig.step()
            k += 1
        return self.session.finish(seq.summary())

    def _carry_out(self, t: float, what: str) -> None:
        """A request of the sequencer, answered at once (the services' own handlers)."""
        if what == "enable":
            res = self.ctrl.on_enable(SetBool.Request(data=True), SetBool.Response())
            self.seq.on_enable_result(t, res.success, res.message)
        elif what == "disable":
            res = self.ctrl.on_enable(SetBool.Request(data=False), SetBool.Response())
            self.seq.on_disable_result(t, res.success, res.message)
        elif what == "release":
            res = self.ctrl.on_release(Trigger.Request(), Trigger.Response())
            self.seq.on_release_result(t, res.success, res.message)
        elif what == "preflight":
            self.preflight = SteppedPreflight(self.ctrl, self.session.settings, PREFLIGHT, t)
        elif what == "tare":
            res = self.jr3.on_bias(Trigger.Request(), Trigger.Response())
            self.seq.on_tare_result(t, res.success, res.message)

    def close(self) -> None:
        """Close the bag (complete up to here), the nodes and the rig. Idempotent."""
        if self.session is not None:
            self.session.recorder.close()
        for node in self.nodes:
            node.destroy_node()
        self.nodes = []
        self.rig.close()


def _steps(period_s: float, dt_s: float, what: str) -> int:
    n = round(period_s / dt_s)
    if n < 1 or not math.isclose(n * dt_s, period_s, rel_tol=1e-6, abs_tol=1e-12):
        raise ValueError(
            f"{what}: period {period_s} s is not a whole number of physics steps of {dt_s} s;"
            " choose a rate that divides the physics rate"
        )
    return n


@contextlib.contextmanager
def ros_context():
    """rclpy for the nodes of this process, with the network rule applied; shut down again
    if it was started here. In the main thread SIGINT and SIGTERM raise KeyboardInterrupt
    meanwhile, so the bag is closed on the way out."""
    env = ros_environment()
    for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", "AMENT_PREFIX_PATH"):
        os.environ[k] = env[k]
    if rclpy.ok():
        yield
        return
    args = [
        "lockstep_trial",
        "--ros-args",
        *rc.rig_params_files(),
        "--log-level",
        "warn",  # the trial reports itself; the nodes' start-up lines would repeat per test
    ]
    main = threading.current_thread() is threading.main_thread()
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)} if main else {}
    if main:
        rc.init_ros(args)
    else:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield
    finally:
        rclpy.try_shutdown()
        for sig, handler in saved.items():
            signal.signal(sig, handler)


def run_lockstep_trial(
    req: TrialRequest,
    progress: Callable[[dict], None] | None = None,
    on_tick: Callable[[LockstepTrial, float], None] | None = None,
) -> dict:
    """Run ``req`` in lockstep in this process; the result of the bag's analysis.
    ``on_tick``: see :meth:`LockstepTrial.run`.

    Raises
    ------
    TrialFailed
        The simulated drivers sent no telemetry.
    ValueError
        Bad request (unknown design or grasp, rates that do not divide the physics rate).
    """
    with ros_context():
        trial = LockstepTrial(req)
        try:
            return trial.run(progress, on_tick)
        finally:
            trial.close()
