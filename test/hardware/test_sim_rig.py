"""Physics of the simulated rig: statics against theory, step response, friction, clock."""

from __future__ import annotations

import logging
import math
import threading
import time
import uuid
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from waits import wait_for

from tendon_grasp_ros.common.paths import config_dir
from tendon_grasp_ros.hardware import ConfigError, load_rig_config, make_motor_array
from tendon_grasp_ros.hardware.sim import (
    SimClock,
    SimConfig,
    SimFinger,
    SimRig,
    joint_efficiencies,
    load_sim_config,
)
from tendon_grasp_ros.hardware.sim.bus import SimBus
from tendon_grasp_ros.hardware.sim.demo_fingers import demo_fingers
from tendon_grasp_ros.hardware.sim.rig import (
    CATCH_UP_RATE,
    CATCH_UP_ROUND_S,
    MAX_BACKLOG_WAIT_S,
    MAX_BATCH_STEPS,
    MAX_LAG_WALL_S,
    Pace,
)
from tendon_grasp_ros.hardware.sim.sim_config import MountingParams

LOG = logging.getLogger("test_sim_rig")
WAIT_S = 2.0
STATIC_RTOL = 1e-9  # JR3 vs theory, no noise or friction: float round-off only
STEADY_RTOL = 5e-3  # settled tension vs k_t i / r
MONOTONE_SLACK_N = 1e-9  # allowed decrease between steps of a monotone rise


def ideal_config(**friction: object) -> SimConfig:
    base = load_sim_config()
    return replace(
        base,
        friction=replace(base.friction, model="none", **friction),
        load_cell=replace(
            base.load_cell,
            noise_std_n=0.0,
            resolution_n=0.0,
            offset_n=0.0,
            gain_error_std=0.0,
            offset_error_std_n=0.0,
        ),
        mounting=MountingParams(),
        jr3=replace(
            base.jr3,
            force_noise_std_n=0.0,
            torque_noise_std_nm=0.0,
            force_bias_n=(0.0, 0.0, 0.0),
            torque_bias_nm=(0.0, 0.0, 0.0),
        ),
        firmware=replace(base.firmware, heartbeat_timeout_s=0.0),
    )


class Driven:
    """A rig stepped by the test, driven through the real MotorArray."""

    def __init__(self, sim_config: SimConfig, drivers_can_push: bool = False) -> None:
        base = load_rig_config()
        self.rig_cfg = replace(
            base,
            sim_bus_channel=f"sim_{uuid.uuid4().hex}",
            limits=replace(base.limits, drivers_can_push=drivers_can_push),
        )
        self.rig = SimRig(sim_config, self.rig_cfg, demo_fingers(), LOG)
        self.array = make_motor_array("sim", self.rig_cfg, LOG, watchdog=False)
        self.array.enable()

    def command(self, currents_a: np.ndarray) -> None:
        self.array.set_currents(currents_a)
        deadline = time.monotonic() + WAIT_S
        while not np.allclose(self.rig.firmware.drive_currents_a(), currents_a, atol=1e-3):
            assert time.monotonic() < deadline, "firmware did not receive the command"
            time.sleep(0.001)

    def close(self) -> None:
        self.array.close()
        self.rig.close()


@pytest.fixture
def driven(request: pytest.FixtureRequest) -> Iterator[Driven]:
    d = Driven(getattr(request, "param", None) or ideal_config())
    try:
        yield d
    finally:
        d.close()


def theory_wrench(fingers: list[SimFinger], tensions: np.ndarray, eta: float = 1.0) -> np.ndarray:
    """Sum over fingers of [f, p x f] with f = J^-T (eta R) t, written out independently."""
    w = np.zeros(6)
    k = 0
    for finger in fingers:
        n = len(finger.tendon_names)
        tau = eta * finger.R @ tensions[k : k + n]
        f = np.linalg.solve(finger.J.T, tau)
        w += np.concatenate([f, np.cross(finger.point_m, f)])
        k += n
    return w


CURRENTS_A = np.array([0.2, 1.1, 0.5, 0.9, 1.4, 0.3, 0.7, 0.25, 1.2, 0.6, 0.4, 1.0])


