"""Trial plans from the theory: vertex pairs, tensions, ramp-hold-ramp timing, JSON."""

import numpy as np
import pytest

from tendon_grasp_ros.design.study import evaluate_design, grasp_geometry, load_study
from tendon_grasp_ros.experiment.plan import PHASES, TrialPlan, build_plan, plan_from_study
from tendon_grasp_ros.theory import fingertip_force


@pytest.fixture(scope="module")
def study():
    return load_study()


@pytest.fixture(scope="module")
def plan(study):
    return plan_from_study(study, "grasp_1")


def test_one_step_per_vertex_pair(study, plan):
    ev = evaluate_design(study)["grasp_1"]
    k1, k2 = (len(s.vertices_n) for s in ev.object_force_sets)
    assert len(plan.steps) == k1 * k2 == plan.info["vertex_counts"][0] * k2
    assert sorted(s.pair for s in plan.steps) == [(i, j) for i in range(k1) for j in range(k2)]
    assert plan.tendon_names == [f"f{f}_t{t}" for f in (1, 2) for t in range(1, 7)]
    assert plan.info["grasp"] == "grasp_1" and plan.info["design"] == "naive_2n"


def test_tensions_reproduce_each_pairs_forces_and_wrench(study, plan):
    ev = evaluate_design(study)["grasp_1"]
    geometry = grasp_geometry(study, study.grasps[0])
    R = study.selected.moment_arms
    for step in plan.steps:
        t = np.asarray(step.tensions_n) - plan.pretension_n
        for finger, (vertex, sl) in enumerate(zip(step.pair, (slice(0, 6), slice(6, 12)))):
            f = fingertip_force(geometry[finger].jacobian, R, t[sl])
            assert np.allclose(f, ev.object_force_sets[finger].vertices_n[vertex], atol=1e-6)
        w = sum(ev.wrench_maps[k] @ ev.object_force_sets[k].vertices_n[v]
                for k, v in enumerate(step.pair))  # fmt: skip
        assert np.allclose(step.predicted_wrench, w)


def test_pretension_floor_and_ceilings(study, plan):
    T = np.array([s.tensions_n for s in plan.steps])
    fmax = np.tile(study.selected.max_tensions_n, 2)
    assert T.min() >= plan.pretension_n - 1e-9 and np.isclose(T.min(), 1.0)
    assert np.all(T - fmax <= 1.0 + 1e-9)
    assert plan.ceilings_n == pytest.approx((fmax + 1.0).tolist())
    ev = evaluate_design(study)["grasp_1"]
    busiest = int(np.argmax(T.max(axis=0)))  # the tendon pulled hardest
    assert T[:, busiest].max() > 2.0
    low = build_plan(ev, [plan.tendon_names[:6], plan.tendon_names[6:]],
                     rig_ceilings_n={plan.tendon_names[busiest]: 2.0})  # fmt: skip
    assert max(s.tensions_n[busiest] for s in low.steps) <= 2.0
    assert any(s.clipped for s in low.steps) and not any(s.clipped for s in plan.steps)


def test_ramp_hold_ramp_shape_and_duration(plan):
    assert plan.step_duration_s == 4.0 and plan.duration_s == 4.0 * len(plan.steps)
    k = 5
    target = np.asarray(plan.steps[k].tensions_n)
    t0 = k * plan.step_duration_s
    samples = [s for s in plan.samples() if s.step == k]
    phases = [s.phase for s in samples]
    assert phases.count("ramp_up") == 100 and phases.count("hold") == 200
    assert phases.count("ramp_down") == 100 and set(phases) <= set(PHASES)
    assert np.allclose(plan.setpoints_at(t0).tensions_n, 1.0)
    assert np.allclose(plan.setpoints_at(t0 + 0.5).tensions_n, 1.0 + 0.5 * (target - 1.0))
    assert np.allclose(plan.setpoints_at(t0 + 1.0).tensions_n, target)
    assert np.allclose(plan.setpoints_at(t0 + 2.9).tensions_n, target)
    assert np.allclose(plan.setpoints_at(t0 + 3.25).tensions_n, target - 0.25 * (target - 1.0))
    end = plan.setpoints_at(plan.duration_s + 1.0)
    assert end.phase == "idle" and end.step == -1 and np.allclose(end.tensions_n, 1.0)
    assert plan.hold_windows()[k] == (k, t0 + 1.0, t0 + 3.0)
    all_samples = list(plan.samples())
    assert len(all_samples) == round(plan.duration_s * 100) + 1
    assert np.allclose(np.diff([s.t_s for s in all_samples]), 0.01)
    with pytest.raises(ValueError, match="before the plan starts"):
        plan.setpoints_at(-1.0)


