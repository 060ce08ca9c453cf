"""Benchmark of the 100 Hz tension loop (prints figures; not a test).

The simulated rig runs in real time as the hardware; the tension_controller node talks to it
as it talks to the rig (``driver: can`` on the python-can virtual bus, wall monotonic clock),
while the jr3 node streams in the same executor at the simulated rig's JR3 rate (250 Hz,
``sim_rig.SIM_JR3_RATE_HZ``; ``--jr3-rate-hz`` sets another). Side by side, in the same run, a
plain rclpy timer at 100 Hz does the same work (read the tensions, a PI step, publish).

1. Loop timing: period p50 / p99 / max, p99 period error and overruns of both.
2. Tracking during a hold (RMS error, N) and the JR3 publish rate achieved.
3. A 50 ms stall of the loop thread at a set-point step, twice: the step arriving while the
   loop stalls (seen after it, over a 60 ms step), and the step's first output held through
   the stall; overruns, the clamped step, the integral across the stall and the peak
   tension against the set-point, beside the peak of the same step without a stall (the
   load cells' noise and calibration errors alone put the true or measured peak of the 12
   tendons a few percent over the set-point).

Run: ``python bench/bench_loop_timing.py [--busy N] [--thread-priorities 0 50 50/10]
[--json FILE]``
(sets LOCALHOST discovery and a free domain itself; ``--busy 2``: beside two processes that
spin a core each; ``--thread-priorities``: one run per setting, 0 is normal scheduling,
``50/10`` the loops on 50 and every other thread of the process on 10; ``--quick``: seconds,
1 s of loop timing and 0.4 s after each step).
"""

from __future__ import annotations

import contextlib
import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import logging
import threading
import time

import numpy as np
import rclpy
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from results import Results, add_option
from sensor_msgs.msg import JointState

from tendon_grasp_ros.common.ros_env import use_free_domain
from tendon_grasp_ros.control import PiConfig, PiController, SetpointRefused
from tendon_grasp_ros.design.study import load_study
from tendon_grasp_ros.hardware.sim import SimRig, load_sim_config
from tendon_grasp_ros.hardware.sim.fingers import sim_fingers
from tendon_grasp_ros.nodes import ros_common as rc
from tendon_grasp_ros.nodes.jr3_node import Jr3Node
from tendon_grasp_ros.nodes.sim_rig import SIM_JR3_RATE_HZ
from tendon_grasp_ros.nodes.tension_controller import TensionControllerNode

RATE_HZ = 100.0
TIMING_S = 10.0
SETTLE_S = 1.0  # before the timing, and at the hold before each step
STEP_S = 1.0  # each step watched this long
HOLD_N = 5.0
STEP_N = 8.0
STALL_S = 0.05
SPIKE_LIMIT = 0.05  # tension may not exceed the set-point by more than 5 %
LOG = logging.getLogger("bench_loop_timing")
RESULTS = Results(__file__)
#: The loop's safety trips of each run (its figures include them), by where they came.
TRIPS: list[str] = []


class TimerTwin(Node):
    """A plain rclpy timer doing the controller's work: read, PI step, publish."""

    def __init__(self, array, names) -> None:
        super().__init__("timer_twin")
        self.array, self.names = array, names
        self.ctrl = PiController(len(names), PiConfig())
        self.pub = self.create_publisher(JointState, "/bench/twin", rc.STREAM_QOS)
        self.stamps: list[float] = []
        self.create_timer(1.0 / RATE_HZ, self._tick)

    def _tick(self) -> None:
        now = time.monotonic()
        dt = now - self.stamps[-1] if self.stamps else 0.0
        self.stamps.append(now)
        tension = np.array(
            [np.nan if x is None else x.tension_n for x in self.array.samples().values()]
        )
        tension = np.nan_to_num(tension)
        out = self.ctrl.step(np.full(len(self.names), HOLD_N), tension, dt)
        self.pub.publish(rc.joint_state(self.names, out.output_a, now))


def periods_summary(periods_s: np.ndarray) -> str:
    err = np.abs(periods_s - 1.0 / RATE_HZ)
    over = int(np.sum(periods_s > 1.5 / RATE_HZ))
    return (
        f"p50 {1e3 * np.median(periods_s):6.2f} ms  p99 {1e3 * np.percentile(periods_s, 99):6.2f}"
        f" ms  max {1e3 * periods_s.max():6.2f} ms  p99 |error| "
        f"{1e3 * np.percentile(err, 99):5.2f} ms  late periods {over}"
    )


