"""Safety limits that cannot be switched off: the rig's absolute limits (``rig.yaml``
``limits``) against their physical maxima, the controller's settings against those limits
however they are made, the driver's last line, and a set-point of 1e6 N on the simulated rig.
"""

from __future__ import annotations

import logging
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from sim_bench import LoopBench

from tendon_grasp_ros.common.config_loader import load_yaml_mapping
from tendon_grasp_ros.common.log_throttle import ThrottledLogger
from tendon_grasp_ros.control import MotorModel, PiConfig, PiController
from tendon_grasp_ros.control.pi import PiConfigError
from tendon_grasp_ros.hardware import ConfigError, config_dir, load_rig_config
from tendon_grasp_ros.hardware.rig_config import (
    PHYSICAL_MAX_CURRENT_A,
    PHYSICAL_MAX_TENSION_N,
    RigLimits,
)
from tendon_grasp_ros.hardware.sim import load_sim_config

INF, NAN = math.inf, math.nan
RIG_YAML = config_dir() / "rig.yaml"
DBC = config_dir() / "tendon_rig.dbc"


def rig_yaml_with(tmp_path: Path, old: str, new: str) -> Path:
    text = RIG_YAML.read_text()
    assert old in text, old
    bad = tmp_path / "rig.yaml"
    bad.write_text(text.replace(old, new).replace("dbc_file: tendon_rig.dbc", f"dbc_file: {DBC}"))
    return bad


# -- YAML numbers ---------------------------------------------------------------------------
@pytest.mark.parametrize("text", ["1.0e12", "1e12", "1.0e+12", "1E12", "+1e12"])
def test_every_exponent_form_is_a_number(tmp_path: Path, text: str) -> None:
    f = tmp_path / "n.yaml"
    f.write_text(f"a: {text}\nb: -2.5e-3\nc: f1_t1\nd: 12\n")
    data = load_yaml_mapping(f)
    assert data == {"a": 1e12, "b": -2.5e-3, "c": "f1_t1", "d": 12}
    assert isinstance(data["a"], float)


def test_the_sim_loader_reads_exponents_without_a_dot_or_sign(tmp_path: Path) -> None:
    text = (config_dir() / "sim.yaml").read_text()
    assert "rotor_inertia_kg_m2: 2.0e-6" in text
    f = tmp_path / "sim.yaml"
    f.write_text(text.replace("rotor_inertia_kg_m2: 2.0e-6", "rotor_inertia_kg_m2: 3e-6"))
    assert load_sim_config(f).motor.rotor_inertia_kg_m2 == 3e-6


# -- rig.yaml -------------------------------------------------------------------------------
def test_the_rig_limits_load_and_bound_the_operating_limit() -> None:
    cfg = load_rig_config()
    assert cfg.limits == RigLimits(30.0, 3.0, False)
    assert cfg.limits.source == str(RIG_YAML)
    assert cfg.motor.current_limit_a <= cfg.limits.current_limit_a
    assert cfg.limits.tension_ceiling_n <= PHYSICAL_MAX_TENSION_N
    assert cfg.limits.current_limit_a <= PHYSICAL_MAX_CURRENT_A


