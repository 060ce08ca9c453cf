"""What a trial is asked to run: one request type for both engines and every command.

:class:`TrialSettings` is what the experiment node runs (its parameters, one per field):
the study, grasp, design, phase timing, subset, and the rules that decide whether the result
can be trusted. :class:`TrialRequest` is a :class:`TrialSettings` plus where it runs: the
engine, the simulated rig (real-time factor, sim config, rates) and a time limit.

Each field's default here is the one default of that setting: every entry point reads it
(``tendon-grasp demo`` and ``campaign``, ``launch/sim_trial.launch.py``, the ``sim_rig`` and
``experiment_node`` parameters, the lockstep engine), and ``test/commands/test_demo.py`` holds them
to it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

from tendon_grasp_ros.analysis.hold_validation import HoldRules
from tendon_grasp_ros.common.errors import TrialFailed as TrialFailed  # offered here too
from tendon_grasp_ros.experiment.sequencer import SupervisionRules

#: "nodes": the rig, theory and experiment nodes as processes over DDS; "lockstep": one
#: process stepping rig, nodes and recorder in turn, as fast as it can.
ENGINES = ("nodes", "lockstep")
#: Vertex pairs of a quick trial: ``tendon-grasp demo`` without ``--full`` and
#: ``launch/sim_trial.launch.py`` (``max_steps:=0`` there: every pair).
QUICK_STEPS = 24


@dataclass
class TrialSettings:
    """What a trial runs: the study, its grasp and design, phase timing, the subset, and the
    rules that decide whether its result can be trusted (defaults from :class:`HoldRules`
    and :class:`SupervisionRules`, where each is explained)."""

    study: str = ""
    grasp: str = "grasp_1"
    design: str = ""
    pretension_n: float = 1.0
    ramp_up_s: float = 0.5
    hold_s: float = 1.0
    ramp_down_s: float = 0.5
    rest_s: float = 0.0
    max_steps: int = 0  # 0: every vertex pair
    subset: str = "informative"  # with max_steps: informative | first | random
    shuffle_seed: int = -1  # < 0: plan order (finger 1 major); random subsets need one
    output_dir: str = "runs"
    bag_name: str = ""  # empty: <time>_<grasp>_<design>
    settle_s: float = HoldRules.settle_s  # dropped at the start of each hold (s)
    pretension_settle_s: float = SupervisionRules.settle_s  # at the pretension before taring
    rig_id: str = ""  # the rig to run on; empty: the one rig on the graph, whatever its id
    tension_tolerance_n: float = HoldRules.tension_tolerance_n
    tension_tolerance_fraction: float = HoldRules.tension_tolerance_fraction
    min_sample_fraction: float = HoldRules.min_sample_fraction
    min_valid_hold_fraction: float = HoldRules.min_valid_fraction
    max_hold_retries: int = HoldRules.max_retries
    liveness_periods: float = SupervisionRules.liveness_periods
    min_controller_rate_fraction: float = SupervisionRules.min_controller_rate_fraction
    saturation_abort_s: float = SupervisionRules.saturation_abort_s
    rig_wait_s: float = SupervisionRules.rig_wait_s
    #: the rig's pre-flight before the motors are enabled (nodes engine: the rig is on the
    #: graph; the lockstep engine builds its own and runs none), and the operator's override
    #: of a failed one (the trial then runs, and its result is invalid, naming the checks)
    preflight: bool = True
    preflight_override: bool = False
    extra: dict[str, Any] = field(default_factory=dict)

    #: What each setting is (the experiment node's parameter descriptions).
    DESCRIPTIONS: ClassVar[dict[str, str]] = {
        "study": "study YAML; empty: the package's config/study.yaml",
        "grasp": "grasp of the study",
        "design": "design of the study; empty: the study's selected design",
        "pretension_n": "tension of every tendon between steps (N); at most the rig's ceiling",
        "ramp_up_s": "ramp from the pretension to a vertex's tensions (s)",
        "hold_s": "hold at a vertex's tensions (s)",
        "ramp_down_s": "ramp back to the pretension (s)",
        "rest_s": "rest at the pretension after each step (s)",
        "max_steps": "steps of a quick subset; 0: every vertex pair",
        "subset": "with max_steps: informative | first | random",
        "shuffle_seed": "seed of a random subset or order; < 0: plan order",
        "output_dir": "directory of the bags",
        "bag_name": "bag name; empty: <time>_<grasp>_<design>",
        "settle_s": "start of each hold not analysed: the tensions settle (s)",
        "pretension_settle_s": "at the pretension this long before the JR3 is tared (s)",
        "rig_id": "rig to run on (the rig nodes' rig_id); empty: the one rig on the graph",
        "tension_tolerance_n": "a hold counts if each tendon's RMS error <= this (N) ...",
        "tension_tolerance_fraction": "... plus this fraction of its set-point",
        "min_sample_fraction": "a hold needs this fraction of the tension and JR3 samples",
        "min_valid_hold_fraction": "a run needs valid holds for this fraction of its steps",
        "max_hold_retries": "a step with a rejected hold is run again this often",
        "liveness_periods": "no tension or JR3 sample for this many control periods aborts",
        "min_controller_rate_fraction": "the controller below this fraction of its rate aborts",
        "saturation_abort_s": "JR3 saturated this long aborts (s; 0: the first saturated"
        " sample; shorter: the hold is rejected)",
        "rig_wait_s": "the rig must come up within this long after the start (s)",
        "preflight": "check the rig (tendon-grasp preflight's checks) before enabling the"
        " motors; a failed check refuses the start",
        "preflight_override": "run on a failed pre-flight: the operator's override, recorded"
        " in the bag; the result is then invalid",
    }
    #: (low, high) of each numeric setting, inclusive: the rules' own ranges where a setting
    #: is one of their rules, else what a trial can physically be (100 N: the load cells').
    RANGES: ClassVar[dict[str, tuple[float, float]]] = {
        "pretension_n": (0.0, 100.0),
        "ramp_up_s": (0.01, 60.0),
        "hold_s": (0.01, 600.0),
        "ramp_down_s": (0.01, 60.0),
        "rest_s": (0.0, 600.0),
        "max_steps": (0, 100_000),
        "shuffle_seed": (-1, 2**31 - 1),
        **{
            name: HoldRules.RANGES[rule]
            for name, rule in (
                ("settle_s", "settle_s"),
                ("tension_tolerance_n", "tension_tolerance_n"),
                ("tension_tolerance_fraction", "tension_tolerance_fraction"),
                ("min_sample_fraction", "min_sample_fraction"),
                ("min_valid_hold_fraction", "min_valid_fraction"),
                ("max_hold_retries", "max_retries"),
            )
        },
        **{
            name: SupervisionRules.RANGES[rule]
            for name, rule in (
                ("pretension_settle_s", "settle_s"),
                ("liveness_periods", "liveness_periods"),
                ("min_controller_rate_fraction", "min_controller_rate_fraction"),
                ("saturation_abort_s", "saturation_abort_s"),
                ("rig_wait_s", "rig_wait_s"),
            )
        },
    }

    def hold_rules(self) -> HoldRules:
        return HoldRules(
            settle_s=self.settle_s,
            tension_tolerance_n=self.tension_tolerance_n,
            tension_tolerance_fraction=self.tension_tolerance_fraction,
            min_sample_fraction=self.min_sample_fraction,
            min_valid_fraction=self.min_valid_hold_fraction,
            max_retries=self.max_hold_retries,
        )

    def supervision_rules(self, control_rate_hz: float, tail_s: float) -> SupervisionRules:
        return SupervisionRules(
            control_rate_hz=control_rate_hz,
            liveness_periods=self.liveness_periods,
            min_controller_rate_fraction=self.min_controller_rate_fraction,
            saturation_abort_s=self.saturation_abort_s,
            settle_s=self.pretension_settle_s,
            tail_s=tail_s,
            rig_wait_s=self.rig_wait_s,
        )


@dataclass
class TrialRequest(TrialSettings):
    """One trial (every :class:`TrialSettings` field) and where it runs."""

    engine: str = "nodes"
    #: the simulated rig's own pace (faster, a busy machine starves the rig and the trial
    #: is aborted)
    real_time_factor: float = 1.0
    sim_config: str = ""
    jr3_rate_hz: float = 100.0
    telemetry_rate_hz: float = 100.0
    timeout_s: float = 3600.0
    #: Nodes engine at a real-time factor <= 1: how far (wall s) the simulated rig's clock
    #: may stay behind the wall clock before the trial is invalid for the machine not keeping
    #: up (``sim_rig:clock_lag_limit_s``; the rig's default, 0.05 s, unless asked). At most
    #: 0.5 s: beyond it the rig gives the time up, and a trial through that is invalid at
    #: any limit. The lockstep engine has no wall clock to lag.
    clock_lag_limit_s: float = 0.05
    #: The simulated rig process's real-time scheduling (nodes engine; Linux SCHED_FIFO
    #: where the system allows it, 0: normal): the control loop's ``thread_priority`` (the
    #: JR3 stream's one below it) and the ``process_priority`` of its other threads, below
    #: it. The lockstep engine steps everything on the caller's thread: nothing to schedule.
    thread_priority: int = 0
    process_priority: int = 0

    #: The request's own ranges (inclusive; ``telemetry_rate_hz`` 0 is the sim config's
    #: rate): the simulated rig's pace (``sim_rig --real-time-factor``: finite, > 0; up to
    #: x1000, far beyond what a machine achieves, where the factor is an upper bound), the
    #: JR3 node's ``publish_rate_hz`` range, the simulated drivers' telemetry range and a
    #: wall-clock limit of at most a day.
    REQUEST_RANGES: ClassVar[dict[str, tuple[float, float]]] = {
        "real_time_factor": (1e-3, 1000.0),
        "jr3_rate_hz": (1.0, 1000.0),
        "telemetry_rate_hz": (0.0, 10_000.0),
        "timeout_s": (1.0, 86_400.0),
        "clock_lag_limit_s": (0.001, 0.5),
    }

    REQUEST_DESCRIPTIONS: ClassVar[dict[str, str]] = {
        "real_time_factor": "simulated seconds per wall second",
        "jr3_rate_hz": "the JR3 stream's rate during the trial (Hz)",
        "telemetry_rate_hz": "load-cell telemetry rate of the simulated drivers (Hz)",
        "timeout_s": "wall-clock limit of the whole trial (s)",
        "clock_lag_limit_s": "lag of the simulated rig's clock that invalidates a trial"
        " (wall s; beyond 0.5 s the rig gives the time up, invalid at any limit)",
    }

    def check(self) -> None:
        """Refuse a request no engine can run, before anything starts: an unknown engine, a
        setting outside its range (:attr:`TrialSettings.RANGES`, the experiment node's
        parameter ranges) or a request value outside :attr:`REQUEST_RANGES`; NaN and inf
        nowhere. ValueError naming the field, the value and what is expected."""
        if self.engine not in ENGINES:
            raise ValueError(f"unknown engine '{self.engine}'; choose one of {ENGINES}")
        ranges = {**self.RANGES, **self.REQUEST_RANGES}
        for name, (low, high) in ranges.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"trial {name}: expected a number, got {value!r}")
            if not (math.isfinite(value) and low <= value <= high):
                raise ValueError(
                    f"trial {name} = {value}: expected a finite value in [{low:g}, {high:g}]"
                    f" ({({**self.DESCRIPTIONS, **self.REQUEST_DESCRIPTIONS})[name]})"
                )
        for name in ("thread_priority", "process_priority"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 99:
                raise ValueError(f"trial {name} = {value!r}: expected an integer in [0, 99]")
        if self.process_priority and self.process_priority >= self.thread_priority:
            raise ValueError(
                f"trial process_priority = {self.process_priority}: expected below"
                f" thread_priority ({self.thread_priority}), e.g. 50 and 10, or 0"
            )
        if 0.0 < self.telemetry_rate_hz < 1.0:
            raise ValueError(
                f"trial telemetry_rate_hz = {self.telemetry_rate_hz}: expected 0 (the sim"
                " config's rate) or at least 1 Hz"
            )

    def settings(self) -> TrialSettings:
        """The trial's own settings (what the experiment node is given)."""
        names = [f.name for f in dataclasses.fields(TrialSettings)]
        return TrialSettings(**{k: getattr(self, k) for k in names})

    def node_params(self) -> dict[str, Any]:
        """The experiment node's parameters of this request: the settings that differ from
        the node's defaults (``extra`` is not a parameter)."""
        defaults = TrialSettings()
        return {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(TrialSettings)
            if f.name != "extra" and getattr(self, f.name) != getattr(defaults, f.name)
        }
