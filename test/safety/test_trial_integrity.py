"""A disturbed trial says so: the nodes over DDS (separate processes), faults injected while
the trial runs. Every case must end with ``valid: false``, its reasons and a readable bag,
or, for a disturbance that only spoils a hold, with that hold rejected and run again.
"""

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from ros_probe import call, probe_node
from trial_config import CLOCK_LAG_LIMIT_S, PHASES, REAL_TIME_FACTOR, SETTLE_S, sim_config
from trial_nodes import STEPS, markers, start_extra_rig

from tendon_grasp_ros.bag.reader import read_bag
from tendon_grasp_ros.bag.run_info import PHASE_TOPIC
from tendon_grasp_ros.common.ros_env import ros_environment
from tendon_grasp_ros.experiment.request import TrialRequest
from tendon_grasp_ros.experiment.sequencer import GRAPH_TAIL_S
from tendon_grasp_ros.hardware.sim.rig import MAX_LAG_WALL_S
from tendon_grasp_ros.trial_processes.trial import run_trial

rclpy = pytest.importorskip("rclpy")

pytestmark = pytest.mark.rig  # starts ROS processes or joins DDS

CONTROL_PERIOD_S = 0.01
#: The news-to-abort bound: two control periods, plus one tick of the simulated clock the
#: experiment node keeps (/clock moves in steps of 5 ms of simulated time), since both the
#: news and the abort are timed on that clock.
ABORT_BOUND_S = 2 * CONTROL_PERIOD_S + 0.005
#: The reason of a hold whose stream a busy machine thinned (hold_validation.check_hold).
THIN_STREAM = r"\d+ (tension|JR3) samples in [\d.]+ s, expected about \d+ at \d+ Hz"


@pytest.fixture(scope="module")
def ros():
    """An rclpy node of this test, spun in a thread, to inject faults as an operator would."""
    with probe_node("test_trial_integrity") as node:
        yield node


def set_rig_param(node, name: str, value) -> None:
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    res = call(node, SetParameters, "/sim_rig/set_parameters", req)
    assert res.results[0].successful, res.results[0].reason


class Trial:
    """``run_trial`` of the nodes engine in a thread; progress and abort events kept with
    their wall times, and a hook called once at a chosen step and phase."""

    def __init__(self, tmp_path: Path, name: str, at=None, hook=None, **kw) -> None:
        self.rig_id = f"test-{name}-{os.getpid()}"
        self.req = TrialRequest(
            max_steps=STEPS,
            real_time_factor=REAL_TIME_FACTOR,
            clock_lag_limit_s=CLOCK_LAG_LIMIT_S,
            output_dir=str(tmp_path / "runs"),
            bag_name=name,
            sim_config=kw.pop("sim", "") or sim_config(tmp_path, name, noise=False),
            ramp_up_s=PHASES[0],
            hold_s=PHASES[1],
            ramp_down_s=PHASES[2],
            timeout_s=240.0,
            rig_id=self.rig_id,
            settle_s=SETTLE_S,
            **kw.pop("params", {}),
            **kw,
        )
        self.at, self.hook = at, hook
        self.hook_at: float | None = None
        self.abort_at: float | None = None
        self.aborts: list = []
        self.result: dict | None = None
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _progress(self, info: dict) -> None:
        if info.get("event") == "abort":
            self.abort_at = self.abort_at or time.monotonic()
            self.aborts.append(info["reasons"])
            return
        step, phase = self.at or (None, None)
        due = self.hook and self.hook_at is None and info["step"] >= step
        if due and (phase is None or info["phase"] == phase):
            self.hook_at = time.monotonic()
            threading.Thread(target=self.hook, args=(self,), daemon=True).start()

    def _run(self) -> None:
        try:
            self.result = run_trial(self.req, self._progress)
        except BaseException as err:  # reported by wait()
            self.error = err

    def run(self) -> dict:
        self.thread.start()
        self.thread.join(timeout=300.0)
        assert not self.thread.is_alive(), "the trial did not end in 300 s"
        if self.error is not None:
            raise self.error
        return self.result


