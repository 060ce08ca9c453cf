"""One grasp trial from the study to the bag: plan, prediction, recorder, final analysis.

The experiment node owns one :class:`TrialSession`; everything here is plain Python, so a
script can run the same trial logic with any transport.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from tendon_grasp_ros import __version__
from tendon_grasp_ros.analysis.measured import experimental_quality
from tendon_grasp_ros.bag.recorder import BagRecorder
from tendon_grasp_ros.bag.run_info import (
    PLAN_RECORD,
    PREDICTION_RECORD,
    PREFLIGHT_RECORD,
    RULES_RECORD,
    Prediction,
)
from tendon_grasp_ros.design.study import Study, evaluate_design, load_study
from tendon_grasp_ros.experiment.live_set import LiveMeasuredSet
from tendon_grasp_ros.experiment.plan import TrialPlan, informative_pairs, plan_from_study
from tendon_grasp_ros.experiment.plan_walker import PlanWalker
from tendon_grasp_ros.experiment.request import TrialSettings
from tendon_grasp_ros.experiment.sequencer import TrialSequencer

SUBSETS = ("informative", "first", "random")


def _plan_quality(plan: TrialPlan, prediction: Prediction) -> float:
    """The predicted quality of the plan's vertex pairs; a plan whose pairs leave the origin
    outside their set (quality 0) could only measure 0 against 0, and is refused."""
    W = np.array([step.predicted_wrench for step in plan.steps], dtype=float)
    W[:, 3:] *= prediction.torque_scale_m  # the theory's scaled torques to N m
    problem = None
    try:
        q = experimental_quality(W, prediction.basis, prediction.torque_scale_m).quality
    except ValueError as err:
        problem = str(err)
    else:
        if q <= 0:
            problem = "the origin lies outside the set of its pairs (quality 0)"
    if problem:
        raise ValueError(
            f"a plan of {len(plan.steps)} vertex pairs cannot be compared with its"
            f" prediction: {problem}; run more steps (max_steps, the demo's --steps) or every"
            " pair (max_steps 0)"
        )
    return float(q)


@dataclass(frozen=True)
class TrialPlanning:
    """What a trial's settings plan, before anything runs: the study, the prediction of the
    grasp, the plan of vertex pairs and the plan's predicted quality."""

    study: Study
    prediction: Prediction
    plan: TrialPlan
    planned_quality: float


def plan_trial(settings: TrialSettings) -> TrialPlanning:
    """Plan the trial of ``settings``; ValueError (naming the setting and the fix) for one
    that cannot run: an unknown grasp or subset, a random subset without a seed, too few
    steps to span the grasp wrench set, a plan whose pairs cannot be compared with their
    prediction. Both engines call it before they start anything (the nodes engine before
    its processes), so a trial they cannot run is refused the same way."""
    s = settings
    study = load_study(s.study or None, s.design or None)
    design = study.selected
    evaluation = evaluate_design(study, design)
    if s.grasp not in evaluation:
        choices = list(evaluation)
        raise ValueError(f"grasp '{s.grasp}' is not in the study; choose one of {choices}")
    prediction = Prediction.from_evaluation(s.grasp, design.name, evaluation[s.grasp])
    if s.subset not in SUBSETS:
        raise ValueError(f"subset '{s.subset}' unknown; use one of {SUBSETS}")
    pairs = None
    if s.max_steps and s.subset == "informative":
        pairs = informative_pairs(evaluation[s.grasp], s.max_steps)
    if s.max_steps and s.subset == "random" and s.shuffle_seed < 0:
        raise ValueError("a random subset needs shuffle_seed >= 0 (the seed of the draw)")
    plan = plan_from_study(
        study,
        s.grasp,
        design,
        pretension_n=s.pretension_n,
        ramp_up_s=s.ramp_up_s,
        hold_s=s.hold_s,
        ramp_down_s=s.ramp_down_s,
        rest_s=s.rest_s,
        pairs=pairs,
        max_steps=s.max_steps or None,
        shuffle_seed=None if s.shuffle_seed < 0 else s.shuffle_seed,
    )
    return TrialPlanning(study, prediction, plan, _plan_quality(plan, prediction))


