"""Faults injected into a sim_rig process through the parameters of its ``sim_rig`` node.

The module starts its own sim_rig (so the controller it enables is its own), sets the fault
parameters over DDS as ``ros2 param set`` would send them, and watches the effect over DDS:
the controller trips (every motor command 0, the fault in /diagnostics), the JR3 saturates,
frames are lost; ``/sim_rig/clear_faults`` clears. Every wait has a wall-clock bound; the
rig is always stopped (SIGINT, then SIGKILL). Budget: about 40 s.
"""

from __future__ import annotations

import json
import re
import time
from collections.abc import Iterator

import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rig_watch import CALL_TIMEOUT_S, NAMES, RigWatcher, SimRigProcess
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger
from waits import wait_for

from tendon_grasp_ros.control import session_of

pytestmark = pytest.mark.rig  # starts ROS processes or joins DDS

TRIP_TIMEOUT_S = 5.0  # fault -> zero commands and the fault in /diagnostics (~1 Hz)
VICTIM = "f1_t3"
#: The watchdog's fault when every channel went stale together (motor_array.stale_telemetry).
HOST_STALL = r"telemetry of every tendon \(12\) older than [\d.]+ s"
MOTOR_ARRAY = "tension_controller: motor array"


def cli_value(text: str) -> ParameterValue:
    """The ParameterValue ``ros2 param set NODE NAME TEXT`` sends: the type guessed from
    the YAML of ``text`` (so ``[]`` is an empty bool array, ``[0, 0, 500]`` integers)."""
    t, v = ParameterType, yaml.safe_load(text)
    if isinstance(v, bool):
        return ParameterValue(type=t.PARAMETER_BOOL, bool_value=v)
    if isinstance(v, int):
        return ParameterValue(type=t.PARAMETER_INTEGER, integer_value=v)
    if isinstance(v, float):
        return ParameterValue(type=t.PARAMETER_DOUBLE, double_value=v)
    if isinstance(v, list):
        if all(isinstance(x, bool) for x in v):
            return ParameterValue(type=t.PARAMETER_BOOL_ARRAY, bool_array_value=v)
        if all(isinstance(x, int) for x in v):
            return ParameterValue(type=t.PARAMETER_INTEGER_ARRAY, integer_array_value=v)
        if all(isinstance(x, float) for x in v):
            return ParameterValue(type=t.PARAMETER_DOUBLE_ARRAY, double_array_value=v)
        if all(isinstance(x, str) for x in v):
            return ParameterValue(type=t.PARAMETER_STRING_ARRAY, string_array_value=v)
    return ParameterValue(type=t.PARAMETER_STRING, string_value=text)


class Probe(RigWatcher):
    """The rig's topics recorded with arrival times, and parameter and service calls."""

    #: the set-point session of the last enable (set-points carry it as their frame_id)
    session = ""

    def param_set(self, name: str, text: str) -> tuple[bool, str]:
        """``ros2 param set /sim_rig NAME TEXT``: (successful, reason)."""
        req = SetParameters.Request(parameters=[ParameterMsg(name=name, value=cli_value(text))])
        (result,) = self.call(SetParameters, "/sim_rig/set_parameters", req).results
        return result.successful, result.reason

    def param_get(self, node: str, name: str) -> object:
        (value,) = self.call(
            GetParameters, f"{node}/get_parameters", GetParameters.Request(names=[name])
        ).values
        return {
            ParameterType.PARAMETER_STRING: value.string_value,
            ParameterType.PARAMETER_STRING_ARRAY: list(value.string_array_value),
            ParameterType.PARAMETER_DOUBLE_ARRAY: list(value.double_array_value),
            ParameterType.PARAMETER_DOUBLE: value.double_value,
            ParameterType.PARAMETER_BOOL: value.bool_value,
        }[value.type]

    def motor_fault(self, t0: float) -> str | None:
        """The motor-array fault /diagnostics reported since ``t0`` (None: none)."""
        for msg in reversed(self.since("/diagnostics", t0)):
            for s in msg.status:
                if s.name == MOTOR_ARRAY and s.level == DiagnosticStatus.ERROR:
                    return s.message
        return None

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture(scope="module")
def rig() -> Iterator[tuple[SimRigProcess, Probe]]:
    proc = SimRigProcess("--grasp", "grasp_1", "--real-time-factor", "1.0")
    probe = None
    try:
        proc.wait_ready()
        probe = Probe(
            "fault_probe",
            [
                ("/tendons/tension", JointState),
                ("/tendons/motor_command", JointState),
                ("/jr3/wrench", WrenchStamped),
                ("/jr3/wrench_saturated", WrenchStamped),
                ("/diagnostics", DiagnosticArray),
                ("/sim_rig/state", String),
            ],
        )
        assert wait_for(
            lambda: probe.since("/tendons/tension", 0) and probe.since("/jr3/wrench", 0),
            CALL_TIMEOUT_S,
        ), "no data over DDS"
        yield proc, probe
    finally:
        if probe is not None:
            probe.close()
        assert proc.stop() == 0, "".join(proc.log[-30:])
        assert not any("Traceback" in line for line in proc.log), "".join(proc.log[-30:])


