"""sim_rig as a separate process, watched over DDS from this process.

Every wait is a condition wait with a wall-clock bound; the module starts one sim_rig for
its tests (and the SIGINT test one of its own) and always stops it (SIGINT, then SIGKILL
after a timeout); the tests pass in any order. Budget: well under 60 s.
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterator

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from realtime_probe import fifo_allowed
from rig_watch import CALL_TIMEOUT_S, NAMES, RigWatcher, SimRigProcess
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger
from waits import wait_for

from tendon_grasp_ros.control import session_of

pytestmark = pytest.mark.rig  # starts ROS processes or joins DDS

DISCOVERY_TIMEOUT_S = CALL_TIMEOUT_S
RATE_WINDOW_S = 3.0
RATE_TOL = 0.2  # +-20 %
TENSION_RATE_HZ = 100.0
JR3_RATE_HZ = 500.0  # configured on the command line below
TRACK_TOL = 0.05  # tension within 5 % of the set-point after tracking
BEST_EFFORT = ReliabilityPolicy.BEST_EFFORT
WATCHED = [
    ("/tendons/tension", JointState),
    ("/tendons/motor_command", JointState),
    ("/tendons/controller_state", Float64MultiArray),
    ("/jr3/wrench", WrenchStamped),
    ("/diagnostics", DiagnosticArray),
    ("/clock", Clock),
]
CLOCK_TICK_NS = 5_000_000  # /clock's tick at real time: 200 a simulated second


@pytest.fixture(scope="module")
def rig() -> Iterator[tuple[SimRigProcess, RigWatcher]]:
    proc = SimRigProcess(
        "--real-time-factor",
        "1.0",  # an option: wins over the parameter below
        "--ros-args",
        "-p",
        f"jr3_node:publish_rate_hz:={JR3_RATE_HZ}",
        "-p",
        "sim_rig:grasp:=grasp_2",  # the rig's settings are ROS parameters too
        "-p",
        "sim_rig:real_time_factor:=3.0",
    )
    watcher = None
    try:
        proc.wait_ready()
        watcher = RigWatcher("rig_watcher", WATCHED)
        assert wait_for(
            lambda: watcher.arrivals("/tendons/tension", 0) and watcher.arrivals("/jr3/wrench", 0),
            DISCOVERY_TIMEOUT_S,
        ), "no data over DDS"
        yield proc, watcher
    finally:
        if watcher is not None:
            watcher.close()
        proc.stop()


def rate_hz(samples: list[tuple[float, object]]) -> float:
    """Rate on the publisher's stamps: immune to delivery bursts on a loaded machine."""
    t = [stamp_s(m) for _, m in samples]
    return (len(t) - 1) / (t[-1] - t[0])


def stamp_s(msg: object) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def test_streams_have_rates_names_units_and_increasing_stamps(rig) -> None:
    _, w = rig
    t0 = time.monotonic()
    wait_for(lambda: time.monotonic() - t0 > RATE_WINDOW_S, RATE_WINDOW_S + 1)
    tension, wrench = w.arrivals("/tendons/tension", t0), w.arrivals("/jr3/wrench", t0)
    arrived = len(w.arrivals("/tendons/tension", t0 + 0.5)) / (time.monotonic() - t0 - 0.5)
    assert arrived == pytest.approx(TENSION_RATE_HZ, rel=2 * RATE_TOL)  # as delivered
    assert rate_hz(tension) == pytest.approx(TENSION_RATE_HZ, rel=RATE_TOL)
    assert rate_hz(w.arrivals("/tendons/motor_command", t0)) == pytest.approx(
        TENSION_RATE_HZ, rel=RATE_TOL
    )
    # The JR3 shares its process with the simulator: 650-700 Hz of 1 kHz on a quiet machine,
    # 356 of 500 Hz beside two busy processes (bench/bench_loop_timing.py measures it);
    # here only that it streams at a good part of its rate, never above it.
    assert 0.5 * JR3_RATE_HZ <= rate_hz(wrench) <= (1 + RATE_TOL) * JR3_RATE_HZ
    msg = tension[-1][1]
    assert list(msg.name) == NAMES and len(msg.effort) == len(NAMES)
    assert all(-0.5 < e < 0.5 for e in msg.effort)  # disabled: slack tendons, ~0 N
    for samples in (tension, wrench):
        stamps = np.array([stamp_s(m) for _, m in samples])
        assert np.all(np.diff(stamps) > 0)
        assert abs(stamps[-1] - time.time()) < 5.0  # epoch-based, not simulator-relative
    assert wrench[-1][1].header.frame_id == "jr3_sensor"
    state = w.arrivals("/tendons/controller_state", t0)[-1][1]
    assert [d.size for d in state.layout.dim] == [5, len(NAMES)]
    assert state.layout.dim[0].label == "setpoint_n,error_n,integral_a,output_a,saturated"
    diag = [s.name for _, m in w.arrivals("/diagnostics", 0) for s in m.status]
    assert "tension_controller: loop" in diag and "jr3_node: sensor" in diag
    # /clock: whole ticks of 5 ms on the wire, in order, about 200 a second at real time
    clock = [m.clock.sec * 1_000_000_000 + m.clock.nanosec for _, m in w.arrivals("/clock", t0)]
    assert clock and all(t % CLOCK_TICK_NS == 0 for t in clock)
    assert np.all(np.diff(clock) > 0)
    ticks = (clock[-1] - clock[0]) // CLOCK_TICK_NS
    assert len(clock) - 1 == pytest.approx(ticks, rel=RATE_TOL)  # few ticks passed at once
    assert ticks / RATE_WINDOW_S == pytest.approx(200.0, rel=RATE_TOL)


