"""PI tension controller: step response, anti-windup, limits, floor, ceiling, dt handling."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tendon_grasp_ros.control import MotorModel, PiConfig, PiController

DT_S = 0.01  # 100 Hz
PLANT_TAU_S = 0.02  # first-order tension response of motor + tendon
MOTOR = MotorModel(torque_constant_nm_per_a=0.06, spool_radius_m=0.006)  # 10 N/A
RAW = 0.0  # reference_time_constant_s: feedback on the raw error
TRUE_GAIN_N_PER_A = 7.0  # the plant is 30 % weaker than the model: the I-term must fix it
TOL_N = 1e-6
#: no slew limit: the closed forms below are of the plain PI law
UNLIMITED = 0.0


def plant_step(tension_n: np.ndarray, current_a: np.ndarray, gain: float) -> np.ndarray:
    """Exact discretisation of T' = (gain * i - T) / tau over one control period."""
    a = math.exp(-DT_S / PLANT_TAU_S)
    return a * tension_n + (1 - a) * gain * current_a


def simulate(
    ctrl: PiController,
    setpoints: np.ndarray,
    steps: int,
    gain: float = TRUE_GAIN_N_PER_A,
    t0: np.ndarray | None = None,
) -> np.ndarray:
    """Closed loop; returns the tension trajectory (steps, n)."""
    t = np.zeros(ctrl.n) if t0 is None else t0.copy()
    out = []
    for _ in range(steps):
        u = ctrl.step(setpoints, t, DT_S).output_a
        t = plant_step(t, u, gain)
        out.append(t.copy())
    return np.array(out)


def test_feedforward_alone_reaches_setpoint_with_exact_model() -> None:
    ctrl = PiController(2, PiConfig(kp_a_per_n=0.0, ki_a_per_n_s=0.0, motor=MOTOR))
    traj = simulate(ctrl, np.array([3.0, 8.0]), 100, gain=10.0)
    assert np.allclose(traj[-1], [3.0, 8.0], atol=1e-6)


def test_proportional_only_matches_closed_form_steady_state() -> None:
    kp = 0.05
    ctrl = PiController(
        1,
        PiConfig(
            kp_a_per_n=kp,
            ki_a_per_n_s=0.0,
            motor=MOTOR,
            reference_time_constant_s=RAW,
            max_output_step_a=UNLIMITED,
        ),
    )
    sp = 5.0
    traj = simulate(ctrl, np.array([sp]), 300)
    ff = sp * 0.006 / 0.06
    # T = G (ff + kp (sp - T))  =>  T = G (ff + kp sp) / (1 + G kp)
    expected = TRUE_GAIN_N_PER_A * (ff + kp * sp) / (1 + TRUE_GAIN_N_PER_A * kp)
    assert traj[-1, 0] == pytest.approx(expected, abs=1e-6)
    assert expected < sp - 1.0  # the plant mismatch leaves a large error without I


def test_step_response_settles_without_error() -> None:
    ctrl = PiController(3, PiConfig(kp_a_per_n=0.05, ki_a_per_n_s=2.0, motor=MOTOR))
    sp = np.array([2.0, 5.0, 10.0])
    traj = simulate(ctrl, sp, 200)
    assert np.allclose(traj[-1], sp, rtol=1e-3)
    outside = np.flatnonzero(~np.all(np.abs(traj - sp) <= 0.02 * sp, axis=1))
    settling_s = (outside[-1] + 1) * DT_S if outside.size else 0.0
    assert 0.0 < settling_s < 0.5, f"settles after {settling_s:.2f} s"
    assert traj.max(axis=0) == pytest.approx(sp, rel=0.05)  # at most 5 % overshoot


def test_first_step_terms_by_hand() -> None:
    ctrl = PiController(
        1,
        PiConfig(
            kp_a_per_n=0.1,
            ki_a_per_n_s=3.0,
            motor=MOTOR,
            reference_time_constant_s=RAW,
            max_output_step_a=UNLIMITED,
        ),
    )
    out = ctrl.step([4.0], [1.5], DT_S)
    assert out.error_n[0] == pytest.approx(2.5)
    assert out.output_a[0] == pytest.approx(0.4 + 0.1 * 2.5)  # feed-forward + P (I was 0)
    assert out.integral_a[0] == pytest.approx(3.0 * 2.5 * DT_S)
    assert ctrl.step([4.0], [1.5], DT_S).output_a[0] == pytest.approx(0.65 + 0.075)