def test_static_jr3_reading_equals_theory(driven: Driven) -> None:
    d = driven
    d.command(CURRENTS_A)
    d.rig.run_for(1.0)
    t = d.rig.tensions_n()
    motor = d.rig.config.motor
    np.testing.assert_allclose(
        t, motor.torque_constant_nm_per_a * CURRENTS_A / motor.spool_radius_m, rtol=STEADY_RTOL
    )
    d.rig.jr3.filter_stage = 0
    w = d.rig.jr3.read()
    expected = theory_wrench(demo_fingers(), t)
    assert np.linalg.norm(expected) > 1.0  # a non-trivial wrench
    np.testing.assert_allclose(w.as_array(), expected, rtol=STATIC_RTOL, atol=1e-12)
    assert not w.saturated


UNIFORM_LOSS = replace(
    ideal_config(),
    friction=replace(ideal_config().friction, model="uniform", transmission_efficiency=0.7),
)


@pytest.mark.parametrize("driven", [UNIFORM_LOSS], indirect=True)
def test_uniform_friction_scales_the_wrench(driven: Driven) -> None:
    d = driven
    d.command(CURRENTS_A)
    d.rig.run_for(1.0)
    t = d.rig.tensions_n()
    lossless = theory_wrench(demo_fingers(), t)
    assert np.linalg.norm(lossless) > 1.0
    np.testing.assert_allclose(
        d.rig.jr3.read().as_array(), 0.7 * lossless, rtol=STATIC_RTOL, atol=1e-12
    )


def test_per_pulley_efficiency_counts_pulleys_before_each_joint() -> None:
    R = np.array([[0.008, -0.008, 0.008], [0.0, 0.008, -0.0044], [0.0, 0.0, 0.008]])
    E = joint_efficiencies(R, "per_pulley", 0.9, base_pulleys=2)
    # tendon 3 wraps joints 1, 2, 3: 2, 3, 4 pulleys before them; tendon 2 wraps 1, 2: 2, 3
    assert E[0, 2] == pytest.approx(0.9**2) and E[1, 2] == pytest.approx(0.9**3)
    assert E[2, 2] == pytest.approx(0.9**4) and E[1, 1] == pytest.approx(0.9**3)
    assert E[0, 0] == pytest.approx(0.81)
    np.testing.assert_allclose(joint_efficiencies(R, "uniform", 0.7), 0.7)
    with pytest.raises(ValueError, match="unknown friction model"):
        joint_efficiencies(R, "magic", 0.7)


def test_step_response_rises_monotonically_to_kt_i_over_r(driven: Driven) -> None:
    d = driven
    d.rig.run_for(0.05)
    current = 1.5
    d.command(np.full(12, current))
    history = np.array([d.rig.tensions_n()[0] for _ in range(600) if d.rig.step(1)])
    assert np.all(np.diff(history) >= -MONOTONE_SLACK_N)
    motor = d.rig.config.motor
    steady = motor.torque_constant_nm_per_a * current / motor.spool_radius_m
    assert history[-1] == pytest.approx(steady, rel=STEADY_RTOL)
    assert history[10] < 0.9 * steady  # it is a dynamic response, not a jump


def test_a_tendon_cannot_push() -> None:
    # drivers that could push (the rig's limits refuse a negative current otherwise)
    d = Driven(ideal_config(), drivers_can_push=True)
    try:
        d.command(np.full(12, -0.5))
        d.rig.run_for(0.3)
        assert np.all(d.rig.tensions_n() == 0.0)
        assert np.all(d.rig.drives.theta_rad < 0)  # the spool unwound, the tendon went slack
    finally:
        d.close()


def test_broken_tendon_loses_tension(driven: Driven) -> None:
    d = driven
    d.command(np.full(12, 0.5))
    d.rig.run_for(0.3)
    d.rig.faults.break_tendon("f1_t2")
    d.rig.step(1)
    t = d.rig.tensions_n()
    assert t[1] == 0.0 and np.all(t[[0, 2, 3]] > 4.0)