@pytest.fixture
def probe(rig) -> Iterator[Probe]:
    """The rig's probe; after the test every fault is cleared, the controller too."""
    proc, p = rig
    assert proc.proc.poll() is None, "".join(proc.log[-30:])
    yield p
    res = p.call(Trigger, "/sim_rig/clear_faults", Trigger.Request())
    assert res.success, res.message
    assert p.call(SetBool, "/tension_controller/enable", SetBool.Request(data=False)).success
    assert p.call(Trigger, "/tension_controller/clear_fault", Trigger.Request()).success


def enable_and_drive(p: Probe, target_n: float = 5.0) -> None:
    """Enable this module's controller and pull ``VICTIM`` to ``target_n`` (N): the tension
    there and the motor driven, at once. Right after a fault is cleared the telemetry may
    need a moment to be fresh again, and the controller may trip once more on it (stale
    telemetry): then its fault is cleared and it is enabled again, up to three times."""
    msg = JointState(name=[VICTIM], effort=[target_n])
    i = NAMES.index(VICTIM)

    def driving() -> bool:
        p.setpoint.publish(msg)
        now = time.monotonic()
        tension = p.since("/tendons/tension", now - 0.2)
        cmd = p.since("/tendons/motor_command", now - 0.2)
        return (
            bool(tension)
            and abs(tension[-1].effort[i] - target_n) < 0.1 * target_n
            and bool(cmd)
            and cmd[-1].effort[i] > 0.1
        )

    for _ in range(3):
        p.call(Trigger, "/tension_controller/clear_fault", Trigger.Request())
        # (a session an earlier test left open refuses a new enable: ended first)
        p.call(SetBool, "/tension_controller/enable", SetBool.Request(data=False))
        enabled = p.call(SetBool, "/tension_controller/enable", SetBool.Request(data=True))
        if not enabled.success:
            time.sleep(0.2)
            continue
        msg.header.frame_id = p.session = session_of(enabled.message)
        if wait_for(driving, 5.0, poll_s=0.05):
            return
    tension = [m.effort[i] for m in p.since("/tendons/tension", time.monotonic() - 1.0)]
    cmd = [m.effort[i] for m in p.since("/tendons/motor_command", time.monotonic() - 1.0)]
    raise AssertionError(
        f"the controller does not hold the set-point: {tension[-5:]} N, {cmd[-5:]} A, "
        f"fault {p.motor_fault(time.monotonic() - 3.0)!r}"
    )


def test_parameters_and_rig_id(rig) -> None:
    proc, p = rig
    rig_id = p.param_get("/sim_rig", "rig_id")
    assert rig_id.startswith("sim-") and rig_id.endswith(f"-{proc.proc.pid}")
    assert f"rig {rig_id}" in proc.ready_line
    assert p.param_get("/tension_controller", "rig_id") == rig_id
    assert p.param_get("/jr3_node", "rig_id") == rig_id
    for name in ("fault_broken_tendons", "fault_frozen_load_cells", "fault_silent_tendons"):
        assert p.param_get("/sim_rig", name) == []
    assert p.param_get("/sim_rig", "fault_external_wrench") == [0.0] * 6
    assert p.param_get("/sim_rig", "fault_bus_off") is False
    ok, reason = p.param_set("rig_id", "other")
    assert not ok and "read-only" in reason


