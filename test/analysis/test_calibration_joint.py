"""`tendon-grasp calibrate --joint`: runs of one rig fitted together give one estimate of what
they share, with narrower intervals that still hold the simulated truth; runs that cannot be
known to share a rig are refused, saying why, with no number.

The pair: one test run twice on one simulated rig (lockstep trials, one sim config: the
same JR3 mounting, load cells and seating). The simulator draws its noise step by step from
its seed, the same in every trial: a rerun of the same timing replays it (the same
measurements, refused). The second run settles 0.6 s longer at the pretension before its
tare, so that each of its analysed hold windows (0.6-0.9 s of each 1.2 s step) falls where
the first run's did not: its holds are other draws of the noise. A third run on a rig of
another seed shares no mounting."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
import yaml
from trial_config import PHASES, SETTLE_S

from tendon_grasp_ros.analysis.calibration import (
    CalibrationError,
    calibrate_joint,
    calibrate_run,
    coverage,
    run_data,
    simulated_truth,
)
from tendon_grasp_ros.common.paths import config_dir
from tendon_grasp_ros.common.ros_env import ros_environment
from tendon_grasp_ros.design.study import load_study
from tendon_grasp_ros.hardware.sim.sim_config import load_sim_config, rig_record

pytestmark = pytest.mark.rig  # starts ROS processes or joins DDS

DESIGN, GRASP = "best_2n_optimized", "grasp_1"
SEED = 21
STEPS = 30
REFITS = 200
#: What each run shares with the other run of its mounting in a joint fit.
SHARED = ("efficiencies", "joint_efficiencies", "contact_offsets_m", "jr3_rotation_deg")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """(sim config, bag) of the pair on the rig of :data:`SEED` (the second 0.6 s later into
    the noise) and of one run on the rig of the next seed."""
    from tendon_grasp_ros.experiment.request import TrialRequest
    from tendon_grasp_ros.trial_processes.trial import run_trial

    tmp = tmp_path_factory.mktemp("joint")
    out = []
    for name, seed, settle in (
        ("first", SEED, 1.0),
        ("later", SEED, 1.6),
        ("other", SEED + 1, 1.0),
    ):
        data = yaml.safe_load((config_dir() / "sim.yaml").read_text())
        data["seed"] = seed
        sim = tmp / f"sim_{seed}.yaml"
        sim.write_text(yaml.safe_dump(data))
        req = TrialRequest(
            grasp=GRASP, design=DESIGN, max_steps=STEPS, output_dir=str(tmp / "runs"),
            bag_name=name, ramp_up_s=PHASES[0], hold_s=PHASES[1], ramp_down_s=PHASES[2],
            settle_s=SETTLE_S, pretension_settle_s=settle, engine="lockstep",
            sim_config=str(sim),
        )  # fmt: skip
        result = run_trial(req)
        assert result["valid"], result["reasons"]
        out.append((sim, result["bag"]))
    return out


@pytest.fixture(scope="module")
def pair(runs):
    study = load_study()
    (sim, a), (_, b) = runs[:2]
    return load_sim_config(sim), [run_data(a, study), run_data(b, study)]


def test_each_run_records_the_rig_it_ran_on(runs, pair):
    sim, (a, b) = pair
    assert a.rig == b.rig == rig_record(sim)
    other = run_data(runs[2][1], load_study())
    assert other.rig["seed"] == SEED + 1 and other.rig != a.rig


def test_the_joint_fit_is_narrower_than_each_run_and_holds_the_truth(pair):
    sim, datas = pair
    alone = [calibrate_run(d, bootstrap=REFITS) for d in datas]
    joint = calibrate_joint(datas, bootstrap=REFITS)
    assert [c.data.path for c in joint] == [d.path for d in datas]
    truth = simulated_truth(datas[0], sim)
    ratios: list[float] = []
    for name in SHARED:
        both = np.ones_like(getattr(joint[0], name).identifiable)
        for c in (*alone, *joint):
            both &= getattr(c, name).identifiable
        assert both.sum() >= 0.5 * both.size, name
        j = getattr(joint[0], name)
        # one estimate, the same in each run's row
        np.testing.assert_array_equal(getattr(joint[1], name).value, j.value)
        # narrower than either run alone gives: every value of the mounting's rotation and
        # offsets; of the efficiencies nearly all (an interval the bootstrap widens in one
        # run, where a hold weighs much, may stay as wide jointly). By about 1/sqrt(2) where
        # the runs' errors are independent; the bootstrap draws the k-th holds of both runs
        # together, so what they share at one step of the plan (the same set-points, the
        # same tracking) narrows nothing: over all the shared values, the median ratio
        for c in alone:
            ratio = j.ci95[both] / getattr(c, name).ci95[both]
            if name in ("contact_offsets_m", "jr3_rotation_deg"):
                assert np.all(ratio < 1.0), (name, ratio)
            else:
                assert np.mean(ratio < 1.0) >= 0.9, (name, ratio)
            ratios.extend(ratio.ravel().tolist())
    print(f"joint / alone half-widths: median {np.median(ratios):.3f} of {len(ratios)}")
    assert np.median(ratios) < 0.85
    # and the truth within it. A 95 % interval misses now and then (one of six values in a
    # quarter of the draws of the noise), so: the rotation's three and at least five of the
    # six offsets inside, and none of them off by more than twice its half-width (one in
    # 10^4 per value for an honest interval; one half as wide as it should be fails one
    # draw in three); 90 % of the efficiencies inside
    for name, least in (("jr3_rotation_deg", 3), ("contact_offsets_m", 5)):
        ok, hit = coverage(joint[0], truth)[name]
        est = getattr(joint[0], name)
        off = np.abs(est.value - truth[name]) / est.ci95
        print(f"{name}: error / half-width {np.round(off.ravel(), 2).tolist()}")
        assert ok.all() and hit.sum() >= least and np.all(off <= 2.0), (name, off)
    for name in ("efficiencies", "joint_efficiencies"):
        ok, hit = coverage(joint[0], truth)[name]
        assert hit.sum() >= 0.9 * ok.sum(), (name, hit.sum(), ok.sum())
    # each run keeps its own zero (its own tare)
    assert not np.array_equal(joint[0].zero_wrench.value, joint[1].zero_wrench.value)
    assert joint[0].fitted_with == [str(d.path) for d in datas]


def test_runs_that_cannot_share_a_mounting_are_refused(runs, pair):
    _, (a, b) = pair
    other = run_data(runs[2][1], load_study())
    with pytest.raises(CalibrationError, match="different rigs"):
        calibrate_joint([a, other], bootstrap=0)
    with pytest.raises(CalibrationError, match="same measurements"):
        calibrate_joint([a, a], bootstrap=0)
    unknown = replace(b, rig=None, rig_unknown="no record of its rig")
    with pytest.raises(CalibrationError, match=r"cannot tell.*no record of its rig"):
        calibrate_joint([a, unknown], bootstrap=0)
    with pytest.raises(CalibrationError, match="at least two"):
        calibrate_joint([a], bootstrap=0)


def test_the_command_fits_jointly_or_refuses(runs, tmp_path):
    cli = [sys.executable, "-m", "tendon_grasp_ros.cli", "calibrate", "--bootstrap", "20"]
    env = ros_environment()
    (_, a), (_, b), (_, other) = runs
    r = subprocess.run(
        [*cli, a, b, "--joint", "--json"], capture_output=True, text=True, timeout=300, env=env
    )
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    rows = report["runs"]
    assert [row["joint"]["runs"] for row in rows] == [[a, b], [a, b]]
    assert rows[0]["jr3_rotation_deg"] == rows[1]["jr3_rotation_deg"]
    assert report["joint"]["mountings"] == [{"design": DESIGN, "grasp": GRASP, "runs": [a, b]}]
    assert report["joint"]["rig"]["seed"] == SEED
    text = subprocess.run(
        [*cli, a, b, "--joint"], capture_output=True, text=True, timeout=300, env=env
    )
    assert text.returncode == 0, text.stderr
    assert "joint fit of 2 runs of one rig" in text.stdout
    assert text.stdout.count("JR3 rotation") == 1
    refused = subprocess.run(
        [*cli, a, other, "--joint", "--json"], capture_output=True, text=True, timeout=300,
        env=env,
    )  # fmt: skip
    assert refused.returncode == 1
    assert "no joint fit" in refused.stderr and "different rigs" in refused.stderr
    assert "Traceback" not in refused.stderr
    assert json.loads(refused.stdout)["runs"] == []
