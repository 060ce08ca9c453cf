"""Experiment node: runs a grasp trial on the rig and records everything to one bag.

Publishes ``/tendons/setpoint`` (JointState, effort N) at 100 Hz, ``/experiment/phase``
(String, JSON phase markers) and ``/experiment/progress`` (String, JSON); services
``~/start`` (Trigger), ``~/pause`` (SetBool: true pauses, false resumes), ``~/abort``
(Trigger). With ``autostart`` it enables the tension controller and starts by itself; with
``exit_when_done`` it exits after the trial, printing ``RESULT {json}`` on stdout.
"""

from __future__ import annotations

import json
import sys

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import MarkerArray

from ..experiment.session import TrialSession, TrialSettings
from . import ros_common as rc

RATE_HZ = 100.0
TAIL_S = 0.3  # recording goes on this long after the last phase
EVENT_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
STREAMS = {
    "/tendons/setpoint": JointState,
    "/tendons/tension": JointState,
    "/tendons/motor_command": JointState,
    "/tendons/controller_state": Float64MultiArray,
    "/jr3/wrench": WrenchStamped,
    "/jr3/wrench_saturated": WrenchStamped,
    "/diagnostics": DiagnosticArray,
    "/tension_controller/state": String,
    "/jr3_node/state": String,
    "/experiment/phase": String,
    "/experiment/progress": String,
}


def theory_topics(grasp: str) -> dict[str, type]:
    base = f"/theory/{grasp}"
    topics = {
        f"{base}/grasp_wrench_vertices": Float64MultiArray,
        f"{base}/quality": Float64MultiArray,
        f"{base}/summary": String,
        f"{base}/force_set_marker": MarkerArray,
    }
    for k in (1, 2):
        topics[f"{base}/finger_{k}/force_vertices"] = Float64MultiArray
        topics[f"{base}/finger_{k}/vertex_tensions"] = Float64MultiArray
    return topics


def tick_messages(tick, names, now_s: float, ticks: int, steps: int):
    """The messages of one runner tick: the set-point JointState, the phase marker (String
    or None) and, on a marker or every tenth tick, the progress (String of JSON, or None)."""
    sp = rc.joint_state(names, tick.setpoints_n, now_s)
    marker = String(data=tick.marker) if tick.marker else None
    progress = None
    if tick.marker or ticks % 10 == 0:
        info = {
            "progress": tick.progress,
            "state": tick.state,
            "phase": tick.phase,
            "step": tick.step,
            "steps": steps,
        }
        progress = String(data=json.dumps(info))
    return sp, marker, progress


