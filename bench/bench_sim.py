"""Benchmark of the simulated rig (prints figures; not a test).

1. Physics alone (12 tendons at 1 kHz: motors, tendons, load cells, statics, JR3) and the
   whole rig step (physics + firmware + CAN telemetry), in simulated seconds per wall second.
2. CAN round trip on the virtual bus: command frame sent by MotorArray -> first telemetry
   frame whose motor current reflects it, received by MotorArray (rig in real time).
3. Waiters on the simulated clock: the process's CPU per simulated second while a stepping
   thread (1 ms steps, 60 us of work each, paced at x1, x2 and x8) wakes three waiters as a
   rig process has them (the 100 Hz loop, the JR3 at 250 Hz, /clock at 200 Hz; 100 us of
   work per wake), with :class:`SimClock` (each waiter woken alone, at its own time) and
   beside it in the same run a clock that wakes every waiter at the earliest one's time, as
   the rig's clock did before (one condition variable, ``notify_all``); alternating, three
   rounds, the median printed with the spread.

Run: ``python bench/bench_sim.py [--json FILE] [--quick]`` (``--quick``: seconds, every
figure from a few hundred steps, 20 round trips and one round of 0.2 simulated s per clock
and factor)
"""

from __future__ import annotations

import argparse
import logging
import math
import statistics
import threading
import time
import uuid
from dataclasses import replace

import numpy as np
from results import Results, add_option

from tendon_grasp_ros.hardware import load_rig_config, make_motor_array
from tendon_grasp_ros.hardware.sim import SimRig, load_sim_config
from tendon_grasp_ros.hardware.sim.clock import SimClock
from tendon_grasp_ros.hardware.sim.demo_fingers import demo_fingers

PHYSICS_STEPS = 20_000
RIG_STEPS = 10_000
ROUND_TRIPS = 200
CLOCK_ROUNDS = 3
CURRENT_STEP_A = 0.05
LOG = logging.getLogger("bench_sim")


def bench_physics(rig: SimRig) -> float:
    """Simulated s per wall s of the physics and sensors alone."""
    d, cells, jr3, W = rig.drives, rig.load_cells, rig.jr3, rig.W
    currents = np.full(d.n, 0.5)
    t0 = time.perf_counter()
    for k in range(PHYSICS_STEPS):
        d.step(currents)
        cells.measure(d.tension_n)
        jr3.update(k * rig.dt_s, W @ d.tension_n)
    return PHYSICS_STEPS * rig.dt_s / (time.perf_counter() - t0)


def bench_rig_step(rig: SimRig) -> float:
    """Simulated s per wall s of the whole rig step, telemetry included."""
    t0 = time.perf_counter()
    rig.step(RIG_STEPS)
    return RIG_STEPS * rig.dt_s / (time.perf_counter() - t0)


def bench_round_trip() -> np.ndarray:
    """Wall-clock latencies (s) command -> reflecting telemetry, rig in real time."""
    cfg = replace(load_rig_config(), sim_bus_channel=f"bench_{uuid.uuid4().hex}")
    sim = load_sim_config()
    sim = replace(sim, motor=replace(sim.motor, current_time_constant_s=0.0))
    latencies = []
    with SimRig(sim, cfg, demo_fingers(), LOG) as rig, make_motor_array("sim", cfg, LOG) as arr:
        rig.start(real_time_factor=1.0)
        arr.wait_for_telemetry(2.0)
        arr.enable()
        for k in range(ROUND_TRIPS):
            target = CURRENT_STEP_A * (1 + k % 10)
            t0 = time.perf_counter()
            arr.set_currents(np.full(12, target))
            deadline = t0 + 1.0
            while time.perf_counter() < deadline:
                s = arr.samples()["f2_t6"]
                if s is not None and abs(s.current_a - target) < 0.0015:
                    latencies.append(time.perf_counter() - t0)
                    break
                time.sleep(0.0002)
        rig.stop()
    return np.array(latencies)


