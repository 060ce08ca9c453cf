"""The simulator's loss model: friction counts, capstan pulleys, per-tendon efficiencies,
seating errors of the fingers, the JR3's mounting and the load cells' calibration, each
against a hand-worked expectation; and a whole lockstep trial against the static model of
what its holds must settle to."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from trial_config import PHASES, SETTLE_S

from tendon_grasp_ros.hardware.sim import SimFinger, load_sim_config
from tendon_grasp_ros.hardware.sim.demo_fingers import demo_fingers
from tendon_grasp_ros.hardware.sim.physics import LoadCells
from tendon_grasp_ros.hardware.sim.sim_config import (
    FrictionParams,
    LoadCellParams,
    MountingParams,
    sim_config_from_mapping,
)
from tendon_grasp_ros.hardware.sim.statics import (
    contact_offsets,
    finger_efficiencies,
    pulley_counts,
    rig_statics,
    rotation_rpy,
    sensor_transform,
)

# A 3-joint routing: tendon 1 wraps joint 1, tendon 2 joints 1-2, tendon 3 all three.
R3 = np.array([[0.008, -0.008, 0.008], [0.0, 0.008, -0.0044], [0.0, 0.0, 0.008]])


def ideal(**changes):
    base = load_sim_config()
    lossless = {
        "friction": FrictionParams(model="none"),
        "mounting": MountingParams(),
        "load_cell": replace(base.load_cell, gain_error_std=0.0, offset_error_std_n=0.0),
    }
    return replace(base, **{**lossless, **changes})


def wrench_by_hand(fingers, tensions, points=None, E=None):
    """sum [f, p x f] with f = J^-T (R o E) t, written out."""
    w, k = np.zeros(6), 0
    for i, finger in enumerate(fingers):
        n = len(finger.tendon_names)
        Ri = finger.R if E is None else finger.R * E[i]
        f = np.linalg.solve(finger.J.T, Ri @ tensions[k : k + n])
        p = finger.point_m if points is None else points[i]
        w += np.concatenate([f, np.cross(p, f)])
        k += n
    return w


def test_a_tendon_to_the_last_joint_passes_twelve_pulleys():
    m = pulley_counts(R3, base_pulleys=3, pulleys_per_joint=3)
    # tendon 3: 3 base + 1 guide before joint 1's pulley; +3 per joint wrapped before
    assert m[:, 2].tolist() == [4, 7, 10]
    assert m[0, 2] + 3 * 3 - 1 == 12  # 3 base + 3 at each of its 3 joints
    assert m[1, 1] == 7 and m[0, 0] == 4
    # one pulley per joint and none in the middle: the count of joints wrapped before
    assert pulley_counts(R3, 2, 1)[:, 2].tolist() == [2, 3, 4]


def test_a_capstan_pulley_keeps_exp_minus_mu_theta():
    f = FrictionParams(
        model="capstan", pulley_friction_coefficient=0.01, wrap_angle_deg=90.0,
        base_pulleys=3, pulleys_per_joint=3,
    )  # fmt: skip
    eta = math.exp(-0.01 * math.pi / 2)
    assert f.per_pulley_efficiency == pytest.approx(eta)
    finger = SimFinger("f", ("a", "b", "c"), np.eye(3), R3, np.zeros(3))
    E = finger_efficiencies(finger, f)
    np.testing.assert_allclose(E[:, 2], eta ** np.array([4, 7, 10]))


def test_per_tendon_efficiencies_scale_each_tendon_at_every_joint():
    f = FrictionParams(
        model="per_tendon", transmission_efficiency=0.95, tendon_efficiencies={"b": 0.6}
    )
    finger = SimFinger("f", ("a", "b", "c"), np.eye(3), R3, np.zeros(3))
    E = finger_efficiencies(finger, f)
    np.testing.assert_allclose(E, np.array([[0.95, 0.6, 0.95]] * 3))


def test_per_tendon_names_must_be_tendons_of_the_rig():
    fingers = demo_fingers()
    sim = ideal()
    sim = replace(
        sim, friction=FrictionParams(model="per_tendon", tendon_efficiencies={"f9_t1": 0.5})
    )
    with pytest.raises(ValueError, match="f9_t1"):
        rig_statics(sim, fingers)


def test_the_sensor_transform_moves_the_moment_point_and_turns_the_frame():
    p, f = np.array([0.03, -0.01, 0.02]), np.array([1.0, -2.0, 0.5])
    w = np.concatenate([f, np.cross(p, f)])
    r = np.array([0.002, 0.001, -0.003])
    # a shifted origin: the torque is about the sensor's origin
    ws = sensor_transform([0, 0, 0], r) @ w
    np.testing.assert_allclose(ws, np.concatenate([f, np.cross(p - r, f)]), atol=1e-15)
    # a sensor yawed by 90 deg reads the object's x force on its -y axis
    ws = sensor_transform([0, 0, 90], [0, 0, 0]) @ np.array([1.0, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(ws, [0, -1, 0, 0, 0, 0], atol=1e-15)
    Q = rotation_rpy([0.3, -0.4, 0.5])
    np.testing.assert_allclose(Q.T @ Q, np.eye(3), atol=1e-15)
    assert np.linalg.det(Q) == pytest.approx(1.0)
    # a shear and a rotation: volumes in wrench space are kept (det 1)
    assert np.linalg.det(sensor_transform([0.3, -0.4, 0.5], r)) == pytest.approx(1.0)


def test_seating_errors_are_fixed_per_mounting_and_drawn_per_finger():
    fingers = demo_fingers()
    m = MountingParams(contact_offset_std_m=0.001)
    a = contact_offsets(m, fingers, seed=0)
    assert np.allclose(a[0], contact_offsets(m, fingers, seed=0)[0])  # the same mounting
    assert not np.allclose(a[0], a[1])  # each finger its own seat
    assert not np.allclose(a[0], contact_offsets(m, fingers, seed=1)[0])  # another mounting
    moved = [replace(fingers[0], point_m=fingers[0].point_m + 0.01), fingers[1]]
    assert not np.allclose(contact_offsets(m, moved, seed=0)[0], a[0])  # another placement
    # over many fingers, each axis is N(0, std)
    many = [SimFinger(f"f{k}", ("a", "b", "c"), np.eye(3), R3, np.zeros(3)) for k in range(3000)]
    d = np.array(contact_offsets(m, many, seed=0))
    assert d.mean() == pytest.approx(0.0, abs=5e-5)
    assert d.std() == pytest.approx(0.001, rel=0.05)
    given = MountingParams(contact_offsets_m=((0.001, 0, 0), (0, -0.002, 0)))
    np.testing.assert_allclose(contact_offsets(given, fingers, 0)[1], [0, -0.002, 0])
    with pytest.raises(ValueError, match="one \\[x, y, z\\] per finger"):
        contact_offsets(given, fingers[:1], 0)


def test_the_rig_statics_put_every_loss_where_it_acts():
    fingers = demo_fingers()
    offsets = ((0.001, -0.0005, 0.0), (0.0, 0.0015, -0.001))
    rot, origin = (1.0, -2.0, 3.0), (0.002, 0.0, -0.001)
    sim = ideal(
        mounting=MountingParams(
            contact_offsets_m=offsets, jr3_rotation_deg=rot, jr3_offset_m=origin
        )
    )
    sim = replace(sim, friction=FrictionParams(model="uniform", transmission_efficiency=0.8))
    s = rig_statics(sim, fingers)
    t = np.linspace(1.0, 6.0, s.W.shape[1])
    points = [f.point_m + np.array(d) for f, d in zip(fingers, offsets)]
    w_object = wrench_by_hand(fingers, 0.8 * t, points)
    Q, r = rotation_rpy(rot), np.array(origin)
    f, tau = w_object[:3], w_object[3:]
    expected = np.concatenate([Q.T @ f, Q.T @ (tau - np.cross(r, f))])
    np.testing.assert_allclose(s.W @ t, expected, rtol=1e-12, atol=1e-14)


def test_load_cell_calibration_errors_per_channel():
    p = LoadCellParams(
        noise_std_n=0.0, resolution_n=0.0, offset_n=0.1, gain_error_std=0.03,
        offset_error_std_n=0.05,
    )  # fmt: skip
    cells = LoadCells(4000, p, np.random.default_rng(1), np.random.default_rng(2))
    assert cells.gain.std() == pytest.approx(0.03, rel=0.05)
    assert cells.gain.mean() == pytest.approx(1.0, abs=0.003)
    assert cells.offset_n.mean() == pytest.approx(0.1, abs=0.005)
    assert cells.offset_n.std() == pytest.approx(0.05, rel=0.05)
    T = np.full(4000, 10.0)
    np.testing.assert_allclose(cells.measure(T), cells.gain * 10.0 + cells.offset_n)
    # the same seed, the same calibration: it belongs to the rig, not to the run
    again = LoadCells(4000, p, np.random.default_rng(9), np.random.default_rng(2))
    np.testing.assert_array_equal(again.gain, cells.gain)


def test_the_mounting_section_is_checked(tmp_path):
    import yaml

    from tendon_grasp_ros.common.config_loader import ConfigError
    from tendon_grasp_ros.common.paths import config_dir

    data = yaml.safe_load((config_dir() / "sim.yaml").read_text())
    for key, value, match in (
        ("contact_offset_std_m", 0.02, "contact_offset_std_m"),
        ("contact_offsets_m", [[0.0, 0.0]], r"contact_offsets_m\[0\]"),
        ("contact_offsets_m", [[0.0, 0.0, 0.5]], r"contact_offsets_m\[0\]\[2\]"),
        ("jr3_rotation_deg", [0.0, 10.0, 0.0], r"jr3_rotation_deg\[1\]"),
        ("jr3_offset", [0.0, 0.0, 0.0], "did you mean 'jr3_offset_m'"),
    ):
        bad = yaml.safe_load(yaml.safe_dump(data))
        bad["mounting"][key] = value
        with pytest.raises(ConfigError, match=match):
            sim_config_from_mapping(bad, "sim.yaml")


@pytest.mark.rig
def test_a_realistic_trial_settles_where_the_static_model_says(tmp_path):
    """A lockstep trial on the shipped (lossy, mis-mounted, mis-calibrated) rig: every hold's
    mean wrench is the static model's, within the JR3 noise and the loop's tracking."""
    from tendon_grasp_ros.analysis.run_analysis import analyze_run
    from tendon_grasp_ros.bag.reader import read_bag
    from tendon_grasp_ros.bag.run_info import PLAN_RECORD
    from tendon_grasp_ros.design.study import load_study
    from tendon_grasp_ros.experiment.request import TrialRequest
    from tendon_grasp_ros.experiment.steady_state import settled_map
    from tendon_grasp_ros.trial_processes.trial import run_trial

    req = TrialRequest(
        grasp="grasp_1", design="best_2n_optimized", max_steps=16,
        output_dir=str(tmp_path / "runs"), bag_name="realistic", ramp_up_s=PHASES[0],
        hold_s=PHASES[1], ramp_down_s=PHASES[2], settle_s=SETTLE_S, engine="lockstep",
    )  # fmt: skip
    result = run_trial(req)
    assert result["valid"], result["reasons"]
    run = analyze_run(result["bag"], SETTLE_S)
    bag = read_bag(result["bag"])
    plan = json.loads(bag.metadata[PLAN_RECORD]["json"])
    S = np.array([s["tensions_n"] for s in plan["steps"]]) - plan["pretension_n"]
    steps = [w.step for w in run.holds.windows]
    assert len(steps) == 16
    A, _ = settled_map(load_sim_config(), load_study(), "best_2n_optimized", "grasp_1")
    expected = (S @ A.T)[steps]
    err = run.holds.mean - expected
    span = np.abs(expected).max(axis=0)
    # force within 0.1 N; torque within 2 % of its range and five standard errors of the
    # hold's mean: the JR3 noise averaged over the hold (its spread over its samples) and
    # over the tare's 50 samples (one zero for every hold)
    assert np.abs(err[:, :3]).max() < 0.1, err[:, :3]
    sim = load_sim_config()
    tare_se = sim.jr3.torque_noise_std_nm / np.sqrt(50)
    hold_se = run.holds.std[:, 3:] / np.sqrt(run.holds.samples)[:, None]
    bound = 0.02 * span[3:] + 5.0 * np.sqrt(hold_se**2 + tare_se**2)
    assert np.all(np.abs(err[:, 3:]) < bound), (err[:, 3:], bound)
    # and the losses are there: the lossless rig would read farther away than that
    A0, _ = settled_map(ideal(), load_study(), "best_2n_optimized", "grasp_1")
    assert np.abs(run.holds.mean - (S @ A0.T)[steps])[:, :3].max() > 0.3