def test_output_limits() -> None:
    ctrl = PiController(
        2,
        PiConfig(
            output_min_a=0.0,
            output_max_a=1.0,
            tension_ceiling_n=30.0,
            motor=MOTOR,
            reference_time_constant_s=RAW,
        ),
    )
    out = ctrl.step([30.0, 1.0], [0.0, 20.0], DT_S)
    assert out.output_a.tolist() == [1.0, 0.0]
    assert out.saturated.tolist() == [True, True]


def test_pretension_floor_and_per_tendon_ceiling() -> None:
    ctrl = PiController(
        3,
        PiConfig(
            pretension_n=1.0,
            tension_ceiling_n=(5.0, 8.0, 12.0),
            kp_a_per_n=0.0,
            ki_a_per_n_s=0.0,
            motor=MOTOR,
        ),
    )
    out = ctrl.step([-3.0, 20.0, 20.0], [0.0, 0.0, 0.0], DT_S)
    assert out.setpoint_n.tolist() == [1.0, 8.0, 12.0]
    assert np.allclose(out.output_a, np.array([1.0, 8.0, 12.0]) / 10.0)


@pytest.mark.parametrize("mode", ["back_calculation", "conditional_integration"])
def test_antiwindup_recovers_faster_than_plain_integration(mode: str) -> None:
    """2 s against an unreachable set-point, then a reachable one: count the steps until the
    tension is within 2 % of it; plain integration overshoots for a long time."""

    def recovery_steps(antiwindup: str) -> tuple[int, float]:
        cfg = PiConfig(
            kp_a_per_n=0.05,
            ki_a_per_n_s=2.0,
            output_max_a=1.0,
            tension_ceiling_n=30.0,
            antiwindup=antiwindup,
            motor=MOTOR,
        )
        ctrl = PiController(1, cfg)
        traj = simulate(ctrl, np.array([20.0]), 200)  # 7 N/A x 1 A = 7 N at most
        assert traj[-1, 0] == pytest.approx(7.0, rel=1e-3)
        wound = float(ctrl.integral_a[0])
        after = simulate(ctrl, np.array([4.0]), 300, t0=traj[-1])
        inside = np.abs(after[:, 0] - 4.0) <= 0.08
        return int(np.argmax(inside)) if inside.any() else 10**6, wound

    steps_plain, wound_plain = recovery_steps("none")
    steps, wound = recovery_steps(mode)
    assert wound_plain == pytest.approx(2.0 * 200 * DT_S * (20.0 - 7.0), rel=0.05)
    assert wound < 1.0  # bounded by the output range, not by the time spent saturated
    assert steps * DT_S < 0.3
    assert steps_plain > 5 * steps


def test_conditional_integration_integrates_when_error_leaves_saturation() -> None:
    cfg = PiConfig(
        antiwindup="conditional_integration",
        output_max_a=1.0,
        tension_ceiling_n=30.0,
        motor=MOTOR,
        reference_time_constant_s=RAW,
    )
    ctrl = PiController(1, cfg)
    ctrl.integral_a[:] = 2.0  # saturated high
    before = ctrl.integral_a.copy()
    ctrl.step([20.0], [0.0], DT_S)  # error pushes further: frozen
    assert ctrl.integral_a == pytest.approx(before)
    ctrl.step([2.0], [5.0], DT_S)  # negative error: unwinds
    assert ctrl.integral_a[0] == pytest.approx(2.0 - 2.0 * 3.0 * DT_S)


@pytest.mark.parametrize("dt", [0.0, -0.01, math.nan])
def test_nonpositive_dt_does_not_integrate(dt: float) -> None:
    ctrl = PiController(1, PiConfig(motor=MOTOR, reference_time_constant_s=RAW))
    out = ctrl.step([5.0], [4.0], dt)
    assert out.integral_a[0] == 0.0 and out.dt_s == 0.0
    assert ctrl.dt_nonpositive == 1
    assert out.output_a[0] == pytest.approx(0.5 + 0.05 * 1.0)