def priority_params(priority: str | None, below: int = 0) -> list[Parameter]:
    """``"50"``: the node's ``thread_priority`` (``below`` less: the JR3 stream one below
    the loop, as a trial runs them); ``"50/10"``: and ``process_priority`` 10 (every other
    thread of this process, the simulated rig's and the twin's too)."""
    if priority is None:
        return []
    thread, _, process = priority.partition("/")
    out = [Parameter("thread_priority", value=max(0, int(thread) - below))]
    return out + ([Parameter("process_priority", value=int(process))] if process else [])


def main(priority: str | None = None, jr3_rate_hz: float = SIM_JR3_RATE_HZ, how: str = "") -> None:
    """One run; ``priority``: see :func:`priority_params` (None: the nodes' defaults);
    ``how``: the run's setting, as its figures name it."""
    logging.basicConfig(level=logging.WARNING)
    prio, jr3_prio = priority_params(priority), priority_params(priority, below=1)
    rclpy.init(args=["bench", "--ros-args", *rc.rig_params_files()])
    fingers = sim_fingers(load_study(), "grasp_1")
    names = [n for f in fingers for n in f.tendon_names]
    cfg = rc.rig_config("", names)
    rig = SimRig(load_sim_config(), cfg, fingers, LOG)  # on rig.yaml's sim bus channel
    rig.start(1.0)
    ctl = TensionControllerNode(
        parameter_overrides=[
            Parameter("driver", value="can"),
            Parameter("can_interface", value="virtual"),
            Parameter("can_channel", value=cfg.sim_bus_channel),
            Parameter("tendon_names", value=names),
            *prio,
        ]
    )
    jr3 = Jr3Node(
        parameter_overrides=[
            Parameter("driver", value="sim"),
            Parameter("publish_rate_hz", value=jr3_rate_hz),
            *jr3_prio,
        ]
    )
    twin = TimerTwin(ctl.array, names)
    samples = []
    tick = ctl.loop.tick
    stall = threading.Event()  # the stall comes before the next call
    stall_after = threading.Event()  # after the first call that sees the step

    def recorded_tick(now_s: float, dt_s: float):
        if stall.is_set():
            stall.clear()
            time.sleep(STALL_S)  # the injected stall of the loop thread
        woke = time.monotonic()  # the period is counted at the call, as the twin's is
        s = tick(now_s, dt_s)
        samples.append((woke, s, rig.tensions_n()))
        if stall_after.is_set() and np.all(s.setpoint_n >= STEP_N):
            stall_after.clear()
            time.sleep(STALL_S)  # the step's first output held for the stall
        return s

    ctl.loop.tick = recorded_tick
    ex = MultiThreadedExecutor(num_threads=4)
    for n in (ctl, jr3, twin):
        ex.add_node(n)
    spin = threading.Thread(target=ex.spin, daemon=True)
    spin.start()
    feeder_stop = threading.Event()
    try:
        ctl.array.wait_for_telemetry(5.0)
        ctl.session = ctl.loop.enable()
        setpoints = dict.fromkeys(names, HOLD_N)

        def feed() -> None:  # a set-point publisher at 50 Hz
            while not feeder_stop.wait(0.02):
                send(ctl, setpoints)

        threading.Thread(target=feed, daemon=True).start()
        time.sleep(SETTLE_S)
        t0 = time.monotonic()
        n0, twin0, jr3_0 = len(samples), len(twin.stamps), jr3_published(jr3)
        time.sleep(TIMING_S)
        t1 = time.monotonic()
        loop_t = np.array([s[0] for s in samples[n0:]])
        twin_t = np.array(twin.stamps[twin0:])
        jr3_rate = (jr3_published(jr3) - jr3_0) / (t1 - t0)
        hold = np.array([s[1].tension_n for s in samples[n0:]])
        rms = float(np.sqrt(np.mean((hold - HOLD_N) ** 2)))
        timing = ctl.runner.timing.snapshot()
        print(
            f"== loop timing, {TIMING_S:g} s at {RATE_HZ:.0f} Hz, JR3 node streaming at "
            f"{jr3_rate_hz:.0f} Hz in the same process =="
        )
        print(
            f"FixedRateLoop (own thread): {periods_summary(np.diff(loop_t))}  "
            f"overruns {timing.overruns}"
        )
        print(f"plain rclpy timer         : {periods_summary(np.diff(twin_t))}")
        e_loop = np.percentile(np.abs(np.diff(loop_t) - 1 / RATE_HZ), 99)
        e_twin = np.percentile(np.abs(np.diff(twin_t) - 1 / RATE_HZ), 99)
        print(f"p99 period error ratio loop/timer: {e_loop / e_twin:.2f} (target <= 0.33)")
        print(f"JR3 publish rate achieved: {jr3_rate:.0f} Hz (configured {jr3_rate_hz:.0f} Hz)")
        print(f"hold at {HOLD_N} N, 12 tendons: RMS tracking error {rms:.4f} N")
        tripped(ctl, "during the timing")
        timed = f"{TIMING_S:g} s at {RATE_HZ:.0f} Hz{how}"
        for name, a, b in (
            ("p99 period error", e_loop, e_twin),
            ("period max", np.diff(loop_t).max(), np.diff(twin_t).max()),
        ):
            RESULTS.add(
                f"tension loop {name} ({timed})", "ms", 1e3 * a, baseline=1e3 * b,
                baseline_label="plain rclpy timer",
            )  # fmt: skip
        RESULTS.add(
            f"tension loop / timer p99 period error ({timed})", "ratio", e_loop / e_twin,
            target="<= 0.33",
        )  # fmt: skip
        RESULTS.add(
            f"JR3 publish rate in the same process ({timed})", "Hz", jr3_rate,
            target=f">= {0.99 * jr3_rate_hz:g} Hz (99 % of {jr3_rate_hz:g} Hz)",
        )  # fmt: skip
        RESULTS.add(f"RMS tracking error at a {HOLD_N:g} N hold ({timed})", "N", rms)

        # -- a stall at a set-point step: the step seen after it, or its first output held;
        # beside them the same step without a stall (the peak then is the load cells' noise
        # and calibration errors: the baseline of the stall's own share)
        baseline = None
        for where, event in (
            ("no stall (the baseline)", threading.Event()),
            ("the step seen after the stall", stall),
            ("the step's first output held through it", stall_after),
        ):
            setpoints.update(dict.fromkeys(names, HOLD_N))
            send(ctl, setpoints)
            time.sleep(SETTLE_S)  # back at the hold
            peak = stall_at_step(ctl, rig, samples, setpoints, names, event, where, baseline)
            if baseline is not None:
                RESULTS.add(
                    f"peak tension at a {HOLD_N:g} -> {STEP_N:g} N step with a"
                    f" {1e3 * STALL_S:.0f} ms stall, {where}{how}", "% over the set-point",
                    peak, baseline=baseline, baseline_label="the same step, no stall",
                    target=f"<= +{100 * SPIKE_LIMIT:.0f} %",
                )  # fmt: skip
            baseline = peak if baseline is None else baseline
            tripped(ctl, "at the step")
        RESULTS.add(
            f"the loop's safety trips during the run (stale telemetry, ...){how}", "trips",
            len(TRIPS), target="0",
        )  # fmt: skip
        TRIPS.clear()
    finally:
        feeder_stop.set()  # (before the nodes go: it feeds the controller's loop)
        ex.shutdown(timeout_sec=2.0)
        for n in (twin, jr3, ctl):
            n.destroy_node()
        rig.close()
        rclpy.try_shutdown()
        normal_scheduling()  # the next run starts as this one did