def test_enable_setpoint_follow_and_emergency_stop(rig) -> None:
    proc, w = rig
    assert proc.proc.poll() is None, "".join(proc.log[-30:])
    enabled = w.call(SetBool, "/tension_controller/enable", SetBool.Request(data=True))
    assert enabled.success, enabled.message
    target = {NAMES[0]: 5.0, NAMES[7]: 3.0}
    msg = JointState(name=list(target), effort=list(target.values()))
    msg.header.frame_id = session_of(enabled.message)  # the session the enable opened

    def tracked() -> bool:
        w.setpoint.publish(msg)
        recent = w.arrivals("/tendons/tension", time.monotonic() - 0.2)
        if not recent:
            return False
        e = recent[-1][1].effort
        return all(abs(e[NAMES.index(n)] - v) <= TRACK_TOL * v for n, v in target.items())

    assert wait_for(tracked, 5.0, poll_s=0.05), "tension did not follow the set-point"
    last = w.arrivals("/tendons/tension", time.monotonic() - 0.2)[-1][1].effort
    assert last[1] == pytest.approx(1.0, rel=TRACK_TOL)  # others held at the pretension
    cmd = w.arrivals("/tendons/motor_command", time.monotonic() - 0.2)[-1][1].effort
    assert cmd[0] == pytest.approx(0.5, rel=0.1)  # 5 N x 6 mm / 0.06 N m/A
    assert w.call(Trigger, "/tension_controller/emergency_stop", Trigger.Request()).success
    t1 = time.monotonic()
    assert wait_for(
        lambda: any(
            all(c == 0.0 for c in m.effort) for _, m in w.arrivals("/tendons/motor_command", t1)
        ),
        2.0,
    )
    again = w.call(SetBool, "/tension_controller/enable", SetBool.Request(data=True))
    assert not again.success and "emergency stop" in again.message  # latched
    assert "/tension_controller/clear_fault and /tension_controller/enable" in again.message
    assert w.call(Trigger, "/tension_controller/clear_fault", Trigger.Request()).success


def test_a_best_effort_setpoint_publisher_drives_the_tendons(rig) -> None:
    """The controller's set-point subscription is best effort: it takes the set-points of
    a best-effort publisher (a joystick, ``ros2 topic pub`` with its default QoS) too."""
    _, w = rig
    # the only set-point publisher (two would be refused as a second experiment)
    pub = w.replace_setpoint(QoSProfile(depth=10, reliability=BEST_EFFORT))
    try:
        enabled = w.call(SetBool, "/tension_controller/enable", SetBool.Request(data=True))
        assert enabled.success, enabled.message
        name, target = NAMES[2], 4.0
        msg = JointState(name=[name], effort=[target])
        msg.header.frame_id = session_of(enabled.message)

        def tracked() -> bool:
            pub.publish(msg)
            recent = w.arrivals("/tendons/tension", time.monotonic() - 0.2)
            return bool(recent) and abs(recent[-1][1].effort[2] - target) <= TRACK_TOL * target

        assert wait_for(tracked, 10.0, poll_s=0.05), "a best-effort set-point was not followed"
    finally:
        w.call(SetBool, "/tension_controller/enable", SetBool.Request(data=False))
        w.replace_setpoint(10)  # the watcher's reliable one again


