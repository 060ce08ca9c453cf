"""The measured set as it grows (experiment/live_set.py): fed a trial's markers and JR3
samples hold by hold, it ends at the quality and volume the offline analysis finds in the
same bag, with NaN while its vertices span no hull, and each vertex the hold's mean."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tendon_grasp_ros.analysis.holds import hold_windows
from tendon_grasp_ros.analysis.run_analysis import analyze_run, phase_markers, wrench_samples
from tendon_grasp_ros.bag.reader import read_bag
from tendon_grasp_ros.bag.run_info import parse_phase_marker
from tendon_grasp_ros.experiment.live_set import LiveMeasuredSet
from tendon_grasp_ros.experiment.plan import TrialPlan
from tendon_grasp_ros.experiment.synthetic import write_trial


def grow(bag_dir, **kwargs):
    """Replay a synthetic trial into a LiveMeasuredSet in time order: each hold accepted
    when the marker after it comes, as the sequencer accepts it after its end."""
    pred = write_trial(bag_dir, **kwargs)
    bag = read_bag(bag_dir)
    run = analyze_run(bag_dir)
    plan = TrialPlan.from_json(bag.metadata["tendon_grasp_ros.plan"]["json"])
    live = LiveMeasuredSet(plan, pred, run.rules.settle_s)
    times, W = wrench_samples(bag)
    markers, _ = phase_markers(bag)
    marks = sorted((parse_phase_marker(m)["t"], m) for _, m in markers)
    updates, k = [], 0
    for i, (t, text) in enumerate(marks):
        while k < len(times) and times[k] < t:
            live.on_wrench(times[k], W[k])
            k += 1
        live.on_markers([text])
        prev = parse_phase_marker(marks[i - 1][1]) if i else None
        if prev is not None and prev["phase"] == "hold":
            u = live.accept(prev["step"], prev.get("attempt", 1))
            if u is not None:
                updates.append(u)
    return run, updates, live


def test_the_set_grows_to_the_analysis_quality(tmp_path):
    run, updates, live = grow(tmp_path / "loss", grasp="grasp_1", efficiency=0.7, noise_n=0.003)
    assert run.valid, run.reasons
    assert [u.vertex.step for u in updates] == list(range(81))
    last = updates[-1]
    assert last.quality == pytest.approx(run.measured_quality, rel=1e-12)
    assert last.volume == pytest.approx(run.measured_volume, rel=1e-12)
    assert last.predicted_quality == pytest.approx(run.reference_quality, rel=1e-9)
    assert last.quality_ratio == pytest.approx(0.7, abs=0.01)  # the trial's known loss
    np.testing.assert_allclose(last.vertices, run.holds.mean, rtol=0, atol=1e-12)
    d = run.prediction.dimension
    assert all(math.isnan(u.quality) for u in updates[:d])  # d vertices span no d-D hull
    assert all(math.isfinite(u.predicted_volume) for u in updates[d:])
    assert last.force_portion is not None and live.predicted_force_portion() is not None


def test_a_hold_is_added_once_and_an_unknown_one_not_at_all(tmp_path):
    _, updates, live = grow(tmp_path / "exact", grasp="grasp_2")
    assert updates and live.accept(updates[0].vertex.step, 1) is None  # already in
    assert live.accept(10_000, 1) is None  # no such step
    assert len(live.vertices) == len(updates)


def test_with_a_spoiled_hold_left_out_the_vertices_are_the_analysis_s(tmp_path):
    """A spoiled hold the analysis excludes is not accepted; the windows of every other
    step, its first attempt, give the analysis's vertices."""
    run, updates, _ = grow(tmp_path / "spoiled", grasp="grasp_1", spoiled_steps=(3,))
    assert 3 in run.excluded_steps
    chosen = [u for u in updates if u.vertex.step != 3]
    assert np.allclose(
        [u.vertex.wrench for u in chosen], run.holds.mean, atol=1e-12
    )  # the live set takes what it is given: the sequencer does not accept step 3
    assert len(hold_windows(phase_markers(read_bag(tmp_path / "spoiled"))[0]).windows) == 81