class BroadcastClock(SimClock):
    """The baseline: every waiter woken when the earliest one's time is reached (the others
    wait again), on one condition variable."""

    def __init__(self, start_s: float = 0.0) -> None:
        super().__init__(start_s)
        self._cond = threading.Condition()

    def advance(self, dt_s: float) -> float:
        with self._cond:
            now = self._now_s = self._now_s + dt_s
            if now >= self._wake_s:
                self._wake_s = math.inf
                self._cond.notify_all()
            return now

    def wait_until(self, t_s: float, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while self._now_s < t_s:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self._wake_s = min(self._wake_s, t_s)
                self._cond.wait(remaining)
            return True


#: (name, period s) of the waiters of a rig process on its simulated clock
WAITERS = (("tension loop", 0.010), ("jr3", 0.004), ("/clock", 0.005))
STEP_WORK_S, WAKE_WORK_S, CLOCK_SIM_S = 60e-6, 100e-6, 3.0


def _busy(seconds: float) -> None:
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def bench_clock_waiters(clock: SimClock, factor: float) -> float:
    """CPU ms of this process per simulated second, :data:`WAITERS` on ``clock``."""
    stop = threading.Event()

    def waiter(period: float) -> None:
        k = 1
        while not stop.is_set():
            if clock.wait_until(k * period, 0.05):
                k += 1
                _busy(WAKE_WORK_S)

    threads = [threading.Thread(target=waiter, args=(p,), daemon=True) for _, p in WAITERS]
    for th in threads:
        th.start()
    time.sleep(0.1)
    cpu0, wall0 = time.process_time(), time.monotonic()
    steps = round(CLOCK_SIM_S / 0.001)
    for k in range(steps):
        _busy(STEP_WORK_S)
        clock.advance(0.001)
        ahead = wall0 + (k + 1) * 0.001 / factor - time.monotonic()
        if ahead > 0:
            time.sleep(ahead)
    cpu = time.process_time() - cpu0
    stop.set()
    for th in threads:
        th.join(1.0)
    return 1e3 * cpu / CLOCK_SIM_S


def main() -> None:
    global PHYSICS_STEPS, RIG_STEPS, ROUND_TRIPS, CLOCK_ROUNDS, CLOCK_SIM_S
    results = Results(__file__)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_option(ap)
    ap.add_argument("--quick", action="store_true", help="seconds: the smallest runs")
    args = ap.parse_args()
    if args.quick:
        PHYSICS_STEPS, RIG_STEPS, ROUND_TRIPS, CLOCK_ROUNDS, CLOCK_SIM_S = 500, 500, 20, 1, 0.2
    cfg = replace(load_rig_config(), sim_bus_channel=f"bench_{uuid.uuid4().hex}")
    with SimRig(load_sim_config(), cfg, demo_fingers(), LOG) as rig:
        physics = bench_physics(rig)
        whole = bench_rig_step(rig)
    print(f"physics, 12 tendons at 1 kHz: {physics:8.1f} simulated s per wall s")
    print(f"rig step incl. 200 Hz CAN telemetry: {whole:8.1f} simulated s per wall s")
    lat = bench_round_trip()
    print(
        f"CAN round trip (command -> telemetry reflecting it), virtual bus, real time, "
        f"{lat.size}/{ROUND_TRIPS} trips: p50 {1e3 * np.percentile(lat, 50):.2f} ms, "
        f"p99 {1e3 * np.percentile(lat, 99):.2f} ms (telemetry period 5 ms)"
    )
    results.add(
        f"physics, 12 tendons at 1 kHz ({PHYSICS_STEPS} steps)", "x real time", physics,
        target=">= 50x",
    )  # fmt: skip
    results.add(f"rig step with 200 Hz CAN telemetry ({RIG_STEPS} steps)", "x real time", whole)
    for q in (50, 99):
        results.add(
            f"CAN round trip command -> reflecting telemetry, p{q} of {lat.size} trips",
            "ms", 1e3 * np.percentile(lat, q) if lat.size else None,
        )  # fmt: skip
    work = 1e3 * (STEP_WORK_S / 0.001 + sum(WAKE_WORK_S / p for _, p in WAITERS))
    print(f"waiters on the simulated clock ({work:.0f} ms of work per simulated s):")
    for factor in (1.0, 2.0, 8.0):
        got: dict[str, list[float]] = {"SimClock": [], "broadcast": []}
        for k in range(CLOCK_ROUNDS):
            kinds = (SimClock, BroadcastClock) if k % 2 == 0 else (BroadcastClock, SimClock)
            for kind in kinds:
                name = "SimClock" if kind is SimClock else "broadcast"
                got[name].append(bench_clock_waiters(kind(), factor))
        a, b = sorted(got["SimClock"]), sorted(got["broadcast"])
        print(
            f"  x{factor:g}: SimClock {statistics.median(a):.0f} ms CPU per simulated s"
            f" ({a[0]:.0f}-{a[-1]:.0f}), broadcast baseline {statistics.median(b):.0f} ms"
            f" ({b[0]:.0f}-{b[-1]:.0f})"
        )
        results.add(
            f"three waiters on the simulated clock ({work:.0f} ms of work per simulated s)"
            f" at x{factor:g}, SimClock", "ms of CPU per simulated s", a, baseline=b,
            baseline_label="broadcast clock (the former one)",
        )  # fmt: skip
    results.write(args.json_out)


if __name__ == "__main__":
    main()
