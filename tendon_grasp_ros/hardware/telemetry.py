"""Per-channel telemetry bookkeeping: latest sample, rolling-counter statistics, sensor checks.

The rolling counter of a telemetry frame advances by one per frame modulo ``modulus``. A
forward jump of ``d`` counts ``d - 1`` lost frames; a repeat or a backward step (a jump of
more than half the modulus) is an out-of-order frame, counted and otherwise ignored. A
frame received more than the telemetry timeout after the channel's latest cannot be ordered
by the counter (which runs on while a channel is silent, past half its modulus within 0.64 s
at 200 Hz): it is taken as the channel's present state, and the resynchronisation counted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

from tendon_grasp_ros.hardware.protocol import STATUS_MEANING
from tendon_grasp_ros.hardware.rig_config import MotorSafetyConfig


class TelemetrySample(NamedTuple):
    """One telemetry frame of one tendon, decoded to SI, stamped on the receiving clock
    (immutable; a tuple, as it is made for every frame)."""

    tendon: str
    channel: int
    stamp_s: float
    tension_n: float
    current_a: float
    enabled: bool
    faults: tuple[str, ...]
    counter: int


@dataclass
class ChannelStats:
    """Frame counters of one channel."""

    received: int = 0
    lost: int = 0
    out_of_order: int = 0
    max_gap_frames: int = 0
    resyncs: int = 0


class ChannelMonitor:
    """Tracks one channel's counters and checks its samples against the safety config.

    Parameters
    ----------
    modulus : int
        Modulus of the telemetry rolling counter.
    safety : MotorSafetyConfig
        Thresholds of the lost-frame, frozen-load-cell and broken-tendon checks.
    """

    def __init__(self, modulus: int, safety: MotorSafetyConfig) -> None:
        self.modulus = modulus
        self.safety = safety
        self.stats = ChannelStats()
        self.latest: TelemetrySample | None = None
        self._frozen_frames = 0
        self._frozen_current_a = 0.0
        self._broken_frames = 0
        self._taut_before_slack = False

    def accept(self, sample: TelemetrySample) -> tuple[bool, str | None]:
        """Account for ``sample``; returns (is newer than the last sample, fault reason)."""
        self.stats.received += 1
        fault = None
        prev = self.latest
        if prev is not None and sample.stamp_s - prev.stamp_s > self.safety.telemetry_timeout_s:
            self.stats.resyncs += 1  # silent meanwhile (the timeout's case): frames lost unknown
        elif prev is not None:
            gap = (sample.counter - prev.counter) % self.modulus
            if gap == 0 or gap > self.modulus // 2:
                self.stats.out_of_order += 1
                return False, None
            self.stats.lost += gap - 1
            self.stats.max_gap_frames = max(self.stats.max_gap_frames, gap - 1)
            limit = self.safety.max_consecutive_lost_frames
            if limit and gap - 1 > limit:
                fault = f"{gap - 1} consecutive telemetry frames lost (limit {limit})"
        self.latest = sample
        if sample.faults:
            meaning = "; ".join(STATUS_MEANING.get(n, n) for n in sample.faults)
            fault = f"driver reports {', '.join(sample.faults)} ({meaning})"
        return True, fault or self._check_sensor(prev, sample)

    def _check_sensor(self, prev: TelemetrySample | None, s: TelemetrySample) -> str | None:
        cfg = self.safety
        if prev is not None and s.tension_n == prev.tension_n:
            if self._frozen_frames == 0:
                self._frozen_current_a = prev.current_a
            self._frozen_frames += 1
        else:
            self._frozen_frames = 0
        moved_a = abs(s.current_a - self._frozen_current_a)
        if (
            cfg.frozen_load_cell_frames
            and self._frozen_frames >= cfg.frozen_load_cell_frames
            and moved_a > cfg.frozen_load_cell_current_change_a
        ):
            return (
                f"load cell frozen at {s.tension_n:.3f} N for {self._frozen_frames} frames "
                f"while motor current moved {moved_a:.3f} A"
            )
        slack = s.tension_n < cfg.broken_tendon_tension_n
        driven = abs(s.current_a) > cfg.broken_tendon_current_a
        if slack and driven:
            if self._broken_frames == 0:  # a slack run begins: was the tendon taut before?
                self._taut_before_slack = (
                    prev is not None and prev.tension_n >= cfg.broken_tendon_taut_n
                )
            self._broken_frames += 1
        else:
            self._broken_frames = 0
        n = self._broken_frames
        sudden = cfg.broken_tendon_sudden_frames
        if (cfg.broken_tendon_frames and n >= cfg.broken_tendon_frames) or (
            sudden and self._taut_before_slack and n >= sudden
        ):
            before = " after it was taut" if self._taut_before_slack else ""
            return (
                f"tension {s.tension_n:.3f} N with motor current {s.current_a:.3f} A for "
                f"{n} frames{before}: tendon broken or off its pulley"
            )
        return None
