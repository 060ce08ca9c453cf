"""One trial's session (``experiment/trial_session.py``), in plain Python: what it refuses before
a bag exists, what its bag holds from the start, and how ``finish`` joins the sequencer's
account with the bag's analysis."""

import json

import numpy as np
import pytest
import yaml

from tendon_grasp_ros.bag.reader import read_bag
from tendon_grasp_ros.bag.recorder import RUN_RECORD
from tendon_grasp_ros.bag.run_info import PLAN_RECORD, PREDICTION_RECORD, RULES_RECORD, Prediction
from tendon_grasp_ros.design.study import evaluate_design, load_study
from tendon_grasp_ros.experiment.plan import TrialPlan
from tendon_grasp_ros.experiment.request import TrialSettings
from tendon_grasp_ros.experiment.trial_session import TrialSession


def settings(tmp_path, **kw) -> TrialSettings:
    return TrialSettings(output_dir=str(tmp_path / "runs"), bag_name="s", **kw)


@pytest.fixture(scope="module")
def evaluation():
    study = load_study()
    return evaluate_design(study, study.selected)


@pytest.mark.parametrize(
    ("kw", "said"),
    [
        ({"grasp": "grasp_9"}, "grasp 'grasp_9' is not in the study; choose one of"),
        ({"subset": "best", "max_steps": 4}, "subset 'best' unknown"),
        ({"subset": "random", "max_steps": 12}, "a random subset needs shuffle_seed >= 0"),
        ({"subset": "first", "max_steps": 2}, "cannot be compared with its prediction"),
    ],
)
def test_a_trial_it_cannot_run_is_refused_before_any_bag(tmp_path, kw, said):
    with pytest.raises(ValueError, match=said):
        TrialSession(settings(tmp_path, **kw))
    assert not (tmp_path / "runs").exists()  # nothing written for a refused trial


def test_every_vertex_pair_plans_the_predicted_quality(tmp_path, evaluation):
    """The full plan (max_steps 0) holds every pair of finger vertices, so the set of its
    planned wrenches is the grasp wrench set and its quality the theory's own."""
    s = TrialSession(settings(tmp_path))
    try:
        theory = evaluation["grasp_1"]
        k1, k2 = (len(v) for v in theory.finger_wrench_vertices)
        assert len(s.plan.steps) == k1 * k2
        assert s.prediction.quality == pytest.approx(theory.quality)
        assert s.planned_quality == pytest.approx(theory.quality, rel=1e-9)
    finally:
        s.recorder.close()


def test_the_bag_holds_plan_prediction_rules_and_settings_from_the_start(tmp_path):
    s = TrialSession(settings(tmp_path, max_steps=12, hold_s=2.0))
    try:
        bag = read_bag(s.bag_dir)  # readable while the trial is still to run (flushed)
        prediction = Prediction.from_record(bag.metadata[PREDICTION_RECORD])
        assert prediction.quality == pytest.approx(s.prediction.quality)
        np.testing.assert_allclose(prediction.vertices, s.prediction.vertices)
        plan = TrialPlan.from_json(bag.metadata[PLAN_RECORD]["json"])
        assert [st.pair for st in plan.steps] == [st.pair for st in s.plan.steps]
        assert len(plan.steps) == 12
        assert json.loads(bag.metadata[RULES_RECORD]["json"]) == s.hold_rules.as_dict()
        config = yaml.safe_load(bag.metadata[RUN_RECORD]["config_yaml"])
        assert config["trial"]["hold_s"] == 2.0 and config["trial"]["max_steps"] == 12
        assert config["design"]["name"] == s.study.selected.name
    finally:
        s.recorder.close()


def test_finish_puts_the_sequencers_reasons_first_and_writes_the_result(tmp_path):
    s = TrialSession(settings(tmp_path, max_steps=12))
    r = s.finish({"state": "aborted", "abort_reasons": ["an e-stop"], "retries": 1})
    assert r["valid"] is False and r["state"] == "aborted"
    assert r["reasons"][0] == "an e-stop" and len(r["reasons"]) > 1  # and the empty bag's
    assert r["steps_planned"] == 12 and r["retries"] == 1
    assert json.loads((s.bag_dir / "result.json").read_text()) == r
    assert not read_bag(s.bag_dir).truncated  # the bag was closed


def test_a_trial_that_did_not_end_done_is_invalid_even_without_a_reason(tmp_path):
    s = TrialSession(settings(tmp_path, max_steps=12))
    r = s.finish({"state": "stopped"})
    assert r["valid"] is False and r["reasons"][0] == "the trial ended stopped"


def test_a_done_trial_with_nothing_measured_is_invalid_by_the_bags_analysis(tmp_path):
    """The sequencer's 'done' is not enough: the bag's own analysis finds no holds."""
    s = TrialSession(settings(tmp_path, max_steps=12))
    r = s.finish({"state": "done", "abort_reasons": []})
    assert r["valid"] is False and r["state"] == "done" and r["reasons"], r
