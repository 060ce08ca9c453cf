"""jr3_node: the JR3 6-axis force/torque sensor as ``geometry_msgs/WrenchStamped``.

Valid samples go to ``/jr3/wrench``; a sample with any axis at full scale is *not* valid
data and goes to ``/jr3/wrench_saturated`` instead. Near-saturation (beyond the configured
fraction of full scale) is still published on ``/jr3/wrench`` and raised in
``/diagnostics``, as is saturation. Samples are stamped with their sensor time; a sample
already published (same stamp) is not sent again. Service ``~/bias`` tares the sensor.
``/jr3_node/state`` (String, JSON, latched, each diagnostics period): rig id, rate, counts,
lifecycle state.

A managed (lifecycle) node: *configure* opens the sensor (the receiver card, or the simulated
rig's), *activate* starts the stream, *deactivate* stops it, *cleanup* closes the device;
``autostart`` (default) configures and activates at start.
"""

from __future__ import annotations

import json
import threading

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from std_msgs.msg import String
from std_srvs.srv import Trigger

from tendon_grasp_ros.control import FixedRateLoop, loop_clock_of
from tendon_grasp_ros.hardware import DriverError, make_jr3
from tendon_grasp_ros.nodes import ros_common as rc
from tendon_grasp_ros.nodes.managed import ManagedDeviceNode
from tendon_grasp_ros.nodes.params import JR3_NODE_PARAMS as PARAMS


