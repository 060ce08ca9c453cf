"""Simulated-rig benches stepped by the test, on simulated time: the motor-array driver
against the simulated firmware (:class:`DriverBench`, ``test_motor_array``), and the tension
loop on top of it (:class:`LoopBench`, ``test_tension_control_sim``, ``test_safety_limits``).
Each bench has a virtual CAN channel of its own."""

from __future__ import annotations

import logging
import uuid
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import replace

import numpy as np
from trial_config import calibrated_cells
from waits import wait_for

from tendon_grasp_ros.control import PiConfig, PiController, TensionLoop, TensionSample
from tendon_grasp_ros.design.study import load_study
from tendon_grasp_ros.hardware import MotorArray, load_rig_config, make_motor_array
from tendon_grasp_ros.hardware.sim import SimRig, load_sim_config
from tendon_grasp_ros.hardware.sim.demo_fingers import demo_fingers
from tendon_grasp_ros.hardware.sim.fingers import sim_fingers

LOG = logging.getLogger("sim_bench")
PERIOD_S = 0.01  # 100 Hz control
WAIT_S = 2.0  # wall bound of each telemetry wait
STALE_S = 0.05  # telemetry age that trips the loop
SETPOINT_TIMEOUT_S = 0.5
PRETENSION_N = 1.0
ZERO_A = 0.0
CHUNK_S = 0.01  # simulated time between the driver bench's watchdog checks


class DriverBench:
    """A simulated rig plus the driver under test, stepped by the test."""

    def __init__(self, rig: SimRig, array: MotorArray) -> None:
        self.rig = rig
        self.array = array

    def advance(self, duration_s: float, skip: Sequence[str] = ()) -> None:
        """Step the rig, let the driver catch up (except on ``skip``), run its check."""
        healthy = [n for n in self.array.tendon_names if n not in skip]
        for _ in range(max(1, round(duration_s / CHUNK_S))):
            t0 = self.rig.clock.now_s()
            self.rig.run_for(CHUNK_S)
            self.array.wait_for_telemetry(WAIT_S, newer_than_s=t0, tendons=healthy)
            self.array.check()

    def motors_at_zero(self) -> bool:
        fw = self.rig.firmware
        return bool(
            np.all(fw.setpoint_a == 0)
            and not fw.channel_enable.any()
            and np.all(fw.drive_currents_a() == 0)
        )


@contextmanager
def make_driver_bench(firmware: dict | None = None, **motor: object) -> Iterator[DriverBench]:
    """A rig and its driver; ``firmware``: sim.yaml ``firmware`` values to change,
    ``motor``: rig.yaml ``motor`` values to change."""
    channel = f"test_ma_{uuid.uuid4().hex}"
    rig_cfg = replace(load_rig_config(), sim_bus_channel=channel)
    rig_cfg = replace(rig_cfg, motor=replace(rig_cfg.motor, **motor))
    sim = calibrated_cells(load_sim_config())
    sim = replace(sim, firmware=replace(sim.firmware, **(firmware or {})))
    rig = SimRig(sim, rig_cfg, demo_fingers(), LOG)
    array = make_motor_array("sim", rig_cfg, LOG, watchdog=False)
    try:
        yield DriverBench(rig, array)
    finally:
        array.close()
        rig.close()


class LoopBench:
    """SimRig + MotorArray (watchdog run by hand) + TensionLoop, all on simulated time."""

    def __init__(self, noise: bool, calibrated: bool = True) -> None:
        sim = load_sim_config()
        if calibrated:  # the cells read the true tension: what the loop holds is the truth
            sim = calibrated_cells(sim)
        if not noise:
            sim = replace(sim, load_cell=replace(sim.load_cell, noise_std_n=0.0))
        study = load_study()
        fingers = sim_fingers(study, "grasp_1")
        names = [n for f in fingers for n in f.tendon_names]
        base = load_rig_config()
        self.cfg = replace(
            base,
            sim_bus_channel=f"test_tc_{uuid.uuid4().hex}",
            channels={n: base.channels[n] for n in names},
        )
        self.rig = SimRig(sim, self.cfg, fingers, LOG)
        self.array = make_motor_array("sim", self.cfg, LOG, watchdog=False)
        ctrl = PiController(
            len(names),
            PiConfig(pretension_n=PRETENSION_N, tension_ceiling_n=15.0, output_max_a=2.0),
        )
        self.session: str | None = None
        self.loop = TensionLoop(
            self.array,
            ctrl,
            stale_telemetry_s=STALE_S,
            setpoint_timeout_s=SETPOINT_TIMEOUT_S,
            logger=LOG,
        )
        self.names = names
        self.last_tick_s = 0.0

    def run(
        self, duration_s: float, silent: Sequence[str] = (), quiet: bool = False
    ) -> list[TensionSample]:
        """Step ``duration_s`` in control periods; wait for the telemetry that is sent."""
        out = []
        heard = [] if quiet else [n for n in self.names if n not in silent]
        for _ in range(round(duration_s / PERIOD_S)):
            t0 = self.rig.clock.now_s()
            now = self.rig.run_for(PERIOD_S)
            self.array.wait_for_telemetry(WAIT_S, newer_than_s=t0, tendons=heard)
            self.array.check()
            sent = self.rig.firmware.commands_received.copy()
            out.append(self.loop.tick(now, now - self.last_tick_s))
            self.last_tick_s = now
            if out[-1].enabled and not quiet:  # the drivers act on it before the next step
                acted = wait_for(
                    lambda sent=sent: np.all(self.rig.firmware.commands_received > sent),
                    WAIT_S,
                    poll_s=0.0001,
                )
                assert acted, f"the drivers did not take the command of t = {now:.3f} s"
        return out

    def start(self) -> None:
        self.run(0.05)
        self.session = self.loop.enable()

    def motors_at_zero(self) -> bool:
        return bool(np.all(self.rig.firmware.drive_currents_a() == ZERO_A))

    def close(self) -> None:
        self.array.close()
        self.rig.close()
