"""The PI tension controller and the fixed-rate loop runner.

* :class:`PiController` (with :class:`PiConfig`, :class:`MotorModel`, :class:`PiOutput`):
  vectorised PI on load-cell tension with motor-model feed-forward, output limits,
  anti-windup (back calculation or conditional integration), a per-tendon tension ceiling
  and a pretension floor; a pure ``step(setpoints_n, measured_n, dt_s)``.
* :class:`FixedRateLoop` (with :class:`LoopTiming`): a callback at a fixed rate on its own
  thread, against absolute deadlines, skipping and counting missed periods;
  :class:`SteppedLoop`, the same loop stepped by its caller (the lockstep engine).
* Loop clocks: :class:`MonotonicClock`, :class:`SimLoopClock` and :func:`loop_clock_of`,
  so the simulated clock drives the same loop in simulation.
* :class:`TensionLoop` (with :class:`TensionSample`): the controller on a motor array, with
  enable, emergency stop, fault latch, the set-point timeout and the set-point session
  (:class:`SetpointRefused`, :func:`session_of`).

No module here imports rclpy or ROS message types.
"""

from tendon_grasp_ros.control.clocks import (
    LoopClock,
    MonotonicClock,
    SimLoopClock,
    loop_clock_of,
    sim_loop_clock,
)
from tendon_grasp_ros.control.loop import FixedRateLoop, LoopTiming, SteppedLoop, TimingStats
from tendon_grasp_ros.control.pi import (
    ANTIWINDUP_MODES,
    MotorModel,
    PiConfig,
    PiController,
    PiOutput,
)
from tendon_grasp_ros.control.setpoint_session import (
    SESSION_TIMEOUT_S,
    SetpointRefused,
    session_of,
)
from tendon_grasp_ros.control.tension_loop import TensionLoop, TensionSample

__all__ = [
    "ANTIWINDUP_MODES",
    "SESSION_TIMEOUT_S",
    "FixedRateLoop",
    "LoopClock",
    "LoopTiming",
    "MonotonicClock",
    "MotorModel",
    "PiConfig",
    "PiController",
    "PiOutput",
    "SetpointRefused",
    "SimLoopClock",
    "SteppedLoop",
    "TensionLoop",
    "TensionSample",
    "TimingStats",
    "loop_clock_of",
    "session_of",
    "sim_loop_clock",
]