def assert_invalid_with_readable_bag(r: dict, *words: str) -> None:
    assert r["valid"] is False and r["state"] == "aborted", r["reasons"]
    text = " ".join(r["reasons"])
    for w in words:
        assert w in text, r["reasons"]
    bag = read_bag(r["bag"])
    assert not bag.truncated and not getattr(bag, "damage", [])
    assert json.loads((Path(r["bag"]) / "result.json").read_text())["valid"] is False
    first_abort = next(m for _, m in markers(r["bag"]) if m["phase"] == "aborted")
    assert first_abort["reasons"] == r["reasons"][: len(first_abort["reasons"])]


def fault_to_abort_s(bag_dir: str) -> float:
    """From the first controller state with a fault reaching the experiment node during the
    trial (its log time, on the node's clock; the pre-flight's e-stop before the trial's
    first step is not one) to the abort it decided (the 'aborted' marker's time)."""
    bag = read_bag(bag_dir, ["/tension_controller/state", PHASE_TOPIC])
    begun_ns = min(t for t, m in bag.decode(PHASE_TOPIC) if json.loads(m.data)["step"] >= 0)
    fault_ns = min(
        t
        for t, m in bag.decode("/tension_controller/state")
        if json.loads(m.data)["fault"] and t >= begun_ns
    )
    abort_t = min(m["t"] for _, m in markers(bag_dir) if m["phase"] == "aborted")
    return abort_t - fault_ns * 1e-9


def test_emergency_stop_mid_trial_fails_the_demo(ros, tmp_path):
    """The demo as a user runs it; an e-stop from another node during step 3."""
    from std_srvs.srv import Trigger

    out = tmp_path / "runs"
    env = ros_environment()
    demo = subprocess.Popen(
        [sys.executable, "-m", "tendon_grasp_ros.cli", "demo", "--steps", str(STEPS),
         "--out", str(out), "--no-progress", "--real-time-factor", str(REAL_TIME_FACTOR),
         "--clock-lag-limit-s", str(CLOCK_LAG_LIMIT_S)],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        start_new_session=True,
    )  # fmt: skip
    try:
        progress = []
        from std_msgs.msg import String

        sub = ros.create_subscription(
            String, "/experiment/progress", lambda m: progress.append(json.loads(m.data)), 10
        )
        deadline = time.monotonic() + 120.0
        while not any(p["step"] >= 2 and p["state"] == "running" for p in progress):
            assert demo.poll() is None, demo.stdout.read()
            assert time.monotonic() < deadline, "the demo trial never reached step 3"
            time.sleep(0.02)
        ros.destroy_subscription(sub)
        res = call(ros, Trigger, "/tension_controller/emergency_stop", Trigger.Request())
        assert res.success
        text, _ = demo.communicate(timeout=120.0)
    finally:
        if demo.poll() is None:
            os.killpg(demo.pid, signal.SIGINT)
            demo.wait(timeout=30.0)
    assert demo.returncode == 1, text
    assert "INVALID" in text and "emergency stop" in text, text
    bag = next(p for p in out.iterdir() if p.is_dir() and p.name != "logs")
    r = json.loads((bag / "result.json").read_text())
    assert_invalid_with_readable_bag(r, "controller fault")
    assert -1e-3 <= fault_to_abort_s(str(bag)) <= ABORT_BOUND_S


FINGER_1 = [f"f1_t{k}" for k in range(1, 7)]


@pytest.mark.parametrize(
    "fault, value, words",
    [
        ("fault_broken_tendons", ["f1_t2"], "controller fault"),
        # Frozen cells of every tendon of finger 1, with the load cells' noise on: the
        # drivers flag each frozen cell in its next telemetry frame.
        ("fault_frozen_load_cells", FINGER_1, "driver reports LoadCellStale"),
    ],
)
def test_a_rig_fault_mid_trial_aborts_it(ros, tmp_path, fault, value, words):
    name = fault.split("_")[1]
    trial = Trial(
        tmp_path, name, at=(2, "ramp_up"), hook=lambda t: set_rig_param(ros, fault, value),
        sim=sim_config(tmp_path, name, noise=True),
    )  # fmt: skip
    r = trial.run()
    assert trial.hook_at is not None
    assert_invalid_with_readable_bag(r, words)
    assert -1e-3 <= fault_to_abort_s(r["bag"]) <= ABORT_BOUND_S