class TrialSession:
    """Plan and prediction of a trial, its plan walker and its bag."""

    def __init__(self, settings: TrialSettings) -> None:
        self.settings = s = settings
        planning = plan_trial(settings)
        self.study = planning.study
        design = self.study.selected
        self.prediction = planning.prediction
        self.plan: TrialPlan = planning.plan
        self.planned_quality = planning.planned_quality
        self.walker = PlanWalker(self.plan)
        self.hold_rules = s.hold_rules()
        #: the measured set as it grows (both engines feed it and publish its updates)
        self.live = LiveMeasuredSet(self.plan, self.prediction, self.hold_rules.settle_s)
        name = s.bag_name or time.strftime("%Y%m%d_%H%M%S") + f"_{s.grasp}_{design.name}"
        self.bag_dir = Path(s.output_dir) / name
        config = {
            "tendon_grasp_ros_version": __version__,
            "trial": {k: v for k, v in s.__dict__.items() if k != "extra"},
            "extra": s.extra,
            "study": self.study.raw,
            "study_file": str(self.study.source),
            "design": {
                "name": design.name,
                "routing": design.signs.tolist(),
                "radii_m": design.radii_m.tolist(),
                "max_tensions_n": design.max_tensions_n.tolist(),
            },
        }
        self.recorder = BagRecorder(self.bag_dir, config=yaml.safe_dump(config, sort_keys=False))
        self.recorder.add_metadata(PREDICTION_RECORD, self.prediction.to_record())
        self.recorder.add_metadata(PLAN_RECORD, {"json": self.plan.to_json()})
        self.recorder.add_metadata(RULES_RECORD, {"json": json.dumps(self.hold_rules.as_dict())})
        self.recorder.flush()

    def sequencer(
        self,
        control_rate_hz: float,
        tail_s: float,
        *,
        require_rig: bool,
        logger: logging.Logger | None = None,
    ) -> TrialSequencer:
        """The trial's sequencer over this session's plan walker and rules."""
        return TrialSequencer(
            self.walker,
            self.hold_rules,
            self.settings.supervision_rules(control_rate_hz, tail_s),
            require_rig=require_rig,
            # the pre-flight checks the rig before its motors are enabled: on the graph
            # (the experiment node's probe) or in the process (the lockstep engine's)
            preflight=self.settings.preflight,
            preflight_override=self.settings.preflight_override,
            logger=logger,
        )

    def finish(self, sequence: dict[str, Any]) -> dict[str, Any]:
        """Close the bag and analyse it as offline analysis would; ``sequence`` is the
        sequencer's :meth:`~TrialSequencer.summary`. The result is valid only when both the
        trial ran to its end undisturbed and the bag's analysis finds it valid; it is also
        written to ``result.json`` in the bag directory."""
        from tendon_grasp_ros.analysis.run_analysis import analyze_run

        preflight = sequence.get("preflight")
        if preflight is not None and not self.recorder.closed:
            # the bag keeps the rig's pre-flight, and the operator's override of a failed one
            self.recorder.add_metadata(PREFLIGHT_RECORD, {"json": json.dumps(preflight)})
        self.recorder.close()
        run = analyze_run(self.bag_dir)
        result = run.as_dict()
        reasons = list(sequence.get("abort_reasons", []))
        if sequence.get("state") != "done" and not reasons:
            reasons.append(f"the trial ended {sequence.get('state')}")
        reasons += [r for r in result["reasons"] if r not in reasons]
        if preflight is not None:
            failed = [c for c in preflight.get("checks", []) if not c.get("ok")]
            if preflight.get("override"):
                what = "; ".join(f"{c.get('name')}: {c.get('detail')}" for c in failed)
                reasons.append(f"the pre-flight failed and the operator overrode it ({what})")
        result.update(
            valid=not reasons and run.valid,
            reasons=reasons,
            state=sequence.get("state"),
            bag=str(self.bag_dir),
            steps_planned=len(self.plan.steps),
            online_rejected_holds=sequence.get("rejected_holds", []),
            retries=sequence.get("retries", 0),
            rig_id=sequence.get("rig_id"),
            limits=sequence.get("limits"),
            preflight=preflight,
        )
        (self.bag_dir / "result.json").write_text(json.dumps(result, indent=1))
        write_report(self.bag_dir, result)
        return result


def write_report(bag_dir: Path, result: dict[str, Any]) -> Path | None:
    """``report.html`` beside the bag (``analysis/trial_report.py``): a view of ``result``,
    which is already written; a report that cannot be written is a warning, never a lost
    or changed result."""
    from tendon_grasp_ros.analysis.trial_report import write_trial_report

    try:
        return write_trial_report(bag_dir, result)
    except Exception as err:  # any failure of the view: the result stands as written
        logging.getLogger(__name__).warning(
            "%s: report.html not written: %s: %s", bag_dir, type(err).__name__, err
        )
        return None
