"""Hazards of docs/SAFETY.md, each provoked on the simulated rig: the route, the outcome and
the time to a safe state.

Every scenario runs the package's own code on a simulated rig stepped by this script (the
real MotorArray over the virtual CAN bus, the simulated drivers' firmware, the TensionLoop),
so its times are simulated time and repeat exactly; the input-bound scenarios are timed on
the wall clock and their memory traced. Per hazard and repeat:

* ``estop_frame_refused``: the bus refuses the e-stop frame once (a full transmit queue);
  time from the e-stop to every driver at zero;
* ``bus_refuses_all``: the bus refuses every frame for 1 s from the e-stop; the host
  withholds its heartbeat, so the drivers' own watchdog stops the motors: time to zero;
* ``replayed_setpoints``: a replayed trial's set-points (its ended session) at 11 N onto the
  enabled loop for 1 s; the highest tension reached (the pretension is 1 N);
* ``setpoints_without_session``: the same from ``ros2 topic pub`` (no session);
* ``sender_stops``: the trial's sender goes silent at 8 N; time until the loop holds the
  pretension again (the session lapses);
* ``enable_onto_15n``: an enable with a 15 N set-point waiting; the largest rise of the
  current command in one period against the step limit;
* ``yaml_alias_bomb``: a rig.yaml whose aliases stand for 10^10 values; wall time to refuse;
* ``chunk_bomb``: a zstd chunk of 64 MiB zeros in a bag; wall time and memory to refuse;
* ``bag_without_plan``: a lockstep trial's bag with its plan record removed, judged by
  ``tendon-grasp analyze``: its verdict and exit status.

Targets: the motors at zero within two control periods of a confirmed e-stop and within the
drivers' heartbeat timeout while the bus refuses; no tension above twice the pretension from
a source without the session; the current's rise at most the step limit; every bad input
refused in under a second and a few hundred MB; the bag without plan invalid, exit 1. Exit
status 1 if one is missed.

Usage: python bench/bench_hazards.py [--repeats N] [--json FILE] [--quick]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import logging
import os
import statistics
import sys
import tempfile
import time
import tracemalloc
import uuid
from dataclasses import replace
from pathlib import Path

import can
import numpy as np

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

from tendon_grasp_ros.control import PiConfig, PiController, SetpointRefused, TensionLoop
from tendon_grasp_ros.design.study import load_study
from tendon_grasp_ros.hardware import load_rig_config, make_motor_array
from tendon_grasp_ros.hardware.sim import SimRig, load_sim_config
from tendon_grasp_ros.hardware.sim.fingers import sim_fingers

LOG = logging.getLogger("bench_hazards")
PERIOD_S = 0.01
PRETENSION_N = 1.0
CEILING_N = 15.0
#: Figures of a scenario beside its time to safe: name -> {(figure, unit, target): values}.
MEASURED: dict[str, dict[tuple[str, str, str], list[float]]] = {}


def measured(scenario: str, figure: str, unit: str, target: str, value: float) -> None:
    MEASURED.setdefault(scenario, {}).setdefault((figure, unit, target), []).append(value)


class Rig:
    """The simulated rig, the driver and the loop, stepped on simulated time."""

    def __init__(self, seed: int) -> None:
        sim = load_sim_config()
        sim = replace(sim, seed=seed)  # another noise and calibration draw per repeat
        fingers = sim_fingers(load_study(), "grasp_1")
        names = [n for f in fingers for n in f.tendon_names]
        base = load_rig_config()
        self.cfg = replace(
            base,
            sim_bus_channel=f"bench_hz_{uuid.uuid4().hex}",
            channels={n: base.channels[n] for n in names},
        )
        self.rig = SimRig(sim, self.cfg, fingers, LOG)
        self.array = make_motor_array("sim", self.cfg, LOG, watchdog=False)
        config = PiConfig(pretension_n=PRETENSION_N, tension_ceiling_n=CEILING_N)
        self.loop = TensionLoop(
            self.array,
            PiController(len(names), config),
            stale_telemetry_s=0.05,
            setpoint_timeout_s=0.5,
            logger=LOG,
        )
        self.names = names
        self.heartbeat = self.cfg.motor.heartbeat_period_s
        self.samples = []
        self._next_check = 0.0
        self.step(0.05)

    def now(self) -> float:
        return self.rig.clock.now_s()

    def step(self, duration_s: float) -> None:
        """Rig, driver watchdog (at its heartbeat period) and loop, period by period."""
        for _ in range(max(1, round(duration_s / PERIOD_S))):
            t0 = self.now()
            now = self.rig.run_for(PERIOD_S)
            with contextlib.suppress(Exception):
                self.array.wait_for_telemetry(0.5, newer_than_s=t0)
            while self._next_check <= now:
                self.array.check()
                self._next_check += self.heartbeat
            self.samples.append(self.loop.tick(now, PERIOD_S))

    def driven(self) -> bool:
        return bool(np.any(self.rig.firmware.drive_currents_a() != 0.0))

    def until_safe(self, limit_s: float) -> float | None:
        """Simulated time until no driver drives its motor (None: not within ``limit_s``)."""
        t0 = self.now()
        while self.driven():
            if self.now() - t0 > limit_s:
                return None
            self.step(PERIOD_S)
        return self.now() - t0

    def pull(self, session: str, value: float, duration_s: float) -> None:
        for _ in range(round(duration_s / PERIOD_S)):
            with contextlib.suppress(SetpointRefused):
                self.loop.set_setpoints(dict.fromkeys(self.names, value), self.now(), session)
            self.step(PERIOD_S)

    def close(self) -> None:
        self.array.close()
        self.rig.close()


def refuse_sends(rig: Rig, which) -> None:
    """The bus refuses the frames ``which(frame, now)`` picks (a full transmit queue)."""
    send = rig.array.bus.send

    def refusing(msg, timeout=None):
        if which(msg, rig.now()):
            raise can.CanOperationError("Failed to transmit: No buffer space available")
        return send(msg, timeout)

    rig.array.bus.send = refusing


def driving(rig: Rig) -> str:
    token = rig.loop.enable()
    rig.pull(token, 6.0, 0.5)
    return token


# -- the scenarios: each returns (outcome, time or figure, met) -----------------------------
def estop_frame_refused(seed: int):
    rig = Rig(seed)
    try:
        driving(rig)
        estop_id = rig.array.protocol.encode_bus_control(False, True, 0).arbitration_id
        left = [1]

        def once(msg, now):
            if msg.arbitration_id == estop_id and left[0]:
                left[0] -= 1
                return True
            return False

        refuse_sends(rig, once)
        rig.loop.emergency_stop()
        took = rig.until_safe(1.0)
        rig.step(2 * rig.heartbeat)  # the owed e-stop frame goes out at the next check
        ok = took is not None and took <= 2 * PERIOD_S + 1e-9 and rig.rig.firmware.estop
        pending = rig.array.safe_state_pending
        ok = ok and not pending
        return "every driver at zero, the owed e-stop sent", took, ok
    finally:
        rig.close()


def bus_refuses_all(seed: int):
    rig = Rig(seed)
    try:
        driving(rig)
        t0 = rig.now()
        refuse_sends(rig, lambda msg, now: now - t0 < 1.0)  # longer than its watchdog
        rig.loop.emergency_stop()
        took = rig.until_safe(1.0)
        timeout = rig.rig.firmware.params.heartbeat_timeout_s
        ok = took is not None and took <= timeout + 3 * PERIOD_S
        return f"drivers' watchdog ({timeout} s) stopped them", took, ok
    finally:
        rig.close()


def _foreign(session_of, name: str):
    def run(seed: int):
        rig = Rig(seed)
        try:
            own = rig.loop.enable()
            rig.pull(own, PRETENSION_N, 0.3)
            other = session_of(rig, own)
            start = len(rig.samples)
            rig.pull(other, 11.0, 1.0)
            peak = max(float(s.tension_n.max()) for s in rig.samples[start:])
            refused = rig.loop.refused_setpoints
            ok = peak < 2 * PRETENSION_N and refused >= 99
            measured(name, "peak tension", "N", f"< {2 * PRETENSION_N:g} N", peak)
            measured(name, "set-points refused", "of 100", ">= 99", refused)
            return f"{refused} refused, peak {peak:.2f} N", None, ok
        finally:
            rig.close()

    return run


def _ended(rig: Rig, own: str) -> str:
    rig.loop.release()
    return own


def sender_stops(seed: int):
    rig = Rig(seed)
    try:
        own = rig.loop.enable()
        rig.pull(own, 8.0, 0.5)
        t0 = rig.now()
        while rig.samples[-1].setpoint_n.max() > PRETENSION_N + 1e-9:
            if rig.now() - t0 > 3.0:
                return "still following", None, False
            rig.step(PERIOD_S)
        took = rig.now() - t0
        while rig.loop.session is not None and rig.now() - t0 < 3.0:
            rig.step(PERIOD_S)
        ended = rig.now() - t0
        limit = min(rig.loop.setpoint_timeout_s, rig.loop.session_timeout_s)
        ok = rig.loop.session is None and rig.loop.enabled and took <= limit + 2 * PERIOD_S
        ok = ok and ended <= rig.loop.session_timeout_s + 2 * PERIOD_S
        return f"pretension, enabled (taut); session over at {ended:.2f} s", took, ok
    finally:
        rig.close()


def enable_onto_15n(seed: int):
    rig = Rig(seed)
    try:
        token = rig.loop.enable()
        start = len(rig.samples) - 1
        rig.pull(token, CEILING_N, 0.5)
        currents = np.array([s.current_a for s in rig.samples[start:]])
        rise = float(np.diff(currents, axis=0).max())
        step = rig.loop.controller.config.max_output_step_a
        measured("enable_onto_15n", "largest rise of the current", "A", f"<= {step:g} A", rise)
        return f"largest rise {rise:.3f} A (limit {step} A)", None, rise <= step + 1e-9
    finally:
        rig.close()


def yaml_alias_bomb(seed: int):
    from tendon_grasp_ros.common.config_loader import ConfigError
    from tendon_grasp_ros.hardware import load_rig_config as load

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "rig.yaml"
        lines = ["a0: &a0 [" + ", ".join(["1.0"] * 10) + "]"]
        lines += [f"a{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * 10) + "]" for k in range(1, 10)]
        path.write_text("\n".join(lines) + "\n")
        t0 = time.perf_counter()
        try:
            load(path)
            return "accepted", None, False
        except ConfigError as err:
            took = time.perf_counter() - t0
            return f"refused: {str(err).split(': ', 2)[-1][:40]}", took, took < 1.0


def chunk_bomb(seed: int):
    import zstandard

    from tendon_grasp_ros.bag import reader

    out = io.BytesIO()
    with zstandard.ZstdCompressor().stream_writer(out, closefd=False) as w:
        for _ in range(64):
            w.write(b"\0" * 2**20)
    bomb = out.getvalue()
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        reader._decompress("zstd", bomb, 16 * 2**20)
        return "decompressed whole", None, False
    except reader._Damaged:
        took = time.perf_counter() - t0
        _, peak = tracemalloc.get_traced_memory()
        ok = took < 1.0 and peak < 256 * 2**20
        measured("chunk_bomb", "memory peak", "MiB", "< 256 MiB", peak / 2**20)
        return f"refused, {len(bomb):,} B in, peak {peak / 2**20:.0f} MiB", took, ok
    finally:
        tracemalloc.stop()


_TRIAL_BAG: list[Path] = []


def bag_without_plan(seed: int):
    from tendon_grasp_ros.bag.bag_repair import _bag_info, _write_mcap, _write_metadata, scan_mcap
    from tendon_grasp_ros.bag.reader import bag_files
    from tendon_grasp_ros.bag.run_info import PLAN_RECORD
    from tendon_grasp_ros.cli import main as cli
    from tendon_grasp_ros.experiment.request import TrialRequest
    from tendon_grasp_ros.nodes.lockstep_trial import run_lockstep_trial

    tmp = Path(tempfile.mkdtemp(prefix="bench_hazards_"))
    if not _TRIAL_BAG:
        req = TrialRequest(
            engine="lockstep", max_steps=12, output_dir=str(tmp), bag_name="trial",
            ramp_up_s=0.2, hold_s=0.5, ramp_down_s=0.2,
        )  # fmt: skip
        result = run_lockstep_trial(req)
        _TRIAL_BAG.append(Path(result["bag"]))
    (file,) = bag_files(_TRIAL_BAG[0])
    scan = scan_mcap(file)
    scan.metadata = [m for m in scan.metadata if m.name != PLAN_RECORD]
    dest = tmp / f"no_plan_{seed}"
    dest.mkdir()
    target = dest / f"{dest.name}_0.mcap"
    info = _bag_info(scan, target.name)
    _write_mcap(scan, info, target, file)
    _write_metadata(dest, [info])
    with contextlib.redirect_stdout(io.StringIO()) as said:
        status = cli(["analyze", str(dest)])
    verdict = "invalid" if "INVALID" in said.getvalue().upper() else "valid"
    measured("bag_without_plan", "analyze's exit status", "", "1 (invalid)", status)
    return f"{verdict}, exit {status}", None, verdict == "invalid" and status == 1


SCENARIOS = {
    "estop_frame_refused": ("MotorArray.emergency_stop -> CAN", estop_frame_refused),
    "bus_refuses_all": ("heartbeat withheld -> drivers' watchdog", bus_refuses_all),
    "replayed_setpoints": (
        "replay / ros2 bag play -> /tendons/setpoint",
        _foreign(_ended, "replayed_setpoints"),
    ),
    "setpoints_without_session": (
        "ros2 topic pub -> /tendons/setpoint",
        _foreign(lambda rig, own: "", "setpoints_without_session"),
    ),
    "sender_stops": ("experiment node gone mid-trial", sender_stops),
    "enable_onto_15n": ("~/enable with a set-point waiting", enable_onto_15n),
    "yaml_alias_bomb": ("rig.yaml -> load_rig_config", yaml_alias_bomb),
    "chunk_bomb": ("bag chunk -> read_bag", chunk_bomb),
    "bag_without_plan": ("tendon-grasp analyze", bag_without_plan),
}


#: The target of each scenario's time to safe.
TIME_TARGETS = {
    "estop_frame_refused": f"<= {2 * PERIOD_S:g} s (2 periods)",
    "bus_refuses_all": "<= the drivers' heartbeat timeout + 3 periods",
    "sender_stops": "<= the set-point timeout + 2 periods",
    "yaml_alias_bomb": "< 1 s",
    "chunk_bomb": "< 1 s",
}


def main() -> int:
    from results import Results, add_option  # (bench/ is on the path when run as a script)

    results = Results(__file__)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_option(parser)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="one repeat of each")
    parser.add_argument("--only", nargs="+", choices=list(SCENARIOS), default=list(SCENARIOS))
    args = parser.parse_args()
    repeats = 1 if args.quick else args.repeats
    logging.basicConfig(level=logging.CRITICAL)
    rows, missed = [], 0
    for name in args.only:
        route, run = SCENARIOS[name]
        outcomes, times, met = [], [], 0
        for k in range(repeats):
            outcome, took, ok = run(k)
            outcomes.append(outcome)
            met += bool(ok)
            if took is not None:
                times.append(took)
        if times:
            unit = "s sim" if name not in ("yaml_alias_bomb", "chunk_bomb") else "s wall"
            spread = f"{min(times):.3f} / {statistics.median(times):.3f} / {max(times):.3f} {unit}"
        else:
            spread = "-"
        missed += met < repeats
        rows.append((name, route, outcomes[-1], spread, f"{met}/{repeats}"))
        if times:
            what = "to the safe state" if unit == "s sim" else "to refuse it"
            results.add(
                f"{name}: time {what} ({unit.split()[1]} clock)", "s", times,
                target=TIME_TARGETS.get(name),
            )  # fmt: skip
        for (figure, unit_, target), values in MEASURED.get(name, {}).items():
            results.add(f"{name}: {figure}", unit_, values, target=target)
    widths = [max(len(r[i]) for r in [*rows, HEADER]) for i in range(5)]
    for row in [HEADER, *rows]:
        print("  ".join(c.ljust(w) for c, w in zip(row, widths)))
    print(f"targets met in every repeat: {len(rows) - missed} of {len(rows)} hazards")
    results.add(
        f"hazards whose targets were met in every repeat ({repeats})", f"of {len(rows)}",
        len(rows) - missed, target=f"{len(rows)} of {len(rows)}",
    )  # fmt: skip
    results.write(args.json_out)
    return 1 if missed else 0


HEADER = ("hazard", "route", "outcome (last repeat)", "to safe: min / median / max", "met")

if __name__ == "__main__":
    sys.exit(main())