def send(ctl, setpoints: dict[str, float]) -> None:
    """The set-points to the loop in its session; none while it is stopped (tripped)."""
    with contextlib.suppress(SetpointRefused):
        ctl.loop.set_setpoints(setpoints, ctl.clock.now_s(), ctl.session)


def tripped(ctl, when: str) -> None:
    """If the loop stopped itself (a safety trip: telemetry too old on a loaded machine,
    say), say so and enable it again, so the next figures are of a running loop."""
    if ctl.loop.enabled and ctl.loop.fault is None:
        return
    fault = ctl.loop.clear_fault() or "disabled"
    print(f"the loop stopped itself {when} ({fault}): the figures above include it")
    TRIPS.append(when)
    deadline = time.monotonic() + 5.0
    while True:
        try:
            ctl.session = ctl.loop.enable()
            return
        except Exception:  # telemetry not fresh yet: try again shortly
            if time.monotonic() > deadline:
                raise
            time.sleep(0.05)


def jr3_published(jr3) -> int:
    """The wrench messages the JR3 node has published so far (its published counts)."""
    return jr3.published.snapshot()["/jr3/wrench"][0]


def stall_at_step(
    ctl, rig, samples, setpoints, names, event, where: str, baseline: float | None
) -> float:
    """A HOLD_N -> STEP_N step with a STALL_S stall of the loop thread (``event`` says
    where; one never set: no stall); prints the clamped step, overruns, the integral and
    the peak tension (above the ``baseline`` peak too), and returns that peak (%)."""
    before = ctl.loop.controller.integral_a.copy()
    clamped0 = ctl.loop.controller.dt_clamped
    over0 = ctl.runner.timing.snapshot()
    setpoints.update(dict.fromkeys(names, STEP_N))
    send(ctl, setpoints)
    n1 = len(samples)
    event.set()
    time.sleep(STEP_S)
    after = ctl.runner.timing.snapshot()
    seg = samples[n1:] or samples[-2:]
    peak_meas = max(float(np.max(s[1].tension_n)) for s in seg)
    peak_true = max(float(np.max(s[2])) for s in seg)
    dts = np.diff([s[1].now_s for s in seg])
    print(
        f"== {1e3 * STALL_S:.0f} ms stall of the loop thread at a {HOLD_N} -> {STEP_N} N step,"
        f" {where} =="
    )
    print(
        f"longest step seen {1e3 * dts.max():.1f} ms, clamped steps "
        f"{ctl.loop.controller.dt_clamped - clamped0}, overruns "
        f"{after.overruns - over0.overruns}, missed periods "
        f"{after.missed_periods - over0.missed_periods}"
    )
    print(
        f"integral before/after (mean, A): {before.mean():+.4f} / "
        f"{ctl.loop.controller.integral_a.mean():+.4f}"
    )
    peak = 100 * (max(peak_meas, peak_true) / STEP_N - 1)
    above = "" if baseline is None else f"; {peak - baseline:+.2f} points over the baseline"
    print(
        f"peak tension: measured {peak_meas:.3f} N, true {peak_true:.3f} N against "
        f"{STEP_N} N (+{peak:.2f} %, limit +{100 * SPIKE_LIMIT:.0f} %{above});"
        f" fault: {ctl.loop.fault}"
    )
    return peak