class Jr3Node(ManagedDeviceNode):
    """Streams the JR3 from a fixed-rate loop of its own, off the executor, while active."""

    def __init__(self, *, loop_class: type = FixedRateLoop, **kwargs) -> None:
        """``loop_class``: the loop runner (a :class:`~tendon_grasp_ros.control.SteppedLoop`
        when a lockstep engine steps the node)."""
        super().__init__("jr3_node", **kwargs)
        self.jr3 = self.runner = self.clock = None
        try:
            self._setup(loop_class)
        except BaseException:
            self.destroy_node()  # a refused parameter: nothing of this node is left
            raise

    def _setup(self, loop_class: type) -> None:
        p = self.p = rc.declare(self, PARAMS)
        self._loop_class = loop_class
        self.lifecycle = "unconfigured"
        self.configure_error: Exception | None = None
        self.lock = threading.Lock()
        self.counts = dict(saturated=0, near_saturation=0, repeated=0)
        #: tares taken through ~/bias, and the stamp-base time of the last one: a trial
        #: tells its own tare from another's by them
        self.tares, self.tared_at_s = 0, None
        self.samples = 0  # new samples since the start, valid or saturated
        self._rate_mark: tuple[float, int] | None = None  # (loop time, samples) of the last
        self.last_stamp_s = float("-inf")
        self.pub = self.create_publisher(WrenchStamped, "/jr3/wrench", rc.STREAM_QOS)
        self.published = rc.PublishedCounts(("/jr3/wrench", "/jr3/wrench_saturated"))
        self.pub_sat = self.create_publisher(WrenchStamped, "/jr3/wrench_saturated", rc.STREAM_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", rc.DIAGNOSTICS_QOS)
        self.pub_status = self.create_publisher(String, "~/state", rc.LATCHED_QOS)
        self.create_service(Trigger, "~/bias", self.on_bias)
        self.create_timer(p["diagnostics_period_s"], self.publish_diagnostics)
        self.add_on_set_parameters_callback(self._on_params)
        self._autostarting = bool(p["autostart"])
        if p["autostart"]:
            rc.configure_and_activate(self)  # refused: the node destroyed, the error raised
            self._autostarting = False

    # -- lifecycle ---------------------------------------------------------------------------
    def _configure(self) -> None:
        p = self.p
        rc.raise_process_priority(p, "jr3_node", rc.std_logger(self))
        self.jr3 = make_jr3(p["driver"], rc.rig_config(p["rig_config"]), rc.std_logger(self))
        self.jr3.filter_stage = self.get_parameter("filter_stage").value
        self.clock = loop_clock_of(self.jr3.clock)
        if p["tare_on_start"]:
            self.jr3.tare(p["tare_samples"])
        self.runner = self._loop_class(
            self._tick,
            p["publish_rate_hz"],
            self.clock,
            "jr3-loop",
            rc.std_logger(self),
            priority=p["thread_priority"],
            deadline_from="wake",  # a sample for every period it woke in time for
        )

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.runner.start()
        self._became("active")
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.runner.stop()
        self._became("inactive")
        return super().on_deactivate(state)

    def _release(self) -> None:
        if self.runner is not None:
            self.runner.stop()
        if self.jr3 is not None:
            self.jr3.close()
        self.jr3 = self.runner = None

    def _tick(self, now_s: float, dt_s: float) -> None:
        if not self.context.ok():  # shutting down: the loop stops next
            return
        with self.lock:
            w = self.jr3.read()
        if w.stamp_s <= self.last_stamp_s:
            self.counts["repeated"] += 1
            return
        self.last_stamp_s = w.stamp_s
        self.samples += 1
        self.counts["near_saturation"] += w.near_saturation
        self.counts["saturated"] += w.saturated
        t = self.clock.epoch_offset_s + w.stamp_s
        data = rc.wrench_stamped_cdr(w.force_n, w.torque_nm, t, self.p["frame_id"])
        (self.pub_sat if w.saturated else self.pub).publish(data)
        self.published.add("/jr3/wrench_saturated" if w.saturated else "/jr3/wrench", t)

    def on_bias(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if self.lifecycle != "active":
            res.success = False
            res.message = f"tare refused: jr3_node is {self.lifecycle}; activate it first"
            return res
        try:
            with self.lock:
                bias = self.jr3.tare(self.get_parameter("tare_samples").value)
                self.tares += 1
                self.tared_at_s = self.clock.epoch_offset_s + self.clock.now_s()
            res.success, res.message = True, bias_message(bias, self.jr3.tare_samples_used)
        except DriverError as err:
            res.success, res.message = False, f"tare failed: {err}"
        return res

    def _on_params(self, params: list) -> SetParametersResult:
        for q in params:
            if q.name == "filter_stage" and self.jr3 is not None:
                with self.lock:
                    self.jr3.filter_stage = q.value  # range checked by the descriptor
        return SetParametersResult(successful=True)

    def sample_rate_hz(self, now_s: float) -> float | None:
        """New samples per second of the loop's clock since the previous call (None at the
        first call, or when no time passed)."""
        mark, self._rate_mark = self._rate_mark, (now_s, self.samples)
        if mark is None or not now_s > mark[0]:
            return None
        return (self.samples - mark[1]) / (now_s - mark[0])

    def publish_diagnostics(self) -> None:
        if self.runner is None:  # not configured: only the state
            status = {"node": self.get_fully_qualified_name(), "rig_id": self.p["rig_id"]}
            status["lifecycle"] = self.lifecycle
            self.pub_status.publish(String(data=json.dumps(status)))
            return
        published = self.published.snapshot()
        c = dict(self.counts, published=published["/jr3/wrench"][0])
        t = self.runner.timing.snapshot()
        now = self.clock.now_s()
        rate = self.sample_rate_hz(now)
        level, text = sensor_status(c, rate, self.p["publish_rate_hz"])
        values = c | {
            "sample_rate_hz": "" if rate is None else round(rate, 1),
            "publish_rate_hz": self.p["publish_rate_hz"],
            "filter_stage": self.jr3.filter_stage,
            "period_p99_s": t.period_p99_s,
            "missed_periods": t.missed_periods,
        }
        msg = DiagnosticArray(
            status=[rc.diag_status("jr3_node: sensor", level, text, "jr3", values)]
        )
        # the loop clock's time: the same base as every data stamp, simulated or not
        msg.header.stamp = rc.stamp(self.clock.epoch_offset_s + now)
        self.pub_diag.publish(msg)
        status = {
            "node": self.get_fully_qualified_name(),
            "rig_id": self.p["rig_id"],
            "rate_hz": self.p["publish_rate_hz"],
            "realtime": self.runner.realtime,
            "achieved_rate_hz": rc.achieved_rate_hz(t),
            "saturated": c["saturated"],
            "lifecycle": self.lifecycle,
            "published": published,
            "tares": self.tares,
            "tared_at_s": self.tared_at_s,
            "filter_stage": self.jr3.filter_stage,
        }
        self.pub_status.publish(String(data=json.dumps(status)))
        self.counts.update(saturated=0, near_saturation=0)  # levels describe the last period

    def destroy_node(self) -> None:
        self._release()
        rc.destroy_lifecycle_node(self, super().destroy_node)


#: Below this fraction of ``publish_rate_hz`` the sensor's diagnostics WARN.
MIN_RATE_FRACTION = 0.9


def sensor_status(counts: dict, rate_hz: float | None, configured_hz: float) -> tuple[bytes, str]:
    """The level and message of the sensor's diagnostics over the last period: ERROR with
    saturated samples, WARN near saturation or with new samples at less than
    :data:`MIN_RATE_FRACTION` of the configured rate (``rate_hz`` None: not known yet)."""
    problems, level = [], DiagnosticStatus.OK
    if counts["saturated"]:
        problems.append("saturated samples withheld from /jr3/wrench")
        level = DiagnosticStatus.ERROR
    elif counts["near_saturation"]:
        problems.append("near saturation")
        level = DiagnosticStatus.WARN
    if rate_hz is not None and rate_hz < MIN_RATE_FRACTION * configured_hz:
        problems.append(
            f"{rate_hz:.0f} samples/s, below {MIN_RATE_FRACTION:.0%} of publish_rate_hz"
            f" {configured_hz:g}"
        )
        level = max(level, DiagnosticStatus.WARN)
    return level, "; ".join(problems) or "ok"


def bias_message(bias, samples: int | None = None) -> str:
    """The answer of ``~/bias``: the force (N) and torque (N m) removed, as plain numbers,
    and how many of the sensor's samples they are the mean of."""
    f, t = ([round(float(b), 4) for b in bias[k : k + 3]] for k in (0, 3))
    mean = f" (mean of {samples} samples)" if samples else ""
    return f"bias: force {f} N, torque {t} N m{mean}"


def main(args: list[str] | None = None) -> None:
    rc.spin_node(Jr3Node, args)


if __name__ == "__main__":
    main()
