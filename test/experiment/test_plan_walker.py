"""Sequencing of a trial: phases, markers, pause, abort."""

import json

import numpy as np
import pytest

from tendon_grasp_ros.experiment.plan import PlanStep, TrialPlan
from tendon_grasp_ros.experiment.plan_walker import PlanWalker


def two_step_plan():
    steps = [PlanStep((0, 1), [5.0, 1.0], [0.0] * 6), PlanStep((2, 0), [1.0, 9.0], [0.0] * 6)]
    return TrialPlan(["a", "b"], steps, 1.0, 1.0, 2.0, 1.0, 0.0, 100.0, [11.0, 11.0])


def run(walker, t0, t1, dt=0.01):
    out = []
    for t in np.arange(t0, t1, dt):
        out.append((t, walker.tick(float(t))))
    return out


def test_markers_follow_the_plan():
    r = PlanWalker(two_step_plan())
    assert r.tick(0.0).marker is None  # nothing before start
    r.start(10.0)
    ticks = run(r, 10.0, 18.2)
    markers = [(round(t - 10.0, 2), json.loads(k.marker)) for t, k in ticks if k.marker]
    expected = [
        (0.0, 0, "ramp_up"),
        (1.0, 0, "hold"),
        (3.0, 0, "ramp_down"),
        (4.0, 1, "ramp_up"),
        (5.0, 1, "hold"),
        (7.0, 1, "ramp_down"),
        (8.0, -1, "done"),
    ]
    assert [(m["step"], m["phase"]) for _, m in markers] == [e[1:] for e in expected]
    # each marker within one 10 ms tick of its boundary
    assert np.allclose([t for t, _ in markers], [e[0] for e in expected], atol=0.0101)
    assert markers[1][1]["pair"] == [0, 1]
    hold = [k for t, k in ticks if k.phase == "hold" and k.step == 0]
    assert np.allclose(hold[0].setpoints_n, [5.0, 1.0])
    assert r.state == "done" and ticks[-1][1].progress == 1.0
    assert np.allclose(ticks[-1][1].setpoints_n, 1.0)


def test_pause_freezes_plan_time():
    r = PlanWalker(two_step_plan())
    r.start(0.0)
    r.tick(1.5)
    r.pause(1.5)
    paused = r.tick(30.0)
    assert paused.phase == "paused" and json.loads(paused.marker)["phase"] == "paused"
    assert np.allclose(paused.setpoints_n, [5.0, 1.0])
    r.resume(30.0)
    k = r.tick(30.0)
    assert k.phase == "hold" and k.step == 0 and json.loads(k.marker)["phase"] == "hold"
    assert r.tick(31.49).phase == "hold" and r.tick(31.51).phase == "ramp_down"


def test_abort_ramps_to_pretension():
    r = PlanWalker(two_step_plan())
    r.start(0.0)
    r.tick(2.0)
    r.abort(2.0)
    mid = r.tick(2.5)
    assert mid.phase == "ramp_down" and np.allclose(mid.setpoints_n, [3.0, 1.0])
    end = r.tick(3.0)
    assert end.state == "aborted" and json.loads(end.marker)["phase"] == "aborted"
    assert np.allclose(end.setpoints_n, 1.0)


def test_state_errors():
    r = PlanWalker(two_step_plan())
    with pytest.raises(RuntimeError, match="pause"):
        r.pause(0.0)
    r.start(0.0)
    with pytest.raises(RuntimeError, match="start"):
        r.start(1.0)