@pytest.mark.parametrize(
    ("old", "new", "key", "said"),
    [
        ("tension_ceiling_n: 30.0", "tension_ceiling_n: 1.0e+12", "limits.tension_ceiling_n",
         "above the physical maximum 100.0 N"),
        ("tension_ceiling_n: 30.0", "tension_ceiling_n: 1.0e12", "limits.tension_ceiling_n",
         "above the physical maximum 100.0 N"),
        ("tension_ceiling_n: 30.0", "tension_ceiling_n: 1e12", "limits.tension_ceiling_n",
         "above the physical maximum 100.0 N"),
        ("tension_ceiling_n: 30.0", "tension_ceiling_n: 150.0", "limits.tension_ceiling_n",
         "150.0 N is above the physical maximum 100.0 N"),
        ("tension_ceiling_n: 30.0", "tension_ceiling_n: .inf", "limits.tension_ceiling_n",
         "finite"),
        ("tension_ceiling_n: 30.0", "tension_ceiling_n: .nan", "limits.tension_ceiling_n",
         "finite"),
        ("tension_ceiling_n: 30.0", "tension_ceiling_n: 0.0", "limits.tension_ceiling_n",
         "> 0"),
        ("tension_ceiling_n: 30.0", "tension_ceiling_n: -5", "limits.tension_ceiling_n", "> 0"),
        ("current_limit_a: 3.0      #", "current_limit_a: 1.0e+12  #", "limits.current_limit_a",
         "above the physical maximum 10.0 A"),
        ("current_limit_a: 3.0      #", "current_limit_a: 12.0     #", "limits.current_limit_a",
         "12.0 A is above the physical maximum 10.0 A"),
        ("current_limit_a: 3.0      #", "current_limit_a: .inf     #", "limits.current_limit_a",
         "finite"),
        ("current_limit_a: 3.0                    #", "current_limit_a: 1.0e+12 #",
         "motor.current_limit_a", "<= limits.current_limit_a (3.0 A), got 1000000000000.0"),
        ("current_limit_a: 3.0                    #", "current_limit_a: 3.5 #",
         "motor.current_limit_a", "got 3.5"),
        ("current_limit_a: 3.0                    #", "current_limit_a: .nan #",
         "motor.current_limit_a", "finite"),
        ("drivers_can_push: false", "drivers_can_push: maybe", "limits.drivers_can_push",
         "true or false"),
        ("limits:\n", "limits_gone:\n", "limits", "is missing"),
    ],
)  # fmt: skip
def test_rig_yaml_limits_are_checked_on_load(
    tmp_path: Path, old: str, new: str, key: str, said: str
) -> None:
    bad = rig_yaml_with(tmp_path, old, new)
    with pytest.raises(ConfigError) as info:
        load_rig_config(bad)
    msg = str(info.value)
    assert str(bad) in msg and f"'{key}'" in msg and said in msg, msg


def test_no_path_around_the_rig_limits() -> None:
    cfg = load_rig_config()
    with pytest.raises(ConfigError, match=r"motor\.current_limit_a"):
        replace(cfg, motor=replace(cfg.motor, current_limit_a=5.0))
    with pytest.raises(ConfigError, match=r"physical maximum 100\.0 N"):
        replace(cfg.limits, tension_ceiling_n=1e6)
    with pytest.raises(ConfigError, match=r"physical maximum 10\.0 A"):
        RigLimits(current_limit_a=1e12)
    with pytest.raises(ConfigError, match="finite"):
        RigLimits(tension_ceiling_n=NAN)
    with pytest.raises(ConfigError, match=r"limits\.drivers_can_push"):
        RigLimits(drivers_can_push="no")
    # lowering the absolute limit below the operating one is refused as well
    with pytest.raises(ConfigError, match=r"motor\.current_limit_a"):
        replace(cfg, limits=replace(cfg.limits, current_limit_a=2.0))


# -- the controller's settings --------------------------------------------------------------
RIG_LIMITS = load_rig_config().limits


@pytest.mark.parametrize(
    ("changes", "said"),
    [
        (dict(tension_ceiling_n=INF), "tension_ceiling_n [inf]"),
        (dict(tension_ceiling_n=NAN), "tension_ceiling_n [nan]"),
        (dict(tension_ceiling_n=1e6), "1000000.0 N is above the rig's absolute limit 30.0 N"),
        (dict(tension_ceiling_n=(20.0, 31.0)), "31.0 N is above the rig's absolute limit"),
        (dict(tension_ceiling_n=(20.0, INF)), "finite"),
        (dict(tension_ceiling_n=0.0), "> 0"),
        (dict(tension_ceiling_n=()), "at least one value"),
        (dict(output_max_a=INF), "output_max_a must be a finite number, got inf"),
        (dict(output_max_a=NAN), "output_max_a must be a finite number, got nan"),
        (dict(output_max_a=3.5), "output_max_a 3.5 A must be > 0 and at most the rig's"),
        (dict(output_min_a=-3.0), "output_min_a -3.0 A must be at least 0 A: a tendon cannot"),
        (dict(output_min_a=-1e-3), "a tendon cannot push"),
        (dict(output_min_a=NAN), "output_min_a must be a finite number"),
        (dict(pretension_n=NAN), "pretension_n must be a finite number"),
        (dict(pretension_n=INF), "pretension_n must be a finite number"),
        (dict(pretension_n=28.0), "pretension_n (28.0) < tension_ceiling_n"),
        (dict(kp_a_per_n=NAN), "kp_a_per_n must be a finite number"),
        (dict(kp_a_per_n=INF), "kp_a_per_n must be a finite number"),
        (dict(ki_a_per_n_s=INF), "ki_a_per_n_s must be a finite number"),
        (dict(tracking_time_constant_s=NAN), "tracking_time_constant_s must be a finite"),
        (dict(reference_time_constant_s=INF), "reference_time_constant_s must be a finite"),
        (dict(max_output_step_a=INF), "max_output_step_a must be a finite"),
        (dict(max_dt_s=INF), "max_dt_s must be a finite"),
        (dict(motor=MotorModel(0.06, 0.006)), None),  # accepted
    ],
)
def test_every_setting_is_checked_against_the_limits(changes: dict, said: str | None) -> None:
    base = PiConfig(limits=RIG_LIMITS)
    if said is None:
        assert replace(base, **changes).limits == RIG_LIMITS
        return
    with pytest.raises(PiConfigError) as info:
        replace(base, **changes)
    assert said in str(info.value)
    if "absolute" in said or "cannot push" in said:
        assert str(RIG_YAML) in str(info.value)  # names where the limit comes from
    flat = {k: (list(v) if isinstance(v, tuple) else v) for k, v in changes.items()}
    with pytest.raises(PiConfigError, match="invalid PI configuration"):
        PiConfig.from_flat(base.flat() | flat, limits=RIG_LIMITS)