def node_pid(module: str, argument: str) -> int:
    """The pid of the process running ``tendon_grasp_ros.nodes.<module>`` with ``argument``
    among its command-line arguments (one the trial gave it alone; ``name:=value`` matches
    the value quoted too, as the trial passes a string)."""
    name, _, value = argument.partition(":=")
    wanted = {argument.encode(), f"{name}:='{value}'".encode()}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                cmd = (entry / "cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            if f"tendon_grasp_ros.nodes.{module}".encode() in cmd and wanted & set(cmd):
                return int(entry.name)
    raise AssertionError(f"no {module} process with {argument}")


def sim_rig_pid(rig_id: str) -> int:
    return node_pid("sim_rig", f"sim_rig:rig_id:={rig_id}")


def test_killing_the_rig_mid_trial_aborts_within_a_second(tmp_path):
    def kill(trial: Trial) -> None:
        pid = sim_rig_pid(trial.rig_id)
        trial.killed_at = time.monotonic()
        os.kill(pid, signal.SIGKILL)

    trial = Trial(tmp_path, "killed", at=(2, "hold"), hook=kill)
    r = trial.run()
    # Whichever check notices first (the wall-clock liveness, or the last simulated second
    # short of controller cycles) gives the reason; the abort must come within a second.
    assert_invalid_with_readable_bag(r)
    assert trial.abort_at is not None
    assert trial.abort_at - trial.killed_at < 1.0


def test_a_machine_that_does_not_keep_up_with_real_time_invalidates_the_trial(tmp_path):
    """The rig process held up again and again (SIGSTOP 0.25 s, SIGCONT 0.05 s: a machine
    too busy to run it). Each hold-up is shorter than the wall-clock liveness limit (0.5 s),
    so no stream is silent for long; but the rig cannot catch up on them, falls more than
    its 0.5 s behind the wall clock and gives that time up. It says so in /diagnostics and
    the trial is invalid."""

    def hold_up(trial: Trial) -> None:
        pid = sim_rig_pid(trial.rig_id)
        for _ in range(6):
            os.kill(pid, signal.SIGSTOP)
            try:
                time.sleep(0.25)
            finally:
                os.kill(pid, signal.SIGCONT)
            time.sleep(0.05)

    trial = Trial(tmp_path, "held_up", at=(1, "hold"), hook=hold_up)
    r = trial.run()
    assert trial.hook_at is not None
    assert_invalid_with_readable_bag(r, "gave up", "did not keep up")
    bag = read_bag(r["bag"], ["/diagnostics", "/sim_rig/state"])
    states = [json.loads(m.data) for _, m in bag.decode("/sim_rig/state")]
    # Time the rig gave up before the recording began (a busy machine while the nodes
    # start) is its baseline, as the experiment node takes it; the hold-ups add to it.
    given_up0 = states[0]["given_up_s"]
    assert max(s["given_up_s"] for s in states) - given_up0 > MAX_LAG_WALL_S
    clock = [
        (st.level, {kv.key: kv.value for kv in st.values})
        for _, m in bag.decode("/diagnostics")
        for st in m.status
        if st.name == "sim_rig: clock"
    ]
    assert clock
    for level, values in clock:  # ERROR exactly while the rig says it lags
        assert (level == 2) == (values["lagging"] == "True"), (level, values)
        assert level in (0, 2), (level, values)
    # The give-up of the hold-ups shows as ERROR.
    assert any(lvl == 2 and float(v["given_up_s"]) > given_up0 for lvl, v in clock), clock


def test_a_recorder_held_up_mid_trial_invalidates_it(tmp_path):
    """The experiment node (the sequencer and the recorder) stopped for 2 s of wall time
    during a hold (SIGSTOP, then SIGCONT), the rig running on without it: the trial is
    aborted and invalid, the node naming itself as what stood still, the bag readable, and its
    counts against the rig's hold nothing the rig did not publish. (The rig's messages of
    the stop reach the bag once the node runs again, up to its readers' depth; it aborts at
    once and stops recording, so no loss shows in the span its states cover.)"""

    def hold_up(trial: Trial) -> None:
        pid = node_pid("experiment_node", f"bag_name:={trial.req.bag_name}")
        os.kill(pid, signal.SIGSTOP)
        try:
            time.sleep(2.0)
        finally:
            os.kill(pid, signal.SIGCONT)

    trial = Trial(tmp_path, "recorder_held_up", at=(1, "hold"), hook=hold_up)
    r = trial.run()
    assert trial.hook_at is not None
    # the silence is the node's own, and said to be
    assert_invalid_with_readable_bag(r, "this node stood still")
    losses = r["recording_losses"]
    for topic in ("/tendons/tension", "/tendons/motor_command", "/jr3/wrench"):
        published, recorded = losses[topic]
        assert published >= recorded, (topic, losses)


@pytest.mark.parametrize("when", ["before", "during"])
def test_a_second_rig_on_the_domain_is_refused(tmp_path, when):
    extra_id = f"extra-{when}-{os.getpid()}"
    extra = [start_extra_rig(tmp_path, extra_id)] if when == "before" else []
    try:
        hook = (
            (lambda t: extra.append(start_extra_rig(tmp_path, extra_id))) if extra == [] else None
        )
        trial = Trial(tmp_path, f"second_{when}", at=(1, None), hook=hook)
        r = trial.run()
    finally:
        for p in extra:
            p.stop()
    # Before: refused as soon as the foreign rig is seen (its id is not the trial's, or it
    # doubles the rig's publishers); during: the running trial is aborted (the second
    # rig's /clock or its start-up load may trip another check first: it is named anyway).
    words = ("start refused",) if when == "before" else ("more than one",)
    assert_invalid_with_readable_bag(r, *words)
    text = " ".join(r["reasons"])
    assert extra_id in text and trial.rig_id in text, r["reasons"]
    if when == "before":
        assert r["holds_used"] == 0  # never enabled


def test_a_stray_clock_ahead_mid_trial_aborts_at_the_jump(ros, tmp_path):
    """Another node publishes /clock 30 s ahead of the rig's during a hold (a second rig's
    clock, as one started later at a slower factor has it): the experiment node aborts at
    its first tick on the jumped time, naming the jump (before, the tick ran the plan to its
    end and the next one went back)."""
    from rosgraph_msgs.msg import Clock

    latest, made = {}, []
    sub = ros.create_subscription(Clock, "/clock", lambda m: latest.update(t=m.clock), 10)

    def stray(trial: Trial) -> None:
        # (made now: a second /clock publisher before the start would refuse it)
        made.append(pub := ros.create_publisher(Clock, "/clock", 10))
        deadline = time.monotonic() + 10.0
        while ("t" not in latest or pub.get_subscription_count() < 2) and (
            time.monotonic() < deadline
        ):
            time.sleep(0.01)  # the rig's clock seen, the experiment node matched
        for _ in range(50):  # half a second of a second clock, 30 s ahead
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = latest["t"].sec + 30, latest["t"].nanosec
            pub.publish(msg)
            time.sleep(0.01)

    try:
        trial = Trial(tmp_path, "stray_clock", at=(1, "hold"), hook=stray)
        r = trial.run()
        ended_at = time.monotonic()
    finally:
        for pub in made:
            ros.destroy_publisher(pub)
        ros.destroy_subscription(sub)
    assert trial.hook_at is not None and made
    assert_invalid_with_readable_bag(r, "the clock jumped ahead by")
    jump = next(x for x in r["reasons"] if x.startswith("the clock jumped ahead by"))
    assert 29.5 < float(jump.split()[5]) < 30.5, jump
    # the plan never stepped to the jumped time: no hold of a later step was begun
    holds = [m["step"] for _, m in markers(r["bag"]) if m["phase"] == "hold"]
    assert max(holds) <= 1, holds
    # and the trial ended on the rig's time: its tail, not the 30 s to the jumped time
    tail_wall_s = (GRAPH_TAIL_S + 2.0) / REAL_TIME_FACTOR
    assert ended_at - trial.abort_at < tail_wall_s + 10.0, ended_at - trial.abort_at
    print("reasons:", r["reasons"], f"ended {ended_at - trial.abort_at:.1f} s after the abort")


def test_a_spoiled_hold_is_rejected_and_run_again(ros, tmp_path):
    """A short JR3 overload (someone leans on the object) during one hold: that hold does
    not count, the step runs again, and the run stays valid."""

    def bump(trial: Trial) -> None:
        set_rig_param(ros, "fault_external_wrench", [0.0, 0.0, 400.0, 0.0, 0.0, 0.0])
        time.sleep(0.03)
        set_rig_param(ros, "fault_external_wrench", [0.0] * 6)

    trial = Trial(
        tmp_path, "bumped", at=(2, "hold"), hook=bump,
        params={"saturation_abort_s": 1.0, "max_hold_retries": 3},
    )  # fmt: skip
    r = trial.run()
    assert r["valid"], r["reasons"]
    assert r["retries"] >= 1
    rejected = r["online_rejected_holds"]
    spoiled = [h for h in rejected if any("saturated" in x for x in h["reasons"])]
    assert [(h["step"], h["attempt"]) for h in spoiled] == [(2, 1)], rejected
    # A hold may also be rejected (and run again) because a busy machine thinned a stream
    # during it; for nothing else.
    for h in rejected:
        if h not in spoiled:
            assert all(re.fullmatch(THIN_STREAM, x) for x in h["reasons"]), rejected
    # the offline analysis judges the bag's holds as the experiment did
    offline = [(h["step"], h["attempt"], h["reasons"]) for h in r["rejected_holds"]]
    assert offline == [(h["step"], h["attempt"], h["reasons"]) for h in rejected]
    assert r["holds_used"] == STEPS
    attempts = [m.get("attempt") for _, m in markers(r["bag"]) if m["step"] == 2]
    assert 2 in attempts


def test_the_controller_refuses_setpoints_from_two_publishers(ros, tmp_path):
    """Two nodes sending set-points: the controller (which this test started) names them
    in its state and lets every tendon fall back to the pretension; refused that long, the
    session ends, and the one left is followed only after a new enable."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from std_srvs.srv import SetBool

    from tendon_grasp_ros.control import session_of
    from tendon_grasp_ros.nodes import ros_common as rc

    rig = start_extra_rig(tmp_path, f"setpoints-{os.getpid()}")
    names = [f"f{f}_t{t}" for f in (1, 2) for t in range(1, 7)]
    tension, state = {}, {}
    subs = [
        ros.create_subscription(
            JointState, "/tendons/tension",
            lambda m: tension.update(zip(m.name, m.effort)), 10,
        ),
        ros.create_subscription(
            String, "/tension_controller/state",
            lambda m: state.update(json.loads(m.data)), rc.LATCHED_QOS,
        ),
    ]  # fmt: skip
    first = ros.create_publisher(JointState, "/tendons/setpoint", 10)
    second_node = rclpy.create_node("test_second_setpoints", context=ros.context)
    second = None
    stop = threading.Event()
    session = [""]  # the set-point session of the enable below: both senders carry it

    def send() -> None:
        while not stop.is_set():
            for pub in (first, second):
                if pub is not None:
                    sp = rc.joint_state(names, [5.0] * len(names), 0.0, frame_id=session[0])
                    pub.publish(sp)
            time.sleep(0.02)

    sender = threading.Thread(target=send, daemon=True)
    sender.start()

    def wait(predicate, what: str, timeout_s: float = 20.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not predicate():
            assert time.monotonic() < deadline, f"{what}; state {state}, tension {tension}"
            time.sleep(0.02)

    try:
        enabled = call(ros, SetBool, "/tension_controller/enable", SetBool.Request(data=True))
        assert enabled.success, enabled.message
        session[0] = session_of(enabled.message)
        wait(lambda: tension.get("f1_t1", 0.0) > 4.5, "the set-points were not followed")
        second = second_node.create_publisher(JointState, "/tendons/setpoint", 10)
        wait(lambda: len(state.get("setpoint_publishers", [])) == 2, "two publishers unseen")
        assert "/test_second_setpoints" in state["setpoint_publishers"]
        wait(lambda: tension["f1_t1"] < 1.5, "the tendons did not fall back to the pretension")
        # refused for longer than session_timeout_s: the session is over, one publisher left
        # is not followed until a new enable (the conflict is not resolved silently)
        wait(lambda: state.get("session_open") is False, "the session did not end")
        second_node.destroy_publisher(second)
        second = None
        wait(lambda: len(state.get("setpoint_publishers", [])) == 1, "one publisher unseen")
        time.sleep(0.3)
        assert tension["f1_t1"] < 1.5, "followed without a new session"
        enabled = call(ros, SetBool, "/tension_controller/enable", SetBool.Request(data=True))
        assert enabled.success, enabled.message
        session[0] = session_of(enabled.message)
        wait(lambda: tension["f1_t1"] > 4.5, "one publisher again, but not followed")
    finally:
        stop.set()
        sender.join(timeout=2.0)
        call(ros, SetBool, "/tension_controller/enable", SetBool.Request(data=False))
        for sub in subs:
            ros.destroy_subscription(sub)
        ros.destroy_publisher(first)
        second_node.destroy_node()
        rig.stop()