def test_load_cell_offset_noise_and_quantization() -> None:
    base = ideal_config()
    cfg = replace(
        base, load_cell=replace(base.load_cell, noise_std_n=0.05, offset_n=0.5, resolution_n=0.01)
    )
    with SimRig(
        cfg,
        replace(load_rig_config(), sim_bus_channel=f"sim_{uuid.uuid4().hex}"),
        demo_fingers(),
        LOG,
    ) as rig:
        readings = []
        for _ in range(2000):
            rig.step(1)
            readings.append(rig.load_cells.reading_n.copy())
        r = np.array(readings)
        np.testing.assert_allclose(r / 0.01, np.round(r / 0.01), atol=1e-6)
        assert r.mean() == pytest.approx(0.5, abs=0.005)
        assert r.std() == pytest.approx(0.05, rel=0.1)


def test_clock_is_stepped_exactly_and_thread_safe() -> None:
    clock = SimClock()
    reached = []
    waiter = threading.Thread(target=lambda: reached.append(clock.wait_until(0.5, WAIT_S)))
    waiter.start()
    for _ in range(1000):
        clock.advance(0.001)
    waiter.join(WAIT_S)
    assert reached == [True]
    assert clock.now_s() == pytest.approx(1.0, abs=1e-9)
    assert not clock.wait_until(5.0, 0.01)
    with pytest.raises(ValueError, match="positive"):
        clock.advance(0.0)


def test_each_waiter_is_woken_when_its_own_time_comes() -> None:
    """Waiters for different times: each is woken by the step that reaches its time (not
    left to its wall timeout), alone (the others keep waiting, not woken to wait again), the
    later ones after an earlier one's wake too."""
    clock = SimClock()
    targets = [0.030, 0.010, 0.020]  # registered in any order
    woke = {t: threading.Event() for t in targets}

    def wait(t: float) -> None:
        if clock.wait_until(t, 60.0):
            woke[t].set()

    threads = [threading.Thread(target=wait, args=(t,)) for t in targets]
    for th in threads:
        th.start()
    assert wait_for(lambda: clock.waiting() == len(targets), WAIT_S)  # all wait
    for step in range(1, 31):
        clock.advance(0.001)
        due = [t for t in targets if t <= clock.now_s() + 1e-12]
        for t in due:  # reached now: woken within the test's bound, far below 60 s
            assert woke[t].wait(WAIT_S), f"the waiter for {t} s was not woken at {step} ms"
        assert not any(woke[t].is_set() for t in targets if t not in due)
        # the others were not woken meanwhile: they still wait, none woke and waits again
        assert clock.waiting() == len(targets) - len(due)
    for th in threads:
        th.join(WAIT_S)


def test_a_waiter_that_times_out_leaves_the_queue() -> None:
    """A wait that times out in wall time (the physics stands) returns False and is no longer
    waited for; a time reached before the call returns at once; a waiter whose time comes
    right as it times out still sees it reached."""
    clock = SimClock(1.0)
    assert clock.wait_until(1.0, 0.0) and clock.wait_until(0.5, 0.0)  # reached already
    t0 = time.monotonic()
    assert not clock.wait_until(1.001, 0.05)
    assert time.monotonic() - t0 >= 0.05 and clock.waiting() == 0
    for _ in range(50):  # many timed-out waits leave nothing behind
        assert not clock.wait_until(1.002, 0.0)
    assert clock.waiting() == 0 and clock._wake_s == math.inf
    done = threading.Event()
    threading.Thread(target=lambda: clock.wait_until(1.0015, 60.0) and done.set()).start()
    assert wait_for(lambda: clock.waiting() == 1, WAIT_S)
    clock.advance(0.001)  # 1.001: not yet
    assert clock.waiting() == 1 and not done.is_set()
    clock.advance(0.001)  # 1.002
    assert done.wait(WAIT_S) and clock.waiting() == 0


