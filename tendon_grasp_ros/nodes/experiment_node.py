"""Experiment node: runs a grasp trial on the rig and records everything to one bag.

A thin adapter over :class:`~tendon_grasp_ros.experiment.sequencer.TrialSequencer`, the one
sequencer both trial engines use: it feeds it the time and what the rig reports (the
controller's latched state, the tension and JR3 streams, the graph of the rig's nodes) and
carries out what it asks (enable the controller, tare the JR3, publish set-points).

Publishes ``/tendons/setpoint`` (JointState, effort N) at 100 Hz, ``/experiment/phase``
(String, JSON phase markers) and ``/experiment/progress`` (String, JSON); services
``~/start`` (Trigger: enable, settle, tare, run), ``~/pause`` (SetBool: true pauses, false
resumes), ``~/abort`` (Trigger). With ``autostart`` it starts by itself; with
``exit_when_done`` it exits after the trial, printing ``RESULT {json}`` on stdout, with exit
status 0 only when the result is valid. An abort prints ``ABORT {"reasons": [...]}`` at once.
"""

from __future__ import annotations

import dataclasses
import json
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import MarkerArray

from tendon_grasp_ros.bag.cdr import header_stamp_s, joint_state_values, wrench_stamped_values
from tendon_grasp_ros.experiment.preflight_checks import PreflightRules
from tendon_grasp_ros.experiment.request import TrialSettings
from tendon_grasp_ros.experiment.sequencer import SUPERVISED
from tendon_grasp_ros.experiment.trial_session import TrialSession
from tendon_grasp_ros.nodes import ros_common as rc
from tendon_grasp_ros.nodes.measured_set_msgs import MEASURED_TOPICS, measured_updates
from tendon_grasp_ros.nodes.params import EXPERIMENT_NODE_PARAMS as PARAMS
from tendon_grasp_ros.nodes.preflight_probe import preflight_checks

RATE_HZ = 100.0
#: A trial's pre-flight: a shorter window than the command's (the rig is watched throughout
#: the trial anyway).
PREFLIGHT = PreflightRules(window_s=1.0)
TAIL_S = 0.3  # recording goes on this long after the last phase
WATCHDOG_PERIOD_S = 0.1  # the wall-clock liveness check's period (steady clock)
#: Latched topics of the rig: the last state reaches a late subscriber.
STATE_TOPICS = ("/tension_controller/state", "/jr3_node/state")
#: The rig's managed (lifecycle) nodes.
MANAGED_NODES = ("tension_controller", "jr3_node")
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
    "/sim_rig/state": String,
    "/experiment/phase": String,
    "/experiment/progress": String,
    **MEASURED_TOPICS,
}
#: One publisher each: the rig's streams and states.
RIG_TOPICS = (
    "/tendons/tension",
    "/tendons/motor_command",
    "/tendons/controller_state",
    "/jr3/wrench",
    *STATE_TOPICS,
)
#: A rig id seen on a state topic within this long (wall s) is a rig on the graph (the rig
#: nodes publish their state every diagnostics period, 1 s by default).
RIG_ID_WINDOW_S = 3.0
#: One server each.
RIG_SERVICES = (
    "/tension_controller/enable",
    "/tension_controller/emergency_stop",
    "/jr3_node/bias",
)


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


#: The simulated rig's clock against the wall clock (latched; no such topic on a real rig).
SIM_STATE_TOPIC = "/sim_rig/state"


#: The topics this node publishes, recorded as it publishes them, not through a subscription.
OWN_TOPICS = ("/tendons/setpoint", "/experiment/phase", "/experiment/progress", *MEASURED_TOPICS)


def is_latched(topic: str) -> bool:
    return topic.startswith("/theory/") or topic in (
        *STATE_TOPICS,
        SIM_STATE_TOPIC,
        *MEASURED_TOPICS,
    )


#: The QoS of each recorded stream's publisher (the rig nodes', this node's own).
PUBLISHER_QOS = {
    "/tendons/setpoint": rc.EVENT_QOS,
    "/tendons/tension": rc.STREAM_QOS,
    "/tendons/motor_command": rc.STREAM_QOS,
    "/tendons/controller_state": rc.STREAM_QOS,
    "/jr3/wrench": rc.STREAM_QOS,
    "/jr3/wrench_saturated": rc.STREAM_QOS,
    "/diagnostics": rc.DIAGNOSTICS_QOS,
    "/experiment/phase": rc.EVENT_QOS,
    # latched: a late ``ros2 topic echo`` (transient local) gets the last progress, the end
    "/experiment/progress": rc.LATCHED_QOS,
    # latched: the measured set as it stands reaches a late subscriber
    **dict.fromkeys(MEASURED_TOPICS, rc.LATCHED_QOS),
}


