"""Hazard classes of the command path, as properties over any sequence of commands.

A hypothesis state machine drives the real TensionLoop and MotorArray on the simulated rig
(the rig stepped by the test, so every run is deterministic) through enables, disables,
e-stops, fault clears, releases, retunes and set-points from the session's owner and from
anyone else, of any value. After every command and every control period it checks what
must hold whatever came before:

* after an e-stop, until ``clear_fault``, no motor is driven and no enable succeeds;
* the current command never rises by more than ``max_output_step_a`` in one period (from
  any state: a first period after an enable starts from zero, as the motors do);
* no set-point beyond the ceiling or below the pretension is ever applied;
* a set-point not of the open session changes nothing, and a session ended (release,
  disable, fault) is never followed again.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.stateful import (
    RuleBasedStateMachine,
    initialize,
    invariant,
    precondition,
    rule,
)
from sim_bench import PRETENSION_N, LoopBench

from tendon_grasp_ros.control import SetpointRefused
from tendon_grasp_ros.hardware import DriverError, DriverFaultError

CEILING_N = 15.0  # LoopBench's controller
STEP_EPS_A = 1e-9
tension = st.one_of(
    st.floats(-1e9, 1e9, allow_nan=False),
    st.sampled_from([0.0, PRETENSION_N, CEILING_N, 1e6, -5.0, 3.0, 8.0]),
)


class CommandPath(RuleBasedStateMachine):
    @initialize()
    def start(self) -> None:
        self.bench = LoopBench(noise=False)
        self.bench.run(0.05)  # fresh telemetry: an enable may be taken
        self.estopped = False
        self.token: str | None = None
        self.ended: list[str] = []
        self.applied = np.full(len(self.bench.names), PRETENSION_N)
        self.last_current = np.zeros(len(self.bench.names))

    def teardown(self) -> None:
        if hasattr(self, "bench"):
            self.bench.close()

    @property
    def loop(self):
        return self.bench.loop

    def _end(self) -> None:
        if self.token is not None:
            self.ended.append(self.token)
        self.token = None
        self.applied[:] = PRETENSION_N

    # -- commands ---------------------------------------------------------------------------
    @rule()
    def enable(self) -> None:
        try:
            token = self.loop.enable()
        except DriverFaultError:
            assert self.loop.fault is not None
            return
        except DriverError as err:  # an open session in use, or telemetry not fresh
            assert "session is open" in str(err) or "telemetry" in str(err), err
            return
        assert not self.estopped, "enabled after an e-stop without clear_fault"
        assert token not in self.ended and token != self.token
        self._end()
        self.token = token

    @rule()
    def disable(self) -> None:
        self.loop.disable()
        self._end()

    @rule()
    def emergency_stop(self) -> None:
        self.loop.emergency_stop()
        self.estopped = True
        self._end()

    @rule()
    def clear_fault(self) -> None:
        self.loop.clear_fault()
        self.estopped = False

    @rule()
    def release(self) -> None:
        self.loop.release()
        self._end()

    @rule(step=st.sampled_from([0.01, 0.06, 0.2]))
    def retune(self, step: float) -> None:
        config = replace(self.loop.controller.config, max_output_step_a=step)
        self.loop.configure(config)

    @rule(
        who=st.sampled_from(["owner", "stranger", "ended", "none"]),
        value=tension,
        tendon=st.integers(0, 11),
    )
    def setpoint(self, who: str, value: float, tendon: int) -> None:
        names = self.bench.names
        session = {
            "owner": self.token,
            "stranger": "session-00000000deadbeef",
            "ended": self.ended[-1] if self.ended else None,
            "none": "",
        }[who]
        now = self.bench.rig.clock.now_s()
        try:
            self.loop.set_setpoints({names[tendon % len(names)]: value}, now, session)
        except SetpointRefused:
            assert who != "owner" or self.token is None
            return
        assert who == "owner" and session == self.token and self.token is not None
        self.applied[tendon % len(names)] = min(max(value, PRETENSION_N), CEILING_N)

    @rule(periods=st.integers(1, 8))
    def run(self, periods: int) -> None:
        if self.token is not None and self.loop.session is None:
            self._end()  # it lapsed, or a fault ended it
        for s in self.bench.run(periods * 0.01):
            step = self.loop.controller.config.max_output_step_a
            rise = s.current_a - self.last_current
            assert np.all(rise <= step + STEP_EPS_A), (rise.max(), step)
            self.last_current = s.current_a
            assert np.all(s.setpoint_n <= CEILING_N + 1e-9)
            assert np.all(s.setpoint_n >= PRETENSION_N - 1e-9)
            if self.loop.session is None:
                self._end()
            if s.enabled and self.token is not None:
                fresh = ~s.setpoint_stale
                assert np.allclose(s.setpoint_n[fresh], self.applied[fresh])
        if self.estopped:  # the drivers have had the frames: nothing is driven
            assert self.bench.motors_at_zero(), self.bench.rig.firmware.drive_currents_a()

    # -- what must hold after every step ----------------------------------------------------
    @invariant()
    def estop_holds_until_cleared(self) -> None:
        if not hasattr(self, "bench"):
            return
        if self.estopped:
            assert not self.loop.enabled and self.loop.fault is not None
            assert self.loop.session is None

    @invariant()
    def an_ended_session_stays_ended(self) -> None:
        if hasattr(self, "bench"):
            assert self.loop.session is None or self.loop.session not in self.ended

    @precondition(lambda self: hasattr(self, "bench") and self.loop.session is not None)
    @rule()
    def the_session_is_the_owners(self) -> None:
        assert self.loop.session == self.token
        assert self.loop.enabled and math.isfinite(self.loop.session_timeout_s)


CommandPath.TestCase.settings = settings(
    max_examples=25,
    stateful_step_count=20,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
test_command_path = CommandPath.TestCase


def test_a_new_session_waits_for_its_first_set_point_then_lapses_on_silence() -> None:
    """A person calls ``~/enable`` and starts ``ros2 topic pub`` with the token: seconds
    pass before its first set-point, and the session waits for it (up to the start grace);
    once heard, ``session_timeout_s`` of silence ends it."""
    from tendon_grasp_ros.control.setpoint_session import SESSION_START_GRACE_S

    bench = LoopBench(noise=False)
    try:
        bench.run(0.05)
        loop, name = bench.loop, bench.names[0]
        t0 = bench.rig.clock.now_s()
        token = loop.enable(t0)
        late = t0 + SESSION_START_GRACE_S - 1.0
        loop.set_setpoints({name: 3.0}, late, token)  # accepted: the session waited
        silence = late + loop.session_timeout_s + 0.01
        with pytest.raises(SetpointRefused, match=f"for {loop.session_timeout_s} s"):
            loop.set_setpoints({name: 3.0}, silence, token)
        token = loop.enable(silence)
        never = silence + SESSION_START_GRACE_S + 0.01
        with pytest.raises(SetpointRefused, match=f"for {SESSION_START_GRACE_S} s"):
            loop.set_setpoints({name: 3.0}, never, token)
    finally:
        bench.close()