class _Published:
    """A stand-in node (and its context) whose one publisher keeps what it was given, or
    raises while ``fail`` is set."""

    def __init__(self) -> None:
        self.msgs: list = []
        self.context = self
        self.running = True
        self.fail = False
        self.failed = 0

    def ok(self) -> bool:
        return self.running

    def create_publisher(self, _type, _topic, _depth):
        return self

    def publish(self, msg) -> None:
        if self.fail:
            self.failed += 1
            raise RuntimeError("publisher's context is invalid")
        self.msgs.append(msg)


def test_clock_ticks_are_exact_once_reached_and_the_latest_of_a_batch() -> None:
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock

    from tendon_grasp_ros.nodes.sim_rig import ClockTicks, clock_ticks_per_sim_s

    assert [clock_ticks_per_sim_s(f) for f in (0.5, 1.0, 5.0, 6.0, 8.0)] == [200] * 3 + [100] * 2
    cfg = replace(load_rig_config(), sim_bus_channel=f"sim_{uuid.uuid4().hex}")
    node = _Published()
    with SimRig(load_sim_config(), cfg, demo_fingers(), LOG, receive_thread=False) as rig:
        ticks = ClockTicks(node, rig, 200)
        try:
            epoch_ns = round(ticks.sim.epoch_offset_s) * 1_000_000_000
            assert epoch_ns % 1_000_000_000 == 0
            expected = []
            for step in range(1, 31):  # one physics step (1 ms) at a time
                rig.step()
                if step % 5 == 0:
                    expected.append(epoch_ns + step * 1_000_000)
                    assert wait_for(lambda: len(node.msgs) == len(expected), WAIT_S), step
            assert len(node.msgs) == 6  # nothing between the ticks, nothing twice
            rig.step(12)  # 30 -> 42 ms at once: the ticks 35 and 40 passed, 40 is published
            expected.append(epoch_ns + 40_000_000)
            assert wait_for(lambda: len(node.msgs) == 7, WAIT_S)
            rig.step(3)  # 45 ms
            expected.append(epoch_ns + 45_000_000)
            assert wait_for(lambda: len(node.msgs) == 8, WAIT_S)
            # published as CDR bytes; rclpy's own decoder reads them
            msgs = [deserialize_message(m, Clock) for m in node.msgs]
            got = [m.clock.sec * 1_000_000_000 + m.clock.nanosec for m in msgs]
            assert got == expected  # whole nanoseconds, whatever the summed steps' rounding
            # a failed publish is logged and the ticks go on; once the context is shut down
            # (SIGINT before stop()) the thread ends quietly
            node.fail = True
            rig.step(5)
            assert wait_for(lambda: node.failed == 1, WAIT_S)
            node.fail = False
            rig.step(5)
            assert wait_for(lambda: len(node.msgs) == 9, WAIT_S)
            node.fail, node.running = True, False
            rig.step(5)
            assert wait_for(lambda: not ticks._thread.is_alive(), WAIT_S)
        finally:
            ticks.stop()
        assert not ticks._thread.is_alive()


def test_background_run_real_time_and_faster() -> None:
    cfg = replace(load_rig_config(), sim_bus_channel=f"sim_{uuid.uuid4().hex}")
    with SimRig(load_sim_config(), cfg, demo_fingers(), LOG) as rig:
        rig.start(real_time_factor=float("inf"))
        assert rig.clock.wait_until(0.5, WAIT_S)
        rig.stop()
        t0, wall0 = rig.clock.now_s(), time.monotonic()
        rig.start(real_time_factor=1.0)
        assert rig.clock.wait_until(t0 + 0.2, WAIT_S)
        rig.stop()
        # paced, it never runs ahead of the wall clock (by more than one physics step)
        assert rig.clock.now_s() - t0 <= time.monotonic() - wall0 + rig.dt_s