def test_bad_values_are_refused_with_a_reason(probe: Probe) -> None:
    ok, reason = probe.param_set("fault_broken_tendons", "[f1_t3, f9_t9]")
    assert not ok and "'f9_t9'" in reason and "f1_t1" in reason and "f2_t6" in reason
    assert probe.param_get("/sim_rig", "fault_broken_tendons") == []  # nothing applied
    ok, reason = probe.param_set("fault_external_wrench", "[0.0, 1.0]")
    assert not ok and "6 finite numbers" in reason
    ok, reason = probe.param_set("fault_drop_probability", "1.5")
    assert not ok and "range" in reason
    # "none" as the CLI can write it: [] (an empty bool array) or ['']
    assert probe.param_set("fault_silent_tendons", "[]") == (True, "")
    assert probe.param_set("fault_silent_tendons", "['']") == (True, "")
    assert probe.param_get("/sim_rig", "fault_silent_tendons") == []


@pytest.mark.parametrize(
    ("name", "text", "reason"),
    [
        ("fault_broken_tendons", f"[{VICTIM}]", "tendon broken"),
        ("fault_frozen_load_cells", f"[{VICTIM}]", "driver reports LoadCellStale"),
        ("fault_silent_tendons", f"[{VICTIM}]", "silent or late|older than|stale"),
        ("fault_bus_off", "true", "no acknowledgement|older than|stale"),
    ],
    ids=["broken-tendon", "frozen-load-cell", "silent-tendon", "bus-off"],
)
def test_fault_trips_the_controller(probe: Probe, name: str, text: str, reason: str) -> None:
    for attempt in (1, 2):
        enable_and_drive(probe)
        t0 = time.monotonic()
        assert probe.param_set(name, text) == (True, "")
        # A new set-point after the fault: the current moves under a frozen reading.
        moved = JointState(name=[VICTIM], effort=[8.0])
        moved.header.frame_id = probe.session
        probe.setpoint.publish(moved)

        def tripped(t0=t0) -> bool:
            cmd = probe.since("/tendons/motor_command", t0)
            return bool(cmd) and all(e == 0.0 for e in cmd[-1].effort) and probe.motor_fault(t0)

        assert wait_for(tripped, TRIP_TIMEOUT_S), f"no trip; fault {probe.motor_fault(t0)!r}"
        fault = probe.motor_fault(t0)
        if attempt == 1 and name != "fault_bus_off" and re.fullmatch(HOST_STALL, fault):
            # Every channel went stale at once, none before the others (a host stall on a
            # busy machine tripped the watchdog before the fault showed): a true trip, but
            # not of this fault. Cleared, and the fault injected once more.
            assert probe.call(Trigger, "/sim_rig/clear_faults", Trigger.Request()).success
            continue
        break
    assert re.search(reason, fault), fault
    if name != "fault_bus_off":
        assert VICTIM in fault, fault
    again = probe.call(SetBool, "/tension_controller/enable", SetBool.Request(data=True))
    assert not again.success  # latched
    # an injected fault is taken away only by clear_faults
    ok, why = probe.param_set(name, "[]" if name != "fault_bus_off" else "false")
    assert not ok and "/sim_rig/clear_faults" in why, why
    res = probe.call(Trigger, "/sim_rig/clear_faults", Trigger.Request())
    assert res.success and name in res.message
    assert probe.param_get("/sim_rig", name) in ([], False)
    assert probe.call(Trigger, "/tension_controller/clear_fault", Trigger.Request()).success
    if name == "fault_broken_tendons":
        # Mended, the tendon is stretched by all its free-running spool wound up and yanks
        # the spool back: the drivers latch Overspeed until the next EnableAll, and
        # telemetry sent before they see it still reports it, which trips the controller.
        # One enable clears the latch (tripped or not).
        probe.call(SetBool, "/tension_controller/enable", SetBool.Request(data=True))
        time.sleep(0.2)
        off = probe.call(SetBool, "/tension_controller/enable", SetBool.Request(data=False))
        assert off.success, off.message
        assert probe.call(Trigger, "/tension_controller/clear_fault", Trigger.Request()).success
    enable_and_drive(probe)  # the rig is whole again