@pytest.mark.parametrize("value", [INF, NAN])
def test_the_motor_model_is_finite(value: float) -> None:
    with pytest.raises(PiConfigError, match="finite"):
        MotorModel(torque_constant_nm_per_a=value)
    with pytest.raises(PiConfigError, match="finite"):
        MotorModel(spool_radius_m=value)


def test_negative_output_only_where_the_drivers_can_push() -> None:
    pushing = RigLimits(30.0, 3.0, True)
    assert PiConfig(output_min_a=-3.0, limits=pushing).output_min_a == -3.0
    with pytest.raises(PiConfigError, match=r"at least -3\.0 A"):
        PiConfig(output_min_a=-3.5, limits=pushing)


def test_the_defaults_are_within_the_rig_limits() -> None:
    from tendon_grasp_ros.nodes.tension_controller import PARAMS

    defaults = {p.name: p.default for p in PARAMS}
    PiConfig.from_flat(defaults, limits=RIG_LIMITS)  # the node's defaults
    PiConfig(limits=RIG_LIMITS)  # the controller's defaults
    yaml_params = load_yaml_mapping(config_dir() / "tension_controller.yaml")
    PiConfig.from_flat(yaml_params["tension_controller"]["ros__parameters"], limits=RIG_LIMITS)


def test_a_controller_keeps_the_limits_it_was_built_with() -> None:
    ctrl = PiController(2, PiConfig(limits=RIG_LIMITS))
    looser = RigLimits(PHYSICAL_MAX_TENSION_N, PHYSICAL_MAX_CURRENT_A, True)
    with pytest.raises(PiConfigError, match="cannot change at run time"):
        ctrl.configure(PiConfig(tension_ceiling_n=90.0, output_max_a=9.0, limits=looser))
    with pytest.raises(PiConfigError, match="cannot change at run time"):
        ctrl.update(limits=looser)
    with pytest.raises(PiConfigError, match="above the rig's absolute limit"):
        ctrl.update(tension_ceiling_n=1e6)
    assert ctrl.config.limits is RIG_LIMITS and ctrl.config.tension_ceiling_n == 28.0  # default
    # a set-point of any size is clipped to the ceiling, a non-finite one refused
    assert ctrl.clip_setpoints([1e6, 1e300]).tolist() == [28.0, 28.0]
    with pytest.raises(ValueError, match="finite"):
        ctrl.step([NAN, 5.0], [0.0, 0.0], 0.01)


# -- the loop, the driver and the simulated rig ---------------------------------------------
@pytest.fixture
def bench():
    b = LoopBench(noise=True, calibrated=False)  # the shipped rig: cells off by a few per cent
    try:
        yield b
    finally:
        b.close()