def test_pace_counts_the_wall_time_the_simulated_clock_lost() -> None:
    """Analytic case: at factor 2, 10 wall s hold 20 simulated s; 18 of them is 1 s behind."""
    pace = Pace(2.0, sim_s=5.0, wall_s=100.0)
    assert pace.behind_s(25.0, 110.0) == pytest.approx(0.0)
    assert pace.update(24.0, 110.0) == pytest.approx(25.0)  # 0.5 s behind: caught up on
    assert pace.update(25.0, 110.0) == pytest.approx(25.0)
    assert pace.max_behind_s == pytest.approx(0.5) and pace.given_up_s == 0.0
    assert pace.achieved_factor(23.0, 110.0) == pytest.approx(1.8)
    # 1 s behind is beyond MAX_LAG_WALL_S: that second is given up, and counted
    assert pace.update(23.0, 110.0) == pytest.approx(23.0)
    assert pace.given_up_s == pytest.approx(1.0) and pace.max_behind_s == pytest.approx(1.0)
    assert pace.behind_s(23.0, 110.0) == pytest.approx(0.0)
    assert pace.behind_s(24.0, 111.0) == pytest.approx(0.5)


def test_a_rig_catches_up_on_a_hiccup_at_its_rate_and_gives_up_beyond_its_lag() -> None:
    cfg = replace(load_rig_config(), sim_bus_channel=f"sim_{uuid.uuid4().hex}")
    with SimRig(load_sim_config(), cfg, demo_fingers(), LOG) as rig:
        assert rig.clock_pace() is None  # stepped by hand: no wall-clock claim
        rig.start(real_time_factor=1.0)
        assert rig.clock.wait_until(0.2, WAIT_S)
        rig.reset_pace()
        # a hiccup within MAX_LAG_WALL_S: caught up on, never faster than CATCH_UP_RATE
        with rig._step_lock:
            time.sleep(0.2)
            sim0, wall0 = rig.clock.now_s(), time.monotonic()
        time.sleep(0.05)
        sim1, wall1 = rig.clock.now_s(), time.monotonic()
        burst = CATCH_UP_RATE * (wall1 - wall0) + CATCH_UP_ROUND_S * CATCH_UP_RATE + 0.005
        assert sim1 - sim0 <= burst, (sim1 - sim0, burst)
        deadline = time.monotonic() + WAIT_S
        while rig.clock_pace()["behind_s"] > 0.01:
            assert time.monotonic() < deadline, rig.clock_pace()
            time.sleep(0.01)
        assert rig.clock_pace()["given_up_s"] == 0.0
        # a stall beyond it: that wall time is given up, and said
        with rig._step_lock:
            time.sleep(MAX_LAG_WALL_S + 0.2)
        assert rig.clock.wait_until(rig.clock.now_s() + 0.05, WAIT_S)
        pace = rig.clock_pace()
        assert pace["real_time_factor"] == 1.0
        assert pace["given_up_s"] > MAX_LAG_WALL_S and pace["behind_s"] < MAX_LAG_WALL_S
        assert pace["max_behind_s"] > MAX_LAG_WALL_S
        assert pace["achieved_factor"] < 1.0


def test_the_physics_waits_for_a_host_behind_on_its_frames() -> None:
    """A host's driver that reads none of its frames: the physics holds once it has sent it
    BACKLOG_S of telemetry (so the host never finds its telemetry older than
    that on the simulated clock), runs on after MAX_BACKLOG_WAIT_S (a bus never read must
    not stop the rig), and holds again for the host once it has read what waited."""
    cfg = replace(load_rig_config(), sim_bus_channel=f"sim_{uuid.uuid4().hex}")
    with SimRig(load_sim_config(), cfg, demo_fingers(), LOG) as rig:
        host = SimBus(channel=rig.bus_channel)
        try:
            period = 1.0 / rig.config.firmware.telemetry_rate_hz
            rounds = rig.backlog_limit_frames // len(rig.channels)
            assert rounds * period == pytest.approx(0.025)  # BACKLOG_S of 200 Hz telemetry
            held_at_most = (rounds + 1) * period + MAX_BATCH_STEPS * rig.dt_s
            rig.start(real_time_factor=1.0)
            t0 = rig.clock.now_s()
            assert wait_for(rig.host_behind, WAIT_S)
            time.sleep(MAX_BACKLOG_WAIT_S / 2)  # held: the clock stays where it stopped
            assert rig.host_behind()
            assert rig.clock.now_s() - t0 <= held_at_most, (rig.clock.now_s() - t0, held_at_most)
            # no longer held: the reader is left behind, and the rig runs on
            assert rig.clock.wait_until(t0 + 0.3, WAIT_S)
            assert not rig.host_behind()
            assert rig.host_wait_s >= 0.9 * MAX_BACKLOG_WAIT_S
            assert rig.clock_pace()["host_wait_s"] == rig.host_wait_s
            while host.recv(0.0) is not None:  # the host reads what waited for it
                pass
            t1 = rig.clock.now_s()
            assert wait_for(rig.host_behind, WAIT_S)  # and is waited for again
            time.sleep(MAX_BACKLOG_WAIT_S / 2)
            assert rig.clock.now_s() - t1 <= held_at_most + 2 * rig.dt_s
        finally:
            rig.stop()
            host.shutdown()