def test_the_jr3_bias_service_removes_the_sensor_offset(rig) -> None:
    """Before a tare the wrench carries the sensor's offset (the simulated JR3's
    ``force_bias_n``, fz 1.5 N in config/sim.yaml, as the README says); ``/jr3_node/bias``
    answers with the bias it took, in plain numbers, and the stream reads about zero."""
    _, w = rig
    w.call(SetBool, "/tension_controller/enable", SetBool.Request(data=False))

    def slack() -> bool:  # disabled: every tendon near 0 N, the object unloaded
        recent = w.arrivals("/tendons/tension", time.monotonic() - 0.2)
        return bool(recent) and max(abs(e) for e in recent[-1][1].effort) < 0.3

    assert wait_for(slack, 5.0, poll_s=0.05), "the tendons did not go slack"

    def mean_fz(t0: float) -> float:
        assert wait_for(lambda: len(w.arrivals("/jr3/wrench", t0)) >= 50, 5.0), "no wrench"
        return float(np.mean([m.wrench.force.z for _, m in w.arrivals("/jr3/wrench", t0)][:50]))

    # The first samples to arrive after the tendons read slack can still carry some load (a
    # suite run beside two busy processes read 1.71 N in them, and the tare's 50 samples
    # taken later 1.50 N: late deliveries or the object still unloading): the offset is what
    # the stream reads once two consecutive means of 50 samples agree.
    means = [mean_fz(time.monotonic())]
    deadline = time.monotonic() + 5.0
    while len(means) < 2 or abs(means[-1] - means[-2]) > 0.03:
        assert time.monotonic() < deadline, f"the wrench did not settle: fz means {means}"
        means.append(mean_fz(time.monotonic()))
    before = means[-1]
    assert before == pytest.approx(1.5, abs=0.3)  # the offset, untared
    res = w.call(Trigger, "/jr3_node/bias", Trigger.Request())
    assert res.success, res.message
    found = re.search(r"force \[([^\]]*)\] N", res.message)
    assert found and "np." not in res.message, res.message
    force = [float(x) for x in found.group(1).split(",")]
    assert force[2] == pytest.approx(before, abs=0.1), res.message  # what was taken off
    after = mean_fz(time.monotonic() + 0.05)
    assert abs(after) < 0.1, after


def test_the_controller_is_a_managed_node_over_dds(rig) -> None:
    """What `ros2 lifecycle set /tension_controller deactivate` does: the motors go to zero,
    the commands stop, enable is refused until it is activated again."""
    from lifecycle_msgs.msg import State, Transition
    from lifecycle_msgs.srv import ChangeState, GetState

    proc, w = rig

    def state() -> int:
        res = w.call(GetState, "/tension_controller/get_state", GetState.Request())
        return res.current_state.id

    def commands(since: float) -> list:
        return [m.effort for _, m in w.arrivals("/tendons/motor_command", since)]

    def change(transition: int) -> bool:
        req = ChangeState.Request()
        req.transition.id = transition
        return w.call(ChangeState, "/tension_controller/change_state", req).success

    assert state() == State.PRIMARY_STATE_ACTIVE  # sim_rig configured and activated it
    enabled = w.call(SetBool, "/tension_controller/enable", SetBool.Request(data=True))
    assert enabled.success, enabled.message
    msg = JointState(name=[NAMES[0]], effort=[4.0])
    msg.header.frame_id = session_of(enabled.message)

    def driven() -> bool:
        w.setpoint.publish(msg)
        return any(c[0] > 0.1 for c in commands(time.monotonic() - 0.1))

    assert wait_for(driven, 5.0, poll_s=0.05), "the motor was not driven"
    assert change(Transition.TRANSITION_DEACTIVATE)
    t1 = time.monotonic()
    assert state() == State.PRIMARY_STATE_INACTIVE
    # its last command is zero on every motor, and then none comes
    assert wait_for(lambda: any(not any(c) for c in commands(t1 - 0.05)), 2.0)
    time.sleep(0.3)
    late = commands(time.monotonic() - 0.2)
    assert late == [], f"{len(late)} commands while inactive"
    refused = w.call(SetBool, "/tension_controller/enable", SetBool.Request(data=True))
    assert not refused.success and "activate" in refused.message
    assert change(Transition.TRANSITION_ACTIVATE)
    assert state() == State.PRIMARY_STATE_ACTIVE
    t2 = time.monotonic()
    assert wait_for(lambda: len(commands(t2)) > 10, 5.0)
    # active again, the motors disabled until enabled again
    assert not any(any(c) for c in commands(t2))
    assert proc.proc.poll() is None