class ExperimentNode(Node):
    """Walks the trial plan at 100 Hz and records the rig's topics to one bag."""

    def __init__(self) -> None:
        super().__init__("experiment_node")
        defaults = TrialSettings()
        params = [
            rc.Param(k, v, f"trial setting {k}")
            for k, v in defaults.__dict__.items()
            if k != "extra"
        ]
        params += [
            rc.Param("autostart", False, "enable the controller and start by itself"),
            rc.Param("exit_when_done", False, "exit after the trial"),
            rc.Param("progress_stdout", False, "print progress lines on stdout"),
            rc.Param(
                "pretension_settle_s",
                1.0,
                "hold the pretension this long before taring the JR3 and starting (s)",
                0.0,
                60.0,
            ),
        ]
        p = rc.declare(self, params)
        self.opts = p
        self.session = TrialSession(
            TrialSettings(**{k: p[k] for k in defaults.__dict__ if k != "extra"})
        )
        self.runner, plan = self.session.runner, self.session.plan
        self.names = list(plan.tendon_names)
        rec = self.session.recorder
        self.subs = []
        topics = dict(STREAMS, **theory_topics(p["grasp"]))
        for topic, msg_type in topics.items():
            latched = topic.startswith("/theory/")
            rec.add_topic(
                topic,
                f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}",
                "latched" if latched else "reliable",
            )
            self.subs.append(
                self.create_subscription(
                    msg_type,
                    topic,
                    self._recorder_for(topic),
                    LATCHED if latched else EVENT_QOS,
                    raw=True,
                )
            )
        self.pub_sp = self.create_publisher(JointState, "/tendons/setpoint", EVENT_QOS)
        self.pub_phase = self.create_publisher(String, "/experiment/phase", EVENT_QOS)
        self.pub_progress = self.create_publisher(String, "/experiment/progress", EVENT_QOS)
        self.create_service(Trigger, "~/start", self._on_start)
        self.create_service(SetBool, "~/pause", self._on_pause)
        self.create_service(Trigger, "~/abort", self._on_abort)
        self.enable = self.create_client(SetBool, "/tension_controller/enable")
        self.tare = self.create_client(Trigger, "/jr3_node/bias")
        self.enable_future = None
        self.tare_future = None
        self.enabled_at_s: float | None = None
        self.finished = None
        self.done_at_s: float | None = None
        self.ticks = 0
        self.create_timer(1.0 / RATE_HZ, self._tick)
        self.get_logger().info(
            f"trial of {len(plan.steps)} steps, {plan.duration_s:.0f} s;"
            f" recording to {self.session.bag_dir}"
        )

    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _recorder_for(self, topic: str):
        def record(data: bytes) -> None:
            if self.finished is None:
                self.session.recorder.write(topic, data, self.get_clock().now().nanoseconds)

        return record

    def _on_start(self, _req, res):
        try:
            self.runner.start(self.now_s())
            res.success, res.message = True, "trial started"
        except RuntimeError as err:
            res.success, res.message = False, str(err)
        return res

    def _on_pause(self, req, res):
        try:
            (self.runner.pause if req.data else self.runner.resume)(self.now_s())
            res.success, res.message = True, "paused" if req.data else "resumed"
        except RuntimeError as err:
            res.success, res.message = False, str(err)
        return res

    def _on_abort(self, _req, res):
        self.runner.abort(self.now_s())
        res.success, res.message = True, "aborting: ramping every tendon to the pretension"
        return res

    def _autostart(self) -> None:
        """Enable the controller, settle at the pretension, tare the JR3 there, start.

        Taring at the pretension makes the measured wrench of each step the wrench of its
        vertex alone, as predicted (the pretension is added on top of every vertex).
        """
        if self.enable_future is None:
            if self.enable.service_is_ready() and self.count_publishers("/tendons/tension"):
                self.enable_future = self.enable.call_async(SetBool.Request(data=True))
            return
        if self.enabled_at_s is None:
            if self.enable_future.done():
                result = self.enable_future.result()
                if result is not None and result.success:
                    self.enabled_at_s = self.now_s()
                else:
                    self.get_logger().warning(f"enable refused: {result and result.message}")
                    self.enable_future = None
            return
        if self.tare_future is None:
            settled = self.now_s() - self.enabled_at_s >= self.opts["pretension_settle_s"]
            if settled and self.tare.service_is_ready():
                self.tare_future = self.tare.call_async(Trigger.Request())
            return
        if self.tare_future.done():
            result = self.tare_future.result()
            if result is None or not result.success:
                self.get_logger().warning(f"JR3 tare failed: {result and result.message}")
            self.runner.start(self.now_s())
            self.get_logger().info("controller enabled, JR3 tared at the pretension; started")

    def _tick(self) -> None:
        if self.finished is not None:
            return
        if self.runner.state == "ready" and self.opts["autostart"]:
            self._autostart()
        tick = self.runner.tick(self.now_s())
        self.ticks += 1
        sp, marker, progress = tick_messages(
            tick, self.names, self.now_s(), self.ticks, len(self.session.plan.steps)
        )
        self.pub_sp.publish(sp)
        if marker is not None:
            self.pub_phase.publish(marker)
        if progress is not None:
            self.pub_progress.publish(progress)
            if self.opts["progress_stdout"]:
                print("PROGRESS " + progress.data, flush=True)
        if tick.state in ("done", "aborted"):
            # Keep recording a moment so the last marker and samples reach the bag.
            if self.done_at_s is None:
                self.done_at_s = self.now_s()
            if self.now_s() - self.done_at_s >= TAIL_S:
                self._finish(tick.state)

    def _finish(self, state: str) -> None:
        self.finished = self.session.finish()
        print("RESULT " + json.dumps(self.finished), flush=True)
        self.get_logger().info(
            f"{state}: predicted quality {self.finished['predicted_quality']},"
            f" measured {self.finished['measured_quality']}; bag {self.session.bag_dir}"
        )


def main(args: list[str] | None = None) -> None:
    rc.init_ros(args)
    node = None
    try:
        node = ExperimentNode()
        executor = rc.make_executor()
        executor.add_node(node)
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
            if node.finished is not None and node.opts["exit_when_done"]:
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, FileNotFoundError) as err:
        print(f"experiment_node: error: {err}", file=sys.stderr)
        raise SystemExit(2) from None
    finally:
        if node is not None:
            if node.finished is None:
                node.session.recorder.close()  # an interrupted trial keeps a complete bag
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