def normal_scheduling() -> None:
    """Every thread of this process back on normal scheduling (after a ``50/10`` run)."""
    for tid in os.listdir("/proc/self/task"):
        with contextlib.suppress(OSError):  # a thread that ended meanwhile
            os.sched_setscheduler(int(tid), os.SCHED_OTHER, os.sched_param(0))


def with_busy(count: int, priorities: list[str | None], jr3_rate_hz: float) -> None:
    """Run :func:`main` once per thread priority beside ``count`` processes spinning a core
    each (started here, stopped by their pids)."""
    from busy import busy_processes

    with busy_processes(count):
        for priority in priorities:
            how = "the nodes' default" if priority is None else priority
            print(f"== beside {count} busy processes, loop thread priority {how} ==")
            beside = f"beside {count} busy processes" if count else "quiet"
            prio = "the nodes' default priority" if priority is None else f"priority {priority}"
            main(priority, jr3_rate_hz, f"; {beside}, {prio}")


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_option(ap)
    ap.add_argument("--busy", type=int, default=0, help="processes spinning a core each")
    ap.add_argument("--jr3-rate-hz", type=float, default=SIM_JR3_RATE_HZ)
    ap.add_argument(
        "--thread-priorities",
        nargs="+",
        help="one run each: the loops' thread_priority (0: normal scheduling, the nodes'"
        " default), or thread/process priority (50/10: the process's other threads on 10)",
    )
    ap.add_argument("--quick", action="store_true", help="seconds: 1 s of timing, short steps")
    args = ap.parse_args()
    if args.quick:
        TIMING_S, SETTLE_S, STEP_S = 1.0, 0.5, 0.4
    use_free_domain(65)  # before any rclpy: LOCALHOST, a domain no other graph is on
    with_busy(args.busy, args.thread_priorities or [None], args.jr3_rate_hz)
    RESULTS.write(args.json_out)