def test_absurd_dt_is_clamped_and_counted() -> None:
    ctrl = PiController(
        1, PiConfig(max_dt_s=0.05, ki_a_per_n_s=2.0, motor=MOTOR, reference_time_constant_s=RAW)
    )
    out = ctrl.step([5.0], [4.0], 3.0)
    assert out.dt_s == 0.05 and ctrl.dt_clamped == 1
    assert out.integral_a[0] == pytest.approx(2.0 * 1.0 * 0.05)


def test_integration_is_dt_aware() -> None:
    a, b = (
        PiController(1, PiConfig(motor=MOTOR, reference_time_constant_s=RAW)),
        PiController(1, PiConfig(motor=MOTOR, reference_time_constant_s=RAW)),
    )
    for _ in range(4):
        a.step([5.0], [4.0], 0.005)
    b.step([5.0], [4.0], 0.02)
    assert a.integral_a == pytest.approx(b.integral_a)


def test_gain_change_is_bumpless() -> None:
    ctrl = PiController(1, PiConfig(motor=MOTOR))
    for _ in range(10):
        ctrl.step([5.0], [4.0], DT_S)
    before = ctrl.step([5.0], [5.0], 0.0).output_a[0]
    ctrl.update(ki_a_per_n_s=10.0)
    assert ctrl.step([5.0], [5.0], 0.0).output_a[0] == pytest.approx(before)


def test_bad_inputs_name_the_problem() -> None:
    ctrl = PiController(2)
    with pytest.raises(ValueError, match="expected 2 values"):
        ctrl.step([1.0], [1.0, 1.0], DT_S)
    with pytest.raises(ValueError, match="measured_n must be finite"):
        ctrl.step([1.0, 1.0], [math.nan, 1.0], DT_S)
    with pytest.raises(ValueError, match="antiwindup 'clamp'"):
        PiConfig(antiwindup="clamp")
    with pytest.raises(ValueError, match="output_min_a"):
        PiConfig(output_min_a=2.0, output_max_a=1.0)
    with pytest.raises(ValueError, match="pretension_n"):
        PiConfig(pretension_n=5.0, tension_ceiling_n=(10.0, 4.0))
    with pytest.raises(ValueError, match="spool_radius_m"):
        MotorModel(spool_radius_m=0.0)


def test_reference_model_removes_the_overshoot_of_raw_error_feedback() -> None:
    """The feed-forward alone brings an exact plant to the set-point; feedback on the raw
    error integrates the transient and overshoots, feedback on the reference model does not
    (its first-order model is the plant itself here)."""
    sp = np.array([5.0])

    def peak(reference_s: float) -> float:
        cfg = PiConfig(
            max_output_step_a=UNLIMITED,
            kp_a_per_n=0.05,
            ki_a_per_n_s=2.0,
            reference_time_constant_s=reference_s,
            pretension_n=0.0,
            motor=MOTOR,
        )
        ctrl = PiController(1, cfg)
        ctrl.step(sp * 0, np.zeros(1), 0.0)  # start the reference at the measured 0 N
        traj = simulate(ctrl, sp, 100, gain=10.0)
        assert traj[-1, 0] == pytest.approx(5.0, rel=1e-3)
        return float(traj.max())

    raw, model = peak(RAW), peak(PLANT_TAU_S)
    assert raw > 5.0 * 1.05
    assert model <= 5.0 * 1.005


def test_output_step_limit_holds_after_a_stall():
    from tendon_grasp_ros.control import PiConfig, PiController

    ctrl = PiController(2, PiConfig(max_output_step_a=0.05))
    measured = np.array([5.0, 5.0])
    first = ctrl.step(np.array([5.0, 5.0]), measured, 0.01).output_a
    # A 5 -> 8 N step taken after a 60 ms stall may move the command by one step only.
    after = ctrl.step(np.array([8.0, 2.0]), measured, 0.06).output_a
    assert np.allclose(after - first, [0.05, -0.05])
    outs = [ctrl.step(np.array([8.0, 2.0]), measured, 0.01).output_a for _ in range(3)]
    assert np.allclose(np.diff([after, *outs], axis=0), [[0.05, -0.05]] * 3)
    ctrl.reset()  # after a reset (enable, fault) the first command is free again
    free = ctrl.step(np.array([8.0, 2.0]), measured, 0.01).output_a
    assert abs(free[0] - after[0]) > 0.1
