"""`tendon-grasp calibrate`: a trial on a rig of known losses, calibrated, gives them back;
the losses file it writes changes the theory's predictions as the losses say."""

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
    calibrate_run,
    combine,
    run_data,
)
from tendon_grasp_ros.common.config_loader import ConfigError
from tendon_grasp_ros.common.paths import config_dir
from tendon_grasp_ros.common.ros_env import ros_environment
from tendon_grasp_ros.design.rig_losses import RigLosses, load_losses
from tendon_grasp_ros.design.study import evaluate_design, load_study

pytestmark = pytest.mark.rig  # starts ROS processes or joins DDS

DESIGN, GRASP = "best_2n_optimized", "grasp_1"
OFFSETS = [[0.001, -0.0008, 0.0005], [-0.0006, 0.0012, -0.001]]
ROTATION = [1.0, -1.5, 2.0]
# the wraps model e = 0.9 x 0.95^(wraps - 1), each tendon off it by +-3 %, finger 2 3 % lower
WRAPS = np.array([1, 1, 2, 2, 3, 3])  # best 2N optimized: joints each tendon wraps
TRUTH = {
    f"f{i}_t{j + 1}": float(
        0.9 * 0.95 ** (WRAPS[j] - 1) * (1 + 0.03 * (-1) ** j) * (1.0 if i == 1 else 0.97)
    )
    for i in (1, 2)
    for j in range(6)
}


@pytest.fixture(scope="module")
def known_rig_run(tmp_path_factory):
    """A 40-step lockstep trial on a rig with per-tendon efficiencies, seating errors and a
    turned JR3 (no load-cell gain error: it would be part of each efficiency)."""
    from tendon_grasp_ros.experiment.request import TrialRequest
    from tendon_grasp_ros.trial_processes.trial import run_trial

    tmp = tmp_path_factory.mktemp("calibration")
    data = yaml.safe_load((config_dir() / "sim.yaml").read_text())
    data["friction"].update(model="per_tendon", tendon_efficiencies=TRUTH)
    data["mounting"] = {"contact_offsets_m": OFFSETS, "jr3_rotation_deg": ROTATION}
    data["load_cell"].update(gain_error_std=0.0, offset_error_std_n=0.0)
    sim = tmp / "sim.yaml"
    sim.write_text(yaml.safe_dump(data))
    req = TrialRequest(
        grasp=GRASP, design=DESIGN, max_steps=40, output_dir=str(tmp / "runs"),
        bag_name="known", ramp_up_s=PHASES[0], hold_s=PHASES[1], ramp_down_s=PHASES[2],
        settle_s=SETTLE_S, engine="lockstep", sim_config=str(sim),
    )  # fmt: skip
    result = run_trial(req)
    assert result["valid"], result["reasons"]
    return result["bag"]


@pytest.fixture(scope="module")
def calibrated(known_rig_run):
    return calibrate_run(run_data(known_rig_run, load_study()))


def test_the_configured_losses_come_back(calibrated):
    c = calibrated
    truth = np.array([TRUTH[n] for n in c.data.tendon_names])
    err = np.abs(c.efficiencies.value - truth)
    # every estimate within its interval (with a little room for the noise of 40 holds) ...
    assert np.all(err <= 1.5 * c.efficiencies.ci95 + 0.002), (err, c.efficiencies.ci95)
    # ... and the tendons the holds load well within 0.5 %
    well = c.efficiencies.ci95 < 0.01
    assert well.sum() >= 8 and np.all(err[well] < 0.005), err
    # the contacts and the JR3's turn within their intervals (the same room), and those
    # within 0.1 mm and 0.2° (each tendon's efficiency at each joint is an unknown of its
    # own: 40 holds tell the rotation less closely than one efficiency per tendon would;
    # how often the intervals hold the truth is test_calibration_coverage's)
    for est, truth, width in (
        (c.contact_offsets_m, OFFSETS, 1e-4),
        (c.jr3_rotation_deg, ROTATION, 0.2),
    ):
        err = np.abs(est.value - np.asarray(truth))
        assert np.all(err <= 1.5 * est.ci95), (err, est.ci95)
        assert np.all(est.ci95 < width), est.ci95