def recorded_qos(topic: str):
    """What the bag records as ``topic``'s offered QoS: its publisher's (latched topics: the
    rig's states and the theory node's predictions)."""
    return rc.offered_qos(rc.LATCHED_QOS if is_latched(topic) else PUBLISHER_QOS[topic])


def tick_messages(
    tick,
    names,
    now_s: float,
    ticks: int,
    steps: int,
    state: str | None = None,
    final: bool = False,
    session: str | None = None,
):
    """The messages of one tick: the set-point JointState (carrying the controller's
    set-point ``session`` as its frame_id: the controller follows no other) and, on a
    marker, every tenth tick and the ``final`` one (the trial's end: its state last), the
    progress (String of JSON, or None)."""
    sp = rc.joint_state(names, tick.setpoints_n, now_s, frame_id=session or "")
    progress = None
    if tick.marker or ticks % 10 == 0 or final:
        info = {
            "progress": tick.progress,
            "state": state or tick.state,
            "phase": tick.phase,
            "step": tick.step,
            "steps": steps,
        }
        progress = String(data=json.dumps(info))
    return sp, progress


class ExperimentNode(Node):
    """Walks the trial plan at 100 Hz, supervises the rig, records its topics to one bag."""

    def __init__(self, **kwargs) -> None:
        super().__init__("experiment_node", **kwargs)
        p = self.opts = rc.declare(self, PARAMS)
        self._clock_handle = self.get_clock().handle
        names = [f.name for f in dataclasses.fields(TrialSettings) if f.name != "extra"]
        self.session = TrialSession(TrialSettings(**{k: p[k] for k in names}))
        plan = self.session.plan
        self.seq = self.session.sequencer(
            RATE_HZ, TAIL_S, require_rig=True, logger=rc.std_logger(self)
        )
        self.names = list(plan.tendon_names)
        self._tension_index: tuple[tuple[str, ...], list[int]] | None = None
        self.wall_seen = {"tension": -1.0, "wrench": -1.0}
        self.rig_states: dict[str, dict | None] = {"tension_controller": None, "jr3_node": None}
        self.rig_ids_seen: dict[str, float] = {}  # rig id -> wall time of its last state
        self.finished: dict | None = None
        self.ticks = 0
        rec = self.session.recorder
        self.subs = []
        topics = dict(STREAMS, **theory_topics(p["grasp"]))
        watch = {
            "/tendons/tension": self._on_tension,
            "/jr3/wrench": self._on_wrench,
            "/jr3/wrench_saturated": self._on_saturated,
            "/tendons/motor_command": self._on_cycle,
            "/tension_controller/state": self._on_controller_state,
            "/jr3_node/state": self._on_jr3_state,
            SIM_STATE_TOPIC: self._on_sim_state,
        }
        for topic, msg_type in topics.items():
            latched = is_latched(topic)
            rec.add_topic(
                topic,
                f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}",
                recorded_qos(topic),
            )
            if topic in OWN_TOPICS:
                continue  # recorded as published (see _publish)
            self.subs.append(
                self.create_subscription(
                    msg_type,
                    topic,
                    self._recorder_for(topic, watch.get(topic)),
                    rc.LATCHED_QOS if latched else rc.EVENT_QOS,
                    raw=True,
                )
            )
        self.pub_sp = self.create_publisher(JointState, "/tendons/setpoint", rc.EVENT_QOS)
        self.pub_phase = self.create_publisher(String, "/experiment/phase", rc.EVENT_QOS)
        self.pub_progress = self.create_publisher(
            String, "/experiment/progress", PUBLISHER_QOS["/experiment/progress"]
        )
        latched = rc.LATCHED_QOS  # the measured set as it stands reaches a late subscriber
        self.pub_measured = {
            "/experiment/measured_vertex": self.create_publisher(
                String, "/experiment/measured_vertex", latched
            ),
            "/experiment/measured_set": self.create_publisher(
                Float64MultiArray, "/experiment/measured_set", latched
            ),
            "/experiment/measured_quality": self.create_publisher(
                Float64MultiArray, "/experiment/measured_quality", latched
            ),
            "/experiment/measured_set_marker": self.create_publisher(
                MarkerArray, "/experiment/measured_set_marker", latched
            ),
        }
        self.create_service(Trigger, "~/start", self._on_start)
        self.create_service(Trigger, "~/preflight", self._on_preflight)
        self._preflight_checks: list[dict] | None = None
        self.create_service(SetBool, "~/pause", self._on_pause)
        self.create_service(Trigger, "~/abort", self._on_abort)
        self.enable = self.create_client(SetBool, "/tension_controller/enable")
        self.release = self.create_client(Trigger, "/tension_controller/release")
        self.tare = self.create_client(Trigger, "/jr3_node/bias")
        # the rig's managed nodes: brought to active while the trial waits for its rig
        self.lifecycle = {
            n: self.create_client(ChangeState, f"/{n}/change_state") for n in MANAGED_NODES
        }
        self._activating: set[str] = set()
        self._loop_timers = [self.create_timer(1.0 / RATE_HZ, self._tick)]
        # The graph and the wall-clock watchdog run on the steady clock: a rig whose
        # simulated clock stopped must still be noticed.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._loop_timers.append(self.create_timer(0.5, self._check_graph, clock=steady))
        self._watchdog_at: float | None = None  # (monotonic s) its last run
        self._loop_timers.append(
            self.create_timer(WATCHDOG_PERIOD_S, self._watchdog, clock=steady)
        )
        # (on simulated time the clock reads 0 until /clock arrives: start on the first tick)
        self._autostart = p["autostart"]
        self.get_logger().info(
            f"trial of {len(plan.steps)} steps, {plan.duration_s:.0f} s;"
            f" recording to {self.session.bag_dir}"
        )

    def now_ns(self) -> int:
        """The node's clock (simulated time on a simulated rig), in ns.

        Read from the clock's handle as ``Clock.now()`` does, without building a ``Time``
        (about half of the cost of a recorded message's bookkeeping)."""
        handle = self._clock_handle
        with handle:
            return handle.get_now().nanoseconds

    def now_s(self) -> float:
        return self.now_ns() * 1e-9

    # -- what the rig reports ---------------------------------------------------------------
    def _recorder_for(self, topic: str, watch=None):
        rec = self.session.recorder

        def record(data: bytes) -> None:
            if self.finished is None:
                rec.write(topic, data, self.now_ns())
                if watch is not None:
                    watch(data)

        return record

    def _on_tension(self, data: bytes) -> None:
        self.wall_seen["tension"] = time.monotonic()
        stamp, names, effort = joint_state_values(data)
        if self._tension_index is None or self._tension_index[0] != names:
            pos = {n: k for k, n in enumerate(names)}
            if not all(n in pos for n in self.names) or len(effort) != len(names):
                return
            self._tension_index = (names, [pos[n] for n in self.names])
        index = self._tension_index[1]
        self.seq.on_tension(self.now_s(), stamp, [effort[k] for k in index])

    def _on_wrench(self, data: bytes) -> None:
        self.wall_seen["wrench"] = time.monotonic()
        stamp = header_stamp_s(data)
        self.seq.on_wrench(self.now_s(), stamp)
        self.session.live.on_wrench(stamp, wrench_stamped_values(data))

    def _on_saturated(self, data: bytes) -> None:
        self.wall_seen["wrench"] = time.monotonic()
        if self.seq.on_saturated(self.now_s(), header_stamp_s(data)):
            self._tick()  # the abort (the controller disabled) at once

    def _on_cycle(self, data: bytes) -> None:
        self.seq.on_controller_cycle(self.now_s(), header_stamp_s(data))

    def _on_controller_state(self, data: bytes) -> None:
        state = self._rig_state("tension_controller", data)
        rig = self.seq.rig_id
        # another rig's controller is not this trial's (the graph check reports that rig)
        if state is not None and (rig is None or state.get("rig_id") == rig):
            self.seq.on_controller_state(self.now_s(), state)
            self._manage("tension_controller", state)

    def _on_jr3_state(self, data: bytes) -> None:
        state = self._rig_state("jr3_node", data)
        rig = self.seq.rig_id
        if state is not None and (rig is None or state.get("rig_id") == rig):
            self.seq.on_jr3_state(self.now_s(), state)
            self._manage("jr3_node", state)

    def _on_sim_state(self, data: bytes) -> None:
        state = _json_state(data)
        if state is not None and state.get("rig_id") == self.seq.rig_id:
            self.seq.on_rig_clock(self.now_s(), state)

    def _manage(self, node: str, state: dict) -> None:
        """A managed rig node that is not active while the trial waits for its rig: configure
        (if needed) and activate it; a refused transition aborts the trial with its answer."""
        life = state.get("lifecycle")
        if life not in ("unconfigured", "inactive") or self.seq.stage != "waiting":
            return
        if node in self._activating:
            return
        self._activating.add(node)
        steps = [Transition.TRANSITION_ACTIVATE]
        if life == "unconfigured":
            steps.insert(0, Transition.TRANSITION_CONFIGURE)
        self.get_logger().info(f"/{node} is {life}: bringing it to active")

        def step(k: int) -> None:
            if k == len(steps):
                self._activating.discard(node)
                return
            req = ChangeState.Request()
            req.transition.id = steps[k]

            def done(future) -> None:
                res = future.result()
                if res is not None and res.success:
                    step(k + 1)
                    return
                what = "configure" if steps[k] == Transition.TRANSITION_CONFIGURE else "activate"
                self.seq.abort(self.now_s(), f"/{node} refused to {what} (see its log)")

            self.lifecycle[node].call_async(req).add_done_callback(done)

        step(0)

    def _rig_state(self, node: str, data: bytes) -> dict | None:
        state = _json_state(data)
        if state is not None:
            self.rig_states[node] = state
            self.rig_ids_seen[str(state.get("rig_id"))] = time.monotonic()
        return state

    def _check_graph(self) -> None:
        """Exactly one publisher of each rig stream, one server of each rig service, one
        node publishing set-points (this one), and one rig identity."""
        if self.finished is not None or self.now_s() <= 0:
            return  # (no simulated time yet)
        problems: list[str] = []
        for topic in RIG_TOPICS:
            nodes = sorted(_node_name(i) for i in self.get_publishers_info_by_topic(topic))
            if not nodes:
                problems.append(f"no publisher of {topic}")
            elif len(nodes) > 1:
                problems.append(f"more than one publisher of {topic}: {', '.join(nodes)}")
        me = self.get_fully_qualified_name()
        others = sorted(
            name
            for i in self.get_publishers_info_by_topic("/tendons/setpoint")
            if (name := f"{i.node_namespace.rstrip('/')}/{i.node_name}") != me
        )
        if others:
            problems.append(
                f"more than one publisher of /tendons/setpoint: {', '.join([me, *others])}"
            )
        for service in RIG_SERVICES:
            count = self.count_services(service)
            if count == 0:
                problems.append(f"no server of {service}")
            elif count > 1:
                problems.append(
                    f"more than one server of {service} ({count}): nodes"
                    f" {', '.join(self._servers_of(service))}"
                )
        if self.get_parameter("use_sim_time").value:
            clocks = self.count_publishers("/clock")
            if clocks > 1:
                problems.append(f"more than one publisher of /clock ({clocks})")
        rig_id = self._rig_id(problems)
        self.seq.on_graph(self.now_s(), problems, rig_id)

    def _servers_of(self, service: str) -> list[str]:
        out = []
        for name, ns in self.get_node_names_and_namespaces():
            try:
                services = self.get_service_names_and_types_by_node(name, ns)
            except Exception:  # the node left meanwhile
                continue
            if any(s == service for s, _ in services):
                out.append(f"{ns.rstrip('/')}/{name}")
        return sorted(out)

    def _rig_id(self, problems: list[str]) -> str | None:
        """The rig id both rig nodes report; a mismatch (or a foreign rig) is a problem."""
        ids = {
            node: state.get("rig_id")
            for node, state in self.rig_states.items()
            if state is not None
        }
        found = set(ids.values())
        want = self.opts["rig_id"]
        now = time.monotonic()
        recent = sorted(r for r, t in self.rig_ids_seen.items() if now - t <= RIG_ID_WINDOW_S)
        if len(recent) > 1:
            problems.append(f"more than one rig on the graph: rig ids {', '.join(recent)}")
        elif len(found) > 1:
            problems.append(f"rig id mismatch between the rig's nodes: {ids}")
        elif want and found and found != {want}:
            problems.append(f"rig id {found.pop()} is not the configured rig_id {want}")
        return next(iter(found), None) if len(found) == 1 else None

    def _watchdog(self) -> bool:
        """Wall-clock liveness: with the rig gone the simulated clock stops too, and so would
        every check on it; end the trial at once (True when it did). A watchdog run that
        comes later than the liveness limit after the one before says this node stood still
        (held up, stopped): the trial went unsupervised that long, and that is the reason
        given, before any check on streams and a clock the node has not caught up with."""
        now = time.monotonic()
        last, self._watchdog_at = self._watchdog_at, now
        if self.finished is not None or self.seq.stage not in SUPERVISED:
            return False
        limit = self.opts["liveness_wall_s"]
        reason = None
        if last is not None and now - last > limit:
            reason = (
                f"this node stood still for {now - last:.2f} s of wall time (its"
                f" {WATCHDOG_PERIOD_S:g} s watchdog ran that late): the trial went unsupervised"
            )
        for what, seen in self.wall_seen.items():
            if reason is None and seen > 0 and now - seen > limit:
                reason = f"no {what} sample for {now - seen:.2f} s of wall time (the rig stopped)"
        if reason is None:
            return False
        self.seq.abort(self.now_s(), reason, at_once=True)
        self._tick()
        return True

    # -- services ---------------------------------------------------------------------------
    def _on_start(self, _req, res):
        if self._autostart:
            res.success, res.message = False, "cannot start: the trial is starting already"
            return res
        if self.now_s() <= 0 and self.seq.stage == "idle":
            # on simulated time before the first /clock: the clock reads 0, and a trial
            # started at 0 would count the rig's whole epoch as its wait; start on the
            # first tick, which comes with the rig's time
            self._autostart = True
            res.success = True
            res.message = "trial starting on the rig's first clock tick: enable, settle, tare, run"
            return res
        try:
            self.seq.start(self.now_s())
            res.success, res.message = True, "trial starting: enable, settle, tare, run"
        except RuntimeError as err:
            res.success, res.message = False, str(err)
        return res

    def _on_pause(self, req, res):
        try:
            (self.seq.pause if req.data else self.seq.resume)(self.now_s())
            res.success, res.message = True, "paused" if req.data else "resumed"
        except RuntimeError as err:
            res.success, res.message = False, str(err)
        return res

    def _on_abort(self, _req, res):
        stage = self.seq.stage
        if self.seq.finished:
            res.success, res.message = False, f"the trial has already ended ({stage})"
            return res
        self.seq.abort(self.now_s(), "aborted by the operator (~/abort)")
        res.success = True
        res.message = (
            "aborted before the trial started: nothing was enabled"
            if stage == "idle"
            else "aborting: the controller is disabled, motors at zero"
        )
        return res

    def _request(self, what: str) -> None:
        if what == "preflight":
            self._start_preflight()
            return
        client, request, report = {
            "enable": (self.enable, SetBool.Request(data=True), self.seq.on_enable_result),
            "tare": (self.tare, Trigger.Request(), self.seq.on_tare_result),
            "disable": (self.enable, SetBool.Request(data=False), self.seq.on_disable_result),
            "release": (self.release, Trigger.Request(), self.seq.on_release_result),
        }[what]

        def done(future) -> None:
            result = future.result()
            ok = result is not None and result.success
            report(self.now_s(), ok, result.message if result is not None else "no answer")

        client.call_async(request).add_done_callback(done)

    def _start_preflight(self) -> None:
        """The rig's pre-flight, in a thread with a probe node of its own (its window and
        e-stop round trip take seconds; this node keeps ticking); the checks reach the
        sequencer at the next tick."""

        def run() -> None:
            try:
                checks = [c.__dict__ for c in preflight_checks(self.session.settings, PREFLIGHT)]
            except Exception as err:  # no check made: a failed pre-flight, saying why
                why = f"the pre-flight could not run: {type(err).__name__}: {err}"
                checks = [{"name": "preflight", "ok": False, "fix": "", "detail": why}]
            self._preflight_checks = checks

        self._preflight_checks = None
        threading.Thread(target=run, name="preflight", daemon=True).start()

    def _on_preflight(self, _req, res):
        """``~/preflight``: the pre-flight of the rig now, outside a trial (a trial runs its
        own before it enables the motors)."""
        if self.seq.stage != "idle":
            res.success, res.message = False, f"the trial is {self.seq.stage}: no pre-flight now"
            return res
        checks = preflight_checks(self.session.settings, PREFLIGHT)
        res.success = all(c.ok for c in checks)
        res.message = "\n".join(c.line() for c in checks)
        return res

    # -- the tick ---------------------------------------------------------------------------
    def _tick(self) -> None:
        if self.finished is not None:
            return
        if self._preflight_checks is not None:
            checks, self._preflight_checks = self._preflight_checks, None
            self.seq.on_preflight_result(self.now_s(), checks)
            for c in checks:  # (rclpy: one severity per call site)
                if c["ok"]:
                    self.get_logger().info(f"pre-flight PASS {c['name']}: {c['detail']}")
                else:
                    self.get_logger().error(f"pre-flight FAIL {c['name']}: {c['detail']}")
        wd = self._watchdog_at
        overdue = wd is not None and time.monotonic() - wd > self.opts["liveness_wall_s"]
        if overdue and self._watchdog():  # this node stood still: its verdict comes first
            return
        now = self.now_s()
        if self._autostart:
            self._autostart = False
            self.seq.start(now)
        out = self.seq.tick(now, time.monotonic())
        for what in out.requests:
            self._request(what)
        self.ticks += 1
        sp, progress = tick_messages(
            out.tick,
            self.names,
            now,
            self.ticks,
            len(self.session.plan.steps),
            self.seq.state,
            final=out.finished,
            session=self.seq.setpoint_session,
        )
        stamp_ns = self.now_ns()
        self._publish(self.pub_sp, "/tendons/setpoint", sp, stamp_ns)
        for marker in out.markers:
            self._publish(self.pub_phase, "/experiment/phase", String(data=marker), stamp_ns)
        for topic, msg in measured_updates(self.session.live, self.seq, out.markers, now):
            self._publish(self.pub_measured[topic], topic, msg, stamp_ns)
        if out.aborted:
            print("ABORT " + json.dumps({"reasons": list(out.aborted)}), flush=True)
        if progress is not None:
            self._publish(self.pub_progress, "/experiment/progress", progress, stamp_ns)
            if self.opts["progress_stdout"]:
                print("PROGRESS " + progress.data, flush=True)
        if out.finished:
            self._finish()

    def _publish(self, pub, topic: str, msg, stamp_ns: int) -> None:
        """Publish ``msg`` on ``pub`` and record it as ``topic``, serialized once for both.
        (Through a subscription of its own, every message would cost the executor a
        dispatch, and the last tick's would come back after the bag closed.)"""
        data = rc.serialize(msg)
        pub.publish(data)
        self.session.recorder.write(topic, data, stamp_ns)

    def destroy_node(self) -> None:
        if self.finished is None:
            self.session.recorder.close()  # an interrupted trial keeps a complete bag
        super().destroy_node()

    def _finish(self) -> None:
        self.finished = self.session.finish(self.seq.summary())
        for sub in self.subs:  # nothing more to record: the node idles
            self.destroy_subscription(sub)
        self.subs = []
        for timer in self._loop_timers:
            timer.cancel()
        # nor does it need the rig's time any more: following /clock (hundreds of messages
        # a second) would keep it busy
        if self.get_parameter("use_sim_time").value:
            self.set_parameters([Parameter("use_sim_time", value=False)])
        print("RESULT " + json.dumps(self.finished), flush=True)
        r = self.finished
        log = self.get_logger().info if r["valid"] else self.get_logger().error
        log(
            f"{r['state']}: predicted quality {r['predicted_quality']},"
            f" measured {r['measured_quality']}"
            + ("" if r["valid"] else f"; INVALID: {'; '.join(r['reasons'])}")
            + f"; bag {self.session.bag_dir}"
        )


def _node_name(info) -> str:
    """The node of a graph endpoint, or a word for one discovery has not named yet."""
    if info.node_name.startswith("_NODE_NAME_UNKNOWN"):
        return "(a node not yet identified)"
    return f"{info.node_namespace.rstrip('/')}/{info.node_name}"


def _json_state(data: bytes) -> dict | None:
    """The JSON object of a raw ``std_msgs/String`` state message (None if unreadable)."""
    from rclpy.serialization import deserialize_message

    try:
        state = json.loads(deserialize_message(data, String).data)
    except (ValueError, TypeError):
        return None
    return state if isinstance(state, dict) else None


def main(args: list[str] | None = None) -> None:
    """Run the experiment node; with ``exit_when_done`` the process ends after the trial,
    status 0 if its result is valid and 1 if not (130 when interrupted, 2 on a refused
    configuration)."""
    rc.spin_node(
        ExperimentNode,
        args,
        until=lambda node: node.finished is not None and node.opts["exit_when_done"],
        exit_status=lambda node: 0 if node.finished is None or node.finished["valid"] else 1,
        run_errors=(ValueError, FileNotFoundError),
        interrupted_status=130,
    )


if __name__ == "__main__":
    main()