def test_the_rigs_settings_are_its_parameters(rig) -> None:
    from rcl_interfaces.srv import GetParameters

    proc, w = rig
    req = GetParameters.Request(names=["grasp", "real_time_factor", "study", "rig_id"])
    values = w.call(GetParameters, "/sim_rig/get_parameters", req).values
    assert values[0].string_value == "grasp_2"  # from -p sim_rig:grasp:=grasp_2
    assert values[1].double_value == 1.0  # --real-time-factor 1.0 won over the parameter
    assert values[2].string_value == ""  # the package's study
    assert values[3].string_value.startswith("sim-")
    assert any("grasp grasp_2, real-time factor 1.0" in line for line in proc.log), proc.log


def test_shuts_down_cleanly_on_sigint() -> None:
    """A rig of its own (the module's keeps running for the other tests, in any order)."""
    proc = SimRigProcess("--real-time-factor", "1.0")
    try:
        proc.wait_ready()
    finally:
        status = proc.stop()
    assert status == 0, "".join(proc.log[-20:])
    assert not any("Traceback" in line for line in proc.log), "".join(proc.log[-30:])
    # every log line, rclpy's and the drivers' Python logging alike, carries its time
    logged = [line for line in proc.log if line.startswith("[")]
    assert logged, "".join(proc.log)
    untimed = [line for line in logged if not re.match(r"\[[A-Z]+\] \[\d+\.\d+\] \[", line)]
    assert untimed == [], "".join(untimed)


def test_the_rig_process_takes_the_requested_real_time_priorities() -> None:
    """A trial's ``thread_priority`` 50 / ``process_priority`` 10 as the nodes engine hands
    them to the rig: the control loop and its CAN receive thread on SCHED_FIFO 50, the JR3
    stream on 49, every other thread of the process (the simulated rig's, the executor's,
    the middleware's) on 10, none left on normal scheduling; where the system refuses,
    every thread stays normal and the rig says so, and runs."""
    import contextlib
    import os

    from tendon_grasp_ros.trial_processes.trial import rig_priority_args

    proc = SimRigProcess("--real-time-factor", "1.0", "--ros-args", *rig_priority_args(50, 10))
    try:
        proc.wait_ready()
        pid = proc.proc.pid

        def policies() -> list[tuple[int, int]]:
            out = []
            for tid in map(int, os.listdir(f"/proc/{pid}/task")):
                with contextlib.suppress(ProcessLookupError):  # a thread that just ended
                    out.append((os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority))
            return out

        if fifo_allowed():
            # the CAN receive thread takes its priority on its first frame: wait for it
            assert wait_for(lambda: sum(p == (os.SCHED_FIFO, 50) for p in policies()) >= 2, 10.0)
            seen = policies()
            assert all(policy == os.SCHED_FIFO for policy, _ in seen), seen
            counts = {prio: sum(p == prio for _, p in seen) for prio in (50, 49, 10)}
            assert counts[50] == 2 and counts[49] == 1, seen  # loop + CAN receive; JR3 stream
            assert counts[10] == len(seen) - 3 and counts[10] >= 3, seen
        else:
            assert all(policy == os.SCHED_OTHER for policy, _ in policies())
            assert any("real-time priority" in line and "refused" in line for line in proc.log)
    finally:
        status = proc.stop()
    assert status == 0, "".join(proc.log[-20:])