def test_the_calibrated_prediction_is_what_was_measured(calibrated):
    c = calibrated
    assert c.calibrated_quality == pytest.approx(c.measured_quality, rel=0.02)
    assert c.calibrated_volume_root == pytest.approx(c.measured_volume_root, rel=0.01)
    # the uncalibrated prediction is far off: the losses are large
    assert c.measured_quality < 0.75 * c.predicted_quality


def test_the_wraps_model_is_fitted_over_the_tendons(calibrated):
    losses = combine([calibrated])
    assert losses.base_efficiency == pytest.approx(0.9 * 0.985, abs=0.03)
    assert losses.per_joint_efficiency == pytest.approx(0.95, abs=0.03)
    assert losses.tendon_efficiencies[DESIGN]["f2_t6"] == pytest.approx(TRUTH["f2_t6"], abs=0.005)


def test_a_losses_file_round_trips_and_changes_the_theory(calibrated, tmp_path):
    losses = combine([calibrated])
    path = tmp_path / "losses.yaml"
    path.write_text(losses.to_yaml())
    back = load_losses(path)
    assert back.tendon_efficiencies[DESIGN] == pytest.approx(losses.tendon_efficiencies[DESIGN])
    assert back.base_efficiency == pytest.approx(losses.base_efficiency)
    np.testing.assert_allclose(back.contact_offsets_m[GRASP], OFFSETS, atol=1e-4)
    study = load_study()
    # a uniform loss scales the whole set: quality x e, exactly
    uniform = RigLosses(base_efficiency=0.8, per_joint_efficiency=1.0)
    plain = evaluate_design(study, study.designs[DESIGN])
    lossy = evaluate_design(study, study.designs[DESIGN], uniform)
    for g in plain:
        assert lossy[g].quality == pytest.approx(0.8 * plain[g].quality, rel=1e-9)
    # the calibrated design, as the theory now predicts it, is below the lossless one
    assert evaluate_design(study, study.designs[DESIGN], back)[GRASP].quality < 0.8 * (
        plain[GRASP].quality
    )


def test_too_few_holds_are_refused(known_rig_run):
    data = run_data(known_rig_run, load_study())
    few = replace(data, tensions_n=data.tensions_n[:4], wrenches=data.wrenches[:4])
    with pytest.raises(CalibrationError, match="4 holds cannot fit"):
        calibrate_run(few)


def test_a_bad_losses_file_is_a_clear_error(tmp_path):
    good = RigLosses(base_efficiency=0.9, contact_offsets_m={"grasp_1": [(0, 0, 0)] * 2})
    for text, key in (
        (good.to_yaml().replace("base_efficiency: 0.9", "base_efficiency: .nan"), "base_eff"),
        (good.to_yaml().replace("format: tendon_grasp_ros/rig_losses/1", "format: x"), "format"),
        (good.to_yaml() + "extra: 1\n", "extra"),
        (good.to_yaml().replace("- - 0.0", "- - 0.5"), r"grasp_1\[0\]\[0\]"),
    ):
        path = tmp_path / "bad.yaml"
        path.write_text(text)
        with pytest.raises(ConfigError, match=key):
            load_losses(path)


def test_the_command_writes_a_losses_file_that_quality_takes(known_rig_run, tmp_path):
    out = tmp_path / "losses.yaml"
    cli = [sys.executable, "-m", "tendon_grasp_ros.cli"]
    env = ros_environment()
    r = subprocess.run(
        [*cli, "calibrate", known_rig_run, "--json", "--out", str(out)],
        capture_output=True, text=True, timeout=120, env=env,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    (row,) = report["runs"]
    assert row["design"] == DESIGN and row["holds"] == 40
    assert row["calibrated_quality"] == pytest.approx(row["measured_quality"], rel=0.02)
    q = subprocess.run(
        [*cli, "quality", "--design", DESIGN, "--losses", str(out), "--json"],
        capture_output=True, text=True, timeout=120, env=env,
    )  # fmt: skip
    assert q.returncode == 0, q.stderr
    assert json.loads(q.stdout)["grasps"][GRASP]["quality"] == pytest.approx(
        row["calibrated_theory_quality"], rel=1e-9
    )
    missing = subprocess.run(
        [*cli, "calibrate", str(tmp_path / "nothing")], capture_output=True, text=True,
        timeout=120, env=env,
    )  # fmt: skip
    assert missing.returncode == 1 and "no such bag" in missing.stderr
    assert "Traceback" not in missing.stderr
