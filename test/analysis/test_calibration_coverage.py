"""`tendon-grasp calibrate` against the simulated rig's truth: its 95 % intervals hold what
the rig applied, and what a run cannot determine is said so, with no number.

A small seeded campaign (lockstep trials of the shipped rig: capstan friction, load-cell
gain errors, seating errors, a turned and shifted JR3; each trial its own seed) is
calibrated; the truth of each run is rebuilt from the simulator's parts
(:func:`simulated_truth`), and the intervals must cover it, for each quantity and over all,
as often as honest 95 % intervals do in 99 draws of 100 (the 90 % per quantity and 95 % over
all of a whole campaign are ``bench/bench_calibration.py``'s). Identifiability is checked
on runs whose truth is set here: a tendon never loaded and two tendons always pulled together."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import yaml
from scipy.stats import binom
from trial_config import PHASES, SETTLE_S

from tendon_grasp_ros.analysis.calibration import (
    COVERED,
    RigModel,
    calibrate_run,
    coverage,
    run_data,
    simulated_truth,
)
from tendon_grasp_ros.common.paths import config_dir
from tendon_grasp_ros.design.study import load_study
from tendon_grasp_ros.hardware.sim.sim_config import load_sim_config

pytestmark = pytest.mark.rig  # starts ROS processes or joins DDS

#: (design, grasp, simulator seed) of the small campaign: four routings, both grasps.
TESTS = (
    ("best_2n_optimized", "grasp_1", 11),
    ("best_n1_pulleys", "grasp_2", 12),
    ("naive_2n_pulleys", "grasp_2", 13),
    ("best_n2_optimized", "grasp_1", 14),
)
STEPS = 30
REFITS = 100


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """Each test of :data:`TESTS` run on the shipped simulated rig with its seed: (sim
    config, run data) pairs."""
    from tendon_grasp_ros.experiment.request import TrialRequest
    from tendon_grasp_ros.trial_processes.trial import run_trial

    tmp = tmp_path_factory.mktemp("coverage")
    study = load_study()
    out = []
    for design, grasp, seed in TESTS:
        data = yaml.safe_load((config_dir() / "sim.yaml").read_text())
        data["seed"] = seed
        sim = tmp / f"sim_{seed}.yaml"
        sim.write_text(yaml.safe_dump(data))
        req = TrialRequest(
            grasp=grasp, design=design, max_steps=STEPS, output_dir=str(tmp / "runs"),
            bag_name=f"{design}__{grasp}", ramp_up_s=PHASES[0], hold_s=PHASES[1],
            ramp_down_s=PHASES[2], settle_s=SETTLE_S, engine="lockstep", sim_config=str(sim),
        )  # fmt: skip
        result = run_trial(req)
        assert result["valid"], result["reasons"]
        out.append((load_sim_config(sim), run_data(result["bag"], study)))
    return out


@pytest.fixture(scope="module")
def calibrated(campaign):
    return [(sim, calibrate_run(d, bootstrap=REFITS)) for sim, d in campaign]


def test_the_truth_is_the_simulators_own(campaign):
    """The truth rebuilt from the simulator's parts is what its rig applies: its model
    wrenches are the simulated rig's statics for any tension, and the contact offsets
    differ from one mounting to the next (not all zero, not the same in every test)."""
    from tendon_grasp_ros.hardware.sim.fingers import sim_fingers
    from tendon_grasp_ros.hardware.sim.statics import rig_statics

    study = load_study()
    offsets = []
    for sim, data in campaign:
        truth = simulated_truth(data, sim)
        model = RigModel(data)
        x = np.concatenate(
            [
                truth["joint_efficiencies"],
                truth["contact_offsets_m"].ravel(),
                truth["jr3_rotation_deg"],
                np.zeros(6),
            ]
        )
        t = np.random.default_rng(0).uniform(0, 10, (5, model.n))
        statics = rig_statics(sim, sim_fingers(study, data.grasp, study.designs[data.design]))
        from tendon_grasp_ros.hardware.sim.physics import LoadCells
        from tendon_grasp_ros.hardware.sim.rig import CALIBRATION_SEED

        seeds = np.random.SeedSequence(sim.seed).spawn(CALIBRATION_SEED + 1)
        gain = LoadCells(
            model.n, sim.load_cell, np.random.default_rng(0),
            calibration_rng=np.random.default_rng(seeds[CALIBRATION_SEED]),
        ).gain  # fmt: skip
        # the model reads load-cell tensions g t; the rig's statics act on the true t
        np.testing.assert_allclose(
            model.wrenches(x, t * gain), (statics.W @ t.T).T, rtol=1e-9, atol=1e-12
        )
        offsets.append(truth["contact_offsets_m"])
    assert all(np.abs(o).max() > 1e-4 for o in offsets)
    assert not np.allclose(offsets[0], offsets[1])


def test_the_intervals_cover_the_simulated_truth(calibrated):
    per = {name: [0, 0] for name in COVERED}
    for sim, c in calibrated:
        truth = simulated_truth(c.data, sim)
        for name, (ok, hit) in coverage(c, truth).items():
            per[name][0] += int(hit.sum())
            per[name][1] += int(ok.sum())
    # No more misses than honest 95 % intervals give in 99 draws of 100, per quantity and
    # over all: of 12 rotations, 3 misses is already that rare, and a 90 % target on so few
    # values fails one draw in eight of intervals that are right. Intervals that hold the
    # truth 85 % of the time fail this nearly always (116 of 137 expected, 124 needed). The
    # campaign's 90 % per quantity and 95 % over all are bench_calibration's (162 runs).
    for name, (hit, n) in per.items():
        assert n > 0, name
        assert hit >= binom.ppf(0.01, n, 0.95), (name, per)
    hit, n = (sum(v[i] for v in per.values()) for i in (0, 1))
    print(f"coverage: {per}, over all {hit} of {n}")
    assert hit >= binom.ppf(0.01, n, 0.95), per
    # the intervals are not so wide as to say nothing: the tendons' efficiencies within
    # a few per cent, the contacts within a millimetre
    for _, c in calibrated:
        e, o = c.efficiencies, c.contact_offsets_m
        assert np.median(e.ci95[e.identifiable]) < 0.05
        assert np.median(o.ci95[o.identifiable]) < 1e-3


def _synthetic(data, truth_x, tensions, noise_n=0.002, seed=0):
    """``data`` with holds of ``tensions`` whose wrenches the model of ``truth_x`` makes,
    plus JR3-like noise: a run whose every answer is set here."""
    model = RigModel(data)
    w = model.wrenches(truth_x, tensions)
    rng = np.random.default_rng(seed)
    w = w + rng.normal(0, noise_n, w.shape) * np.array([1, 1, 1] + [model.L] * 3)
    return replace(data, tensions_n=tensions, wrenches=w, plan_tensions_n=tensions)


def test_what_a_run_cannot_determine_is_said_and_given_no_number(campaign):
    _, data = campaign[0]
    model = RigModel(data)
    rng = np.random.default_rng(1)
    x = model.start()
    x[: model.entries] = rng.uniform(0.8, 0.95, model.entries)
    x[model.entries : model.entries + 3 * model.fingers] = rng.normal(0, 1e-3, 3 * model.fingers)
    x[-9:-6] = [0.3, -0.4, 0.5]
    t = rng.uniform(0, 10, (40, model.n)) * rng.integers(0, 2, (40, model.n))
    never, a, b = 1, 3, 4  # f1_t2 never loaded; f1_t4 pulled as f1_t5 always is
    t[:, never] = 0.0
    t[:, b] = t[:, a]
    c = calibrate_run(_synthetic(data, x, t), bootstrap=0)
    names = data.tendon_names
    e = c.efficiencies
    assert not e.identifiable[never] and np.isnan(e.value[never])
    assert "never loads" in e.why[never]
    for j in (a, b):
        assert not e.identifiable[j], (names[j], e.value[j])
        other = names[b if j == a else a]
        assert other in e.why[j], e.why[j]
    # the rest is identifiable, and right
    rest = [j for j in range(model.n) if j not in (never, a, b)]
    truth = model.projection @ x[: model.entries]
    assert np.all(e.identifiable[rest])
    assert np.all(np.abs(e.value[rest] - truth[rest]) <= 2 * e.ci95[rest])
    # in the JSON: no number, the reason beside it
    row = json.loads(json.dumps(c.as_dict()))
    assert row["efficiencies"]["value"][never] is None
    assert row["efficiencies"]["ci95"][never] is None
    assert "never loads" in row["efficiencies"]["not_identifiable"][never]
    assert all(isinstance(row["efficiencies"]["value"][j], float) for j in rest)