def test_rest_between_steps_is_idle_at_pretension(study):
    p = plan_from_study(study, "grasp_2", max_steps=2, rest_s=0.5, hold_s=1.0)
    s = p.setpoints_at(p.ramp_up_s + p.hold_s + p.ramp_down_s + 0.25)
    assert (s.phase, s.step) == ("idle", 0) and np.allclose(s.tensions_n, 1.0)
    assert p.duration_s == 2 * 3.5


def test_subsets_and_recorded_order(study, plan):
    first = plan_from_study(study, "grasp_1", max_steps=4)
    assert [s.pair for s in first.steps] == [s.pair for s in plan.steps[:4]]
    picked = plan_from_study(study, "grasp_1", pairs=[(3, 1), (0, 2)])
    assert [s.pair for s in picked.steps] == [(3, 1), (0, 2)]
    a = plan_from_study(study, "grasp_1", shuffle_seed=7, max_steps=10)
    b = plan_from_study(study, "grasp_1", shuffle_seed=7, max_steps=10)
    c = plan_from_study(study, "grasp_1", shuffle_seed=8, max_steps=10)
    assert [s.pair for s in a.steps] == [s.pair for s in b.steps] != [s.pair for s in c.steps]
    assert a.info["selection"] == {"pairs": False, "max_steps": 10, "seed": 7}
    with pytest.raises(ValueError, match="out of range"):
        plan_from_study(study, "grasp_1", pairs=[(99, 0)])
    with pytest.raises(ValueError, match="max_steps"):
        plan_from_study(study, "grasp_1", max_steps=0)
    with pytest.raises(ValueError, match="grasp_9"):
        plan_from_study(study, "grasp_9")


def test_json_round_trip_replays_identically(plan):
    again = TrialPlan.from_json(plan.to_json())
    assert again == plan
    for t in (0.0, 1.234, 37.5, plan.duration_s):
        a, b = plan.setpoints_at(t), again.setpoints_at(t)
        assert (a.phase, a.step) == (b.phase, b.step) and np.array_equal(
            a.tensions_n, b.tensions_n
        )
    assert plan.setpoint_dict(plan.setpoints_at(5.0))["f2_t6"] == plan.steps[1].tensions_n[11]
    with pytest.raises(ValueError, match="not a trial plan"):
        TrialPlan.from_json('{"steps": []}')


def test_invalid_plans_are_rejected(plan):
    with pytest.raises(ValueError, match="hold_s"):
        TrialPlan(plan.tendon_names, plan.steps, hold_s=0.0, ceilings_n=plan.ceilings_n)
    with pytest.raises(ValueError, match="unique"):
        TrialPlan(["a", "a"], [], ceilings_n=[1.0, 1.0])
    with pytest.raises(ValueError, match="ceilings"):
        TrialPlan(plan.tendon_names, plan.steps)
    bad = type(plan.steps[0])((0, 0), [100.0] * 12, [0.0] * 6)
    with pytest.raises(ValueError, match="outside"):
        TrialPlan(plan.tendon_names, [bad], ceilings_n=plan.ceilings_n)
