"""Limits with provenance: no configuration source raises a protective limit past the rig's
absolute limits.

Every way to set the controller (a params file, ``-p``, ``TENDON_GRASP_CONFIG_DIR``, another
rig.yaml, ``ros2 param set`` at run time) ends in one check: ``PiConfig.from_flat`` against
the ``RigLimits`` of the rig.yaml chosen (the node's configure and its parameter callback
both call it), and the rig.yaml's own limits against the physical maxima of the hardware.
These properties hold that check over any values, of any type.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from tendon_grasp_ros.common.config_loader import ConfigError
from tendon_grasp_ros.control import PiConfig, PiController
from tendon_grasp_ros.hardware.rig_config import (
    PHYSICAL_MAX_CURRENT_A,
    PHYSICAL_MAX_TENSION_N,
    RigLimits,
)

FAST = settings(max_examples=200, deadline=None, derandomize=True)
number = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-100.0, 100.0),
    st.integers(-(10**6), 10**6),
    st.sampled_from([0.0, -0.0, 1e-300, 1e300, 30.0, 3.0, 2.9, 3.1]),
)
anything = st.one_of(number, st.text(max_size=5), st.booleans(), st.none())


@FAST
@given(ceiling=number, current=number, push=st.one_of(st.booleans(), anything))
def test_the_absolute_limits_are_within_the_hardware(ceiling, current, push) -> None:
    try:
        lim = RigLimits(tension_ceiling_n=ceiling, current_limit_a=current, drivers_can_push=push)
    except ConfigError:
        return
    assert 0 < lim.tension_ceiling_n <= PHYSICAL_MAX_TENSION_N
    assert 0 < lim.current_limit_a <= PHYSICAL_MAX_CURRENT_A
    assert isinstance(lim.drivers_can_push, bool)


@FAST
@given(
    ceiling=st.floats(1.0, PHYSICAL_MAX_TENSION_N),
    current=st.floats(0.1, PHYSICAL_MAX_CURRENT_A),
    push=st.booleans(),
    values=st.fixed_dictionaries(
        {},
        optional={
            "tension_ceiling_n": st.one_of(number, st.lists(number, min_size=0, max_size=3)),
            "output_max_a": number,
            "output_min_a": number,
            "pretension_n": number,
            "max_output_step_a": number,
            "kp_a_per_n": number,
            "ki_a_per_n_s": number,
            "max_dt_s": number,
        },
    ),
)
def test_no_setting_raises_a_limit_past_the_rig(ceiling, current, push, values) -> None:
    limits = RigLimits(tension_ceiling_n=ceiling, current_limit_a=current, drivers_can_push=push)
    flat = PiConfig().flat() | values
    try:
        config = PiConfig.from_flat(flat, limits=limits)
    except (ValueError, TypeError):
        return  # refused, with its reason (PiConfigError is a ValueError)
    ctrl = PiController(3, config)
    ceilings = ctrl.clip_setpoints(np.full(3, 1e12))
    assert np.all(ceilings <= limits.tension_ceiling_n)
    assert 0 < config.output_max_a <= limits.current_limit_a
    low = -limits.current_limit_a if limits.drivers_can_push else 0.0
    assert low <= config.output_min_a <= config.output_max_a
    assert 0 <= config.pretension_n < ceilings.min()
    for name in ("max_output_step_a", "kp_a_per_n", "ki_a_per_n_s", "max_dt_s"):
        assert math.isfinite(getattr(config, name)) and getattr(config, name) >= 0, name
    # and what it commands stays there, for any set-point and any measurement
    out = ctrl.step(np.full(3, 1e9), np.zeros(3), 0.01)
    assert np.all(out.output_a <= limits.current_limit_a)
    assert np.all(out.setpoint_n <= limits.tension_ceiling_n)


def test_another_config_dir_names_its_rig_yaml_and_cannot_pass_the_hardware(
    tmp_path, monkeypatch
) -> None:
    """``TENDON_GRASP_CONFIG_DIR`` chooses another rig.yaml: its absolute limits rule, the
    limits say which file they came from, and no file raises them past the hardware."""
    import shutil

    import pytest

    from tendon_grasp_ros.common.paths import config_dir
    from tendon_grasp_ros.hardware import load_rig_config

    shipped = config_dir()
    lab = tmp_path / "lab_config"
    shutil.copytree(shipped, lab)
    rig = lab / "rig.yaml"
    text = rig.read_text()
    monkeypatch.setenv("TENDON_GRASP_CONFIG_DIR", str(lab))
    rig.write_text(text.replace("current_limit_a: 3.0 ", "current_limit_a: 2.0 "))
    cfg = load_rig_config()
    assert cfg.limits.current_limit_a == 2.0 and str(rig) in str(cfg.limits.source)
    with pytest.raises(ValueError, match="output_max_a"):
        PiConfig.from_flat(PiConfig().flat() | {"output_max_a": 2.5}, limits=cfg.limits)
    rig.write_text(text.replace("current_limit_a: 3.0 ", "current_limit_a: 20.0 "))
    with pytest.raises(ConfigError, match=r"limits\.current_limit_a") as info:
        load_rig_config()
    assert str(rig) in str(info.value)
