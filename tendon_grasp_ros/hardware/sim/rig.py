"""The simulated rig: physics, sensors and motor firmware on a python-can virtual bus.

Build it from a :class:`SimConfig`, the :class:`RigConfig` (DBC and channel map) and the
fingers; then either step it by hand (:meth:`SimRig.step`, :meth:`SimRig.run_for`, the
clock advances only then) or run it in a thread (:meth:`SimRig.start`) in real time or a
multiple of it. The real :class:`~tendon_grasp_ros.hardware.motor_array.MotorArray` talks
to it over the virtual bus ``rig_config.sim_bus_channel``.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Sequence
from typing import Self

import can
import numpy as np

from tendon_grasp_ros.common.errors import DriverIOError
from tendon_grasp_ros.hardware.can_errors import CONTROLLER, NO_ACK, TX_PASSIVE, error_frame
from tendon_grasp_ros.hardware.protocol import RigProtocol
from tendon_grasp_ros.hardware.rig_config import RigConfig
from tendon_grasp_ros.hardware.sim.bus import SimBus
from tendon_grasp_ros.hardware.sim.clock import SimClock
from tendon_grasp_ros.hardware.sim.faults import FaultInjector
from tendon_grasp_ros.hardware.sim.firmware import SimFirmware
from tendon_grasp_ros.hardware.sim.physics import LoadCells, TendonDrives
from tendon_grasp_ros.hardware.sim.registry import register_rig, unregister_rig
from tendon_grasp_ros.hardware.sim.sim_config import SimConfig
from tendon_grasp_ros.hardware.sim.sim_jr3 import SimJr3
from tendon_grasp_ros.hardware.sim.statics import SimFinger, noise_seed, rig_statics

#: Index of the seed the load cells' calibration errors are drawn from, of the simulator's
#: seed's children: a property of the rig's load cells, the same in every test. The noise
#: (0 load cells, 1 JR3, 2 firmware) comes from the test's own seed
#: (:func:`~tendon_grasp_ros.hardware.sim.statics.noise_seed`): each test of a campaign
#: sees noise of its own, as each trial on a rig does.
CALIBRATION_SEED = 3
#: Most physics steps run in one batch by the background thread.
MAX_BATCH_STEPS = 5
#: While behind, the physics runs at most this many times the real-time factor: it catches
#: up on a hiccup (a busy machine, a garbage collection) within about as long again, and the
#: driver threads are never handed a burst larger than they can take.
CATCH_UP_RATE = 2.0
#: The most wall time (s) of one pacing round counted towards the catch-up: a process that
#: was frozen for longer does not jump its clock at once when it resumes.
CATCH_UP_ROUND_S = 0.005
#: Behind by more than this (wall s), the machine does not keep up: the time is given up
#: (counted in :attr:`Pace.given_up_s`) instead of caught up.
MAX_LAG_WALL_S = 0.5
#: A reader of the bus (the host's driver) more than this much of telemetry (simulated s of
#: every channel's frames) behind holds the physics until it has read them (see
#: :meth:`SimRig.host_behind`): half the drivers' 50 ms stale-telemetry limit, so the wait
#: comes only where a trip is near. (Two rounds of 200 Hz telemetry held the physics on every
#: short hold-up of the host's receive thread, which a busy machine does every second: the
#: waits added up to a lag of the simulated clock that invalidated real-time trials.)
BACKLOG_S = 0.025
#: A reader behind for longer than this (wall s) no longer holds the physics, until it has
#: caught up: a bus opened and never read must not stop the rig.
MAX_BACKLOG_WAIT_S = 0.2
#: Poll period (wall s) while the physics waits for a reader.
BACKLOG_POLL_S = 0.0005
#: Longest sleep (wall s) of the pacing loop between steps (a slow real-time factor's step
#: is slept in such slices, so a stop is seen within one).
MAX_PACE_SLEEP_S = 0.02


class Pace:
    """How far the simulated clock of a rig running in real time (or a multiple of it) is
    behind the wall clock. Written by the rig's thread, read by anyone.

    ``behind_s``: wall seconds the simulated time is behind ``real_time_factor`` x the wall
    time elapsed since the start (the physics never runs ahead; it catches up at
    :data:`CATCH_UP_RATE`); ``max_behind_s`` its largest value so far; ``given_up_s`` the
    wall time the rig gave up on because it was more than :data:`MAX_LAG_WALL_S` behind.
    """

    def __init__(self, real_time_factor: float, sim_s: float, wall_s: float) -> None:
        self.real_time_factor = real_time_factor
        self._sim0, self._wall0 = sim_s, wall_s
        self.max_behind_s = 0.0
        self.given_up_s = 0.0

    def behind_s(self, sim_s: float, wall_s: float) -> float:
        return (
            (wall_s - self._wall0) - self.given_up_s - (sim_s - self._sim0) / self.real_time_factor
        )

    def update(self, sim_s: float, wall_s: float) -> float:
        """Account for the clocks now; give the time up beyond :data:`MAX_LAG_WALL_S`.
        Returns the simulated time the physics should have reached (s)."""
        behind = self.behind_s(sim_s, wall_s)
        if behind > self.max_behind_s:
            self.max_behind_s = behind
        if behind > MAX_LAG_WALL_S:
            self.given_up_s += behind
            behind = 0.0
        return sim_s + behind * self.real_time_factor

    def achieved_factor(self, sim_s: float, wall_s: float) -> float:
        """Simulated s per wall s since the start."""
        wall = wall_s - self._wall0
        return (sim_s - self._sim0) / wall if wall > 0 else self.real_time_factor


class SimRig:
    """The simulated motor-array rig.

    Parameters
    ----------
    sim_config : SimConfig
        Physical parameters.
    rig_config : RigConfig
        DBC, channel map (every finger tendon must be mapped) and ``sim_bus_channel``.
    fingers : sequence of SimFinger
        The fingers, each with its tendon names, ``J``, ``R`` and contact point.
    logger : logging.Logger
        Where the rig reports.
    bus_channel : str, optional
        Virtual channel; default ``rig_config.sim_bus_channel``.
    receive_thread : bool
        Deliver bus frames to the firmware from a notifier thread (default). Without it,
        every :meth:`step` first hands the firmware the frames sent since (lockstep
        simulation: deterministic, no threads).
    """

    def __init__(
        self,
        sim_config: SimConfig,
        rig_config: RigConfig,
        fingers: Sequence[SimFinger],
        logger: logging.Logger,
        *,
        bus_channel: str | None = None,
        receive_thread: bool = True,
    ) -> None:
        if not fingers:
            raise ValueError("the simulated rig needs at least one SimFinger")
        self.config = sim_config
        self.log = logger
        self.fingers = tuple(fingers)
        names = [n for f in self.fingers for n in f.tendon_names]
        if len(set(names)) != len(names):
            raise ValueError(f"tendon names must be unique across fingers, got {names}")
        unmapped = [n for n in names if n not in rig_config.channels]
        if unmapped:
            raise ValueError(
                f"tendons {unmapped} have no motor channel in {rig_config.source}; add them "
                "under 'channels'"
            )
        self.tendon_names = tuple(names)
        self.channels = tuple(rig_config.channels[n] for n in names)
        self.dt_s = sim_config.dt_s
        self.clock = SimClock()
        calibration = np.random.SeedSequence(sim_config.seed).spawn(CALIBRATION_SEED + 1)
        seeds = noise_seed(sim_config.seed, self.fingers).spawn(3)
        n = len(names)
        self.drives = TendonDrives(n, sim_config.motor, sim_config.tendon, self.dt_s)
        self.load_cells = LoadCells(
            n,
            sim_config.load_cell,
            np.random.default_rng(seeds[0]),
            calibration_rng=np.random.default_rng(calibration[CALIBRATION_SEED]),
        )
        statics = rig_statics(sim_config, self.fingers)
        self.efficiencies = statics.efficiencies
        #: each finger's seating error (m, object frame): where its ball actually sits
        self.contact_offsets_m = statics.contact_offsets_m
        #: object-frame wrench -> the JR3 frame (its mounting)
        self.sensor_transform = statics.sensor_transform
        #: tensions (N) -> the wrench (N, N·m) on the object, in the JR3's frame
        self.W = statics.W
        self.jr3 = SimJr3(
            sim_config.jr3, self.dt_s, np.random.default_rng(seeds[1]), clock=self.clock
        )
        self.faults = FaultInjector(self.tendon_names)
        self.protocol = RigProtocol(rig_config.dbc_path)
        self.firmware = SimFirmware(
            self.protocol,
            self.channels,
            sim_config.firmware,
            self.faults,
            sim_config.motor.overspeed_rad_per_s,
            np.random.default_rng(seeds[2]),
            logger,
        )
        self.bus_channel = bus_channel or rig_config.sim_bus_channel
        # the firmware stamps its frames with the simulated time: keep those stamps
        self.bus = SimBus(channel=self.bus_channel, preserve_timestamps=True)
        self._notifier = (
            can.Notifier(self.bus, [self.firmware], timeout=0.05) if receive_thread else None
        )
        self._step_lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        #: the pace of the background thread (None: not started, or as fast as possible)
        self.pace: Pace | None = None
        self._closed = False
        self.wrench_n_nm = np.zeros(6)
        self._broken: frozenset[int] = frozenset()
        self._frozen: frozenset[int] = frozenset()
        self._backlog_since: dict[int, float] = {}  # id of a reader's queue -> wall time
        #: frames waiting for a reader beyond which the physics waits for it (BACKLOG_S)
        self.backlog_limit_frames = len(self.channels) * max(
            1, math.ceil(BACKLOG_S * sim_config.firmware.telemetry_rate_hz - 1e-9)
        )
        #: wall time (s) the background thread held the physics for a reader behind
        self.host_wait_s = 0.0
        register_rig(self.bus_channel, self)

    # -- stepping ---------------------------------------------------------------------------
    def step(self, steps: int = 1) -> float:
        """Advance the physics by ``steps`` fixed steps; returns the new simulated time (s)."""
        with self._step_lock:
            for _ in range(steps):
                self._step_once()
        return self.clock.now_s()

    def _deliver(self) -> None:
        """Hand the firmware every frame waiting on the bus (no notifier thread)."""
        bus = self.bus
        while bus.pending() and (frame := bus.recv(0.0)) is not None:
            self.firmware.on_message_received(frame)

    def _step_once(self) -> None:
        if self._notifier is None:
            self._deliver()
        fs = self.faults.state
        d = self.drives
        if fs.broken != self._broken:  # sets compare cheaply; arrays only change on a fault
            self._broken = frozenset(fs.broken)
            d.intact[:] = 1.0
            d.intact[list(self._broken)] = 0.0
        d.step(self.firmware.drive_currents_a())
        now = self.clock.advance(self.dt_s)
        if fs.frozen != self._frozen:
            self._frozen = frozenset(fs.frozen)
            self.load_cells.set_frozen(self._frozen)
        # The load cells are sampled when telemetry goes out, the only place they are seen.
        if self.firmware.telemetry_due(now):
            readings = self.load_cells.measure(d.tension_n)
        else:
            readings = self.load_cells.reading_n
        self.wrench_n_nm = self.W @ d.tension_n + self.sensor_transform @ fs.external_wrench
        self.jr3.update(now, self.wrench_n_nm)
        frames = self.firmware.tick(now, readings, d.current_a, d.omega_rad_s)
        if self.firmware.unacknowledged:
            # no driver acknowledged the host's frames: its controller reports it (error
            # frames on SocketCAN), and goes error-passive after 16 such failed transmissions
            self.firmware.unacknowledged = 0
            frames.append(error_frame(NO_ACK | CONTROLLER, TX_PASSIVE, timestamp=now))
        for frame in frames:
            try:
                self.bus.send(frame)
            except can.CanError as err:
                raise DriverIOError("simulated firmware could not send telemetry") from err

    def run_for(self, duration_s: float) -> float:
        """Step for ``duration_s`` simulated seconds (rounded to whole steps)."""
        return self.step(max(1, round(duration_s / self.dt_s)))

    def start(self, real_time_factor: float) -> None:
        """Run the physics in a background thread at ``real_time_factor`` x real time
        (``math.inf``: as fast as possible). No default here: a trial's is its request's
        (``TrialRequest.real_time_factor``), which ``sim_rig`` passes."""
        if not real_time_factor > 0:
            raise ValueError(f"real_time_factor must be > 0, got {real_time_factor}")
        if self._thread is not None:
            raise RuntimeError("simulated rig already running; stop() it first")
        self._stop.clear()
        self._thread = threading.Thread(
            target=self._run, args=(real_time_factor,), name="sim-rig", daemon=True
        )
        self._thread.start()

    def _run(self, factor: float) -> None:
        clock = self.clock
        last = time.monotonic()
        self.pace = None if math.isinf(factor) else Pace(factor, clock.now_s(), last)
        allowed_s = clock.now_s()  # how far the catch-up may run the physics by now
        stepped = False  # the last round ran a batch (the next one yields first)
        while not self._stop.is_set():
            if self.host_behind():
                t = time.monotonic()
                self._stop.wait(BACKLOG_POLL_S)
                self.host_wait_s += time.monotonic() - t
                continue
            if math.isinf(factor):
                self.step(MAX_BATCH_STEPS)
                time.sleep(0)  # let the bus threads run
                continue
            now = time.monotonic()
            sim = clock.now_s()
            target_s = self.pace.update(sim, now)
            # Each round may run the physics CATCH_UP_RATE x the wall time it took, so after
            # a hiccup the simulated time comes back at that rate, never in one burst that
            # would starve the driver threads of the very telemetry the burst produces.
            round_s = min(now - last, CATCH_UP_ROUND_S)
            last = now
            allowed_s = min(target_s, max(allowed_s, sim) + CATCH_UP_RATE * factor * round_s)
            due = int((allowed_s - sim) / self.dt_s + 1e-9)
            if due > 0:
                if stepped:  # let the bus and control threads run between two batches
                    time.sleep(0)
                self.step(min(due, MAX_BATCH_STEPS))
                stepped = True
            else:
                # A plain sleep (the stop is seen within a step): on a virtual machine a
                # timed wait on an event costs about twice its CPU, and this is the loop's
                # wait at every step of real time.
                stepped = False
                time.sleep(min(self.dt_s / factor, MAX_PACE_SLEEP_S))

    def host_behind(self) -> bool:
        """Whether a reader of the bus other than the rig (the host's driver) has more than
        :data:`BACKLOG_S` of every channel's telemetry waiting
        (:attr:`backlog_limit_frames`), for less than :data:`MAX_BACKLOG_WAIT_S` so far.

        The real drivers run on their own hardware whatever the host does; the simulated
        ones share the host's cores and interpreter with the host's driver. A host thread
        held up (a busy machine) while the physics ran on would find telemetry older than
        its watchdog allows, which on the rig it would not: the simulated time waits for
        it instead, and a wait that makes the clock lag is told as a lag (:class:`Pace`)."""
        limit = self.backlog_limit_frames
        since = self._backlog_since
        behind, now = False, None
        for q in list(self.bus.channel):
            if q is self.bus.queue:
                continue
            if q.qsize() <= limit:
                if since:
                    since.pop(id(q), None)
                continue
            now = now or time.monotonic()
            if now - since.setdefault(id(q), now) < MAX_BACKLOG_WAIT_S:
                behind = True
        return behind

    def clock_pace(self) -> dict | None:
        """The simulated clock against the wall clock (:class:`Pace`), or None when the rig
        is stepped by hand or runs as fast as possible."""
        pace = self.pace
        if pace is None:
            return None
        sim, wall = self.clock.now_s(), time.monotonic()
        return {
            "real_time_factor": pace.real_time_factor,
            "behind_s": max(0.0, pace.behind_s(sim, wall)),
            "max_behind_s": pace.max_behind_s,
            "given_up_s": pace.given_up_s,
            "achieved_factor": pace.achieved_factor(sim, wall),
            "host_wait_s": self.host_wait_s,
        }

    def reset_pace(self) -> None:
        """Count the pace from now (a process that built the rig and its nodes meanwhile
        calls this once it serves: the start-up is not a lag)."""
        if self.pace is not None:
            self.pace = Pace(self.pace.real_time_factor, self.clock.now_s(), time.monotonic())

    def stop(self) -> None:
        """Stop the background thread (if any)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    # -- state ------------------------------------------------------------------------------
    def tensions_n(self) -> np.ndarray:
        """True tendon tensions (N) at the load cells, in :attr:`tendon_names` order."""
        return self.drives.tension_n.copy()

    def object_wrench(self) -> np.ndarray:
        """True wrench (6,) on the object, in the JR3's frame as mounted (N, N·m), without
        the sensor's noise, bias and clipping."""
        return self.wrench_n_nm.copy()

    # -- lifetime ---------------------------------------------------------------------------
    def close(self) -> None:
        """Stop the thread, the notifier and the bus. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self.stop()
        if self._notifier is not None:
            self._notifier.stop(timeout=1.0)
        self.bus.shutdown()
        unregister_rig(self.bus_channel, self)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