def test_external_wrench_beyond_full_scale_saturates_the_jr3(probe: Probe) -> None:
    t0 = time.monotonic()
    assert probe.param_set("fault_external_wrench", "[0, 0, 500, 0, 0, 0]") == (True, "")
    assert wait_for(lambda: len(probe.since("/jr3/wrench_saturated", t0)) > 10, 3.0)
    assert probe.param_get("/sim_rig", "fault_external_wrench") == [0, 0, 500.0, 0, 0, 0]
    sat = probe.since("/jr3/wrench_saturated", t0)[-1].wrench.force.z
    assert sat >= 199.0  # at the 200 N full scale
    assert probe.param_set("fault_external_wrench", "[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]")[0]
    t1 = time.monotonic() + 0.2
    assert wait_for(lambda: len(probe.since("/jr3/wrench", t1)) > 10, 3.0)
    assert not probe.since("/jr3/wrench_saturated", t1 + 0.1)


def test_drop_probability_loses_frames(probe: Probe) -> None:
    def lost() -> int:
        for msg in reversed(probe.since("/diagnostics", 0)):
            for s in msg.status:
                if s.name == MOTOR_ARRAY:
                    return int({kv.key: kv.value for kv in s.values}["frames_lost"])
        return 0

    before = lost()
    assert probe.param_set("fault_drop_probability", "0.2") == (True, "")
    assert wait_for(lambda: lost() > before + 50, 4.0, poll_s=0.1), "no frames lost"
    assert probe.param_set("fault_drop_probability", "0") == (True, "")
    assert probe.param_get("/sim_rig", "fault_drop_probability") == 0.0


def test_a_fault_change_is_on_the_rigs_state_at_once_with_the_rigs_time(probe: Probe) -> None:
    """/sim_rig/state goes out when a fault changes, not only every 0.25 s, with
    ``faults_changed_s``: when the fault acted on the rig's clock, which lies between the
    telemetry before the request and the telemetry after its answer."""

    def changes(t0: float) -> list[dict]:
        states = [json.loads(m.data) for m in probe.since("/sim_rig/state", t0)]
        return [s for s in states if s.get("faults_changed_s") is not None]

    def newest_stamp() -> float:
        st = probe.since("/tendons/tension", 0)[-1].header.stamp
        return st.sec + st.nanosec * 1e-9

    for action in ("set", "clear"):
        before_s, t0 = newest_stamp(), time.monotonic()
        seen = {s["faults_changed_s"] for s in changes(0)}
        if action == "set":
            assert probe.param_set("fault_drop_probability", "0.01") == (True, "")
        else:
            assert probe.call(Trigger, "/sim_rig/clear_faults", Trigger.Request()).success
        # the answer is in: three control periods of telemetry later, the newest stamp is
        # past the fault
        t1 = time.monotonic()
        assert wait_for(lambda t1=t1: len(probe.since("/tendons/tension", t1)) >= 3, 2.0)
        after_s = newest_stamp()
        # the first state with a new change time (one sent every 0.25 s just before the
        # change may arrive after t0 on a busy machine, with the change before it)

        def new(t0=t0, seen=seen) -> list[dict]:
            return [s for s in changes(t0) if s["faults_changed_s"] not in seen]

        assert wait_for(new, 2.0), "no state with the change"
        state = new()[0]
        assert before_s <= state["faults_changed_s"] <= after_s, (before_s, state, after_s)
        active = "fault_drop_probability=0.01" in state["faults"]
        assert active == (action == "set"), state["faults"]


def test_clear_faults_clears_every_fault(probe: Probe) -> None:
    assert probe.param_set("fault_silent_tendons", "[f2_t1, f1_t1]") == (True, "")
    assert probe.param_set("fault_frozen_load_cells", "[f1_t2]") == (True, "")
    assert probe.param_set("fault_external_wrench", "[0, 0, 500, 0, 0, 0]") == (True, "")
    res = probe.call(Trigger, "/sim_rig/clear_faults", Trigger.Request())
    assert res.success
    for part in ("fault_silent_tendons", "f2_t1", "fault_frozen_load_cells", "wrench"):
        assert part in res.message, res.message
    assert probe.param_get("/sim_rig", "fault_silent_tendons") == []
    assert probe.param_get("/sim_rig", "fault_external_wrench") == [0.0] * 6
    t0 = time.monotonic() + 0.2
    assert wait_for(lambda: len(probe.since("/jr3/wrench", t0)) > 10, 3.0)
    enable_and_drive(probe)  # every tendon reports fresh telemetry again
    again = probe.call(Trigger, "/sim_rig/clear_faults", Trigger.Request())
    assert again.success and "no fault was injected" in again.message