def test_sim_config_errors_name_file_and_key(tmp_path: Path) -> None:
    text = (config_dir() / "sim.yaml").read_text()
    bad = tmp_path / "sim.yaml"
    bad.write_text(text.replace("spool_radius_m: 0.006", "spool_radius_m: -1"))
    with pytest.raises(ConfigError) as info:
        load_sim_config(bad)
    assert str(bad) in str(info.value) and "'motor.spool_radius_m'" in str(info.value)
    bad.write_text(text.replace("model: capstan ", "model: sticky "))
    with pytest.raises(ConfigError, match=r"friction\.model"):
        load_sim_config(bad)
    bad.write_text(
        text.replace(
            "force_full_scale_n: [100.0, 100.0, 200.0]", "force_full_scale_n: [100.0, 100.0]"
        )
    )
    with pytest.raises(ConfigError, match=r"jr3\.force_full_scale_n"):
        load_sim_config(bad)


def test_fingers_are_validated() -> None:
    with pytest.raises(ValueError, match="R must be 3 x 2"):
        SimFinger("f", ("a", "b"), np.eye(3), np.zeros((3, 3)), np.zeros(3))
    with pytest.raises(ValueError, match="singular"):
        SimFinger("f", ("a",), np.zeros((3, 3)), np.zeros((3, 1)), np.zeros(3))
    fingers = demo_fingers()
    cfg = replace(load_rig_config(), channels={"f1_t1": 0})
    with pytest.raises(ValueError, match="no motor channel"):
        SimRig(load_sim_config(), cfg, fingers, LOG)


def test_each_test_draws_noise_of_its_own_and_shares_the_rigs_calibration() -> None:
    """Two tests of one sim config (the same rig: seed, load cells, JR3 mounting) but other
    fingers (another design or grasp) read independent noise; a rerun of one test reads the
    same; the load cells' calibration errors are the rig's, the same in every test."""
    fingers = demo_fingers()
    moved = [replace(fingers[0], point_m=fingers[0].point_m + 0.01), *fingers[1:]]

    def noise(fs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        cfg = replace(load_rig_config(), sim_bus_channel=f"sim_{uuid.uuid4().hex}")
        with SimRig(load_sim_config(), cfg, fs, LOG, receive_thread=False) as rig:
            cells = []
            for _ in range(400):  # slack tendons: each reading is offset and noise
                rig.step(1)
                cells.append(rig.load_cells.reading_n.copy())
            return np.array(cells), rig.load_cells.gain.copy(), rig.load_cells.offset_n.copy()

    a, gain_a, offset_a = noise(fingers)
    again, _, _ = noise(fingers)
    b, gain_b, offset_b = noise(moved)
    np.testing.assert_array_equal(a, again)
    np.testing.assert_array_equal(gain_a, gain_b)
    np.testing.assert_array_equal(offset_a, offset_b)
    da, db = (x - x.mean(axis=0) for x in (a, b))
    assert np.all(da.std(axis=0) > 0)
    # independent draws: correlations of 400 samples within a few 1/sqrt(400) of zero
    r = [np.corrcoef(da[:, k], db[:, k])[0, 1] for k in range(a.shape[1])]
    assert np.all(np.abs(r) < 0.25), r