def test_the_loop_refuses_non_finite_values(bench: LoopBench) -> None:
    loop, now = bench.loop, bench.rig.clock.now_s()
    for bad in (NAN, INF, -INF):
        with pytest.raises(ValueError, match="finite"):
            loop.set_setpoints({bench.names[0]: 4.0, bench.names[1]: bad}, now, bench.session)
    assert loop.setpoint_messages == 0  # nothing applied
    for bad in (NAN, INF, -1.0):
        with pytest.raises(ValueError, match="setpoint_timeout_s"):
            loop.configure(loop.controller.config, setpoint_timeout_s=bad)
    assert loop.setpoint_timeout_s == 0.5
    with pytest.raises(ValueError, match="stale_telemetry_s"):
        type(loop)(
            bench.array, loop.controller, stale_telemetry_s=INF, setpoint_timeout_s=0.5,
            logger=logging.getLogger("test"),
        )  # fmt: skip
    with pytest.raises(ValueError, match="setpoint_timeout_s"):
        type(loop)(
            bench.array, loop.controller, stale_telemetry_s=0.05, setpoint_timeout_s=NAN,
            logger=logging.getLogger("test"),
        )  # fmt: skip


def test_the_driver_refuses_currents_beyond_the_limits(bench: LoopBench) -> None:
    bench.start()
    n = len(bench.names)
    for bad, said in [(3.01, "beyond the limit 3.0 A"), (1e6, "beyond"), (-0.1, "cannot push")]:
        values = np.zeros(n)
        values[1] = bad
        with pytest.raises(ValueError, match=said):
            bench.array.set_currents(values)
    assert not np.any(bench.rig.firmware.setpoint_a < 0)
    assert np.all(bench.rig.firmware.setpoint_a <= 3.0)


def test_a_setpoint_of_a_million_newtons_stays_below_the_ceiling(bench: LoopBench) -> None:
    """The rig's operating settings (ceiling 28 N, 2.9 A, 0.06 A per step); 1e6 N on every
    tendon for 1.5 s holds the load cells at the ceiling, and the ceiling cannot be raised."""
    ceiling = 28.0
    loop = bench.loop
    loop.configure(
        replace(
            loop.controller.config,
            tension_ceiling_n=ceiling,
            output_max_a=2.9,
            max_output_step_a=0.06,
        )
    )
    bench.start()
    measured, true = [], []
    for k in range(15):
        if k == 5:  # at run time, as ros2 param set would
            with pytest.raises(PiConfigError, match=r"above the rig's absolute limit 30\.0 N"):
                loop.configure(replace(loop.controller.config, tension_ceiling_n=1e6))
        loop.set_setpoints({n: 1e6 for n in bench.names}, bench.rig.clock.now_s(), bench.session)
        for s in bench.run(0.1):
            measured.append(s.tension_n)
            true.append(bench.rig.tensions_n())
            assert s.enabled and s.fault is None
            assert np.all(s.setpoint_n == ceiling) and np.all(s.current_a <= 2.9)
    measured, true = np.array(measured), np.array(true)
    noise = 6 * load_sim_config().load_cell.noise_std_n
    assert measured.max() <= ceiling * 1.02 + noise
    # the ceiling holds the readings: a cell that reads low lets its tendon be that much
    # higher, and the margin to the rig's limit (28 N of 30 N) covers the cells' errors
    gain = bench.rig.load_cells.gain
    assert gain.min() < 0.99  # the shipped rig's cells are off: this is that case
    assert np.all(true.max(axis=0) <= ceiling * 1.02 / gain + noise)
    assert true.max() < RIG_LIMITS.tension_ceiling_n
    assert np.allclose(measured[-20:].mean(axis=0), ceiling, rtol=0.02)  # it got there


# -- logs that cannot flood -----------------------------------------------------------------
def test_a_repeating_message_is_logged_once_per_period(caplog) -> None:
    t = [0.0]
    log = ThrottledLogger(logging.getLogger("test_throttle"), period_s=1.0, clock=lambda: t[0])
    with caplog.at_level(logging.WARNING, logger="test_throttle"):
        shown = [log.warning("k", "set-point ignored: %s", i) for i in range(100)]
        log.warning("other", "another message")
        t[0] = 1.5
        log.warning("k", "set-point ignored: %s", "again")
    assert shown.count(True) == 1
    messages = [r.getMessage() for r in caplog.records]
    assert messages == [
        "set-point ignored: 0",
        "another message",
        "set-point ignored: again (and 99 more since the last report)",
    ]
