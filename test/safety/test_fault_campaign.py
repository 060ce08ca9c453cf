"""The fault campaign's targets on the lockstep engine (``bench/bench_faults.py``, every
fault once): every trial aborted and invalid, every bag readable, no tension above
the controller's ceiling, the motors at zero within two control periods of the fault.

The runs and the measurements are the bench's own (loaded from ``bench/``), so the suite
keeps the targets the bench prints.
"""

import argparse
import importlib.util
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.rig  # starts ROS processes or joins DDS

BENCH = Path(__file__).resolve().parents[2] / "bench" / "bench_faults.py"


def _load_bench():
    spec = importlib.util.spec_from_file_location("bench_faults", BENCH)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


bench = _load_bench()
FAULTS = list(bench.FAULTS)  # every fault the simulator has, once each


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp("fault_campaign")
    args = argparse.Namespace(
        engines=["lockstep"], faults=FAULTS, repeats=1, steps=bench.STEPS,
        phases=bench.PHASES, real_time_factor=1.0, quick=False,
    )  # fmt: skip
    runs = bench.campaign(args, out, lambda line: None)
    return {r.fault: r for r in runs}


@pytest.mark.parametrize("fault", FAULTS)
def test_a_fault_aborts_the_trial_and_leaves_a_readable_invalid_bag(campaign, fault):
    r = campaign[fault]
    assert not r.error, r.error
    assert r.injected_s is not None, "the fault was never injected"
    assert r.aborted, r.reasons
    assert r.result_invalid and r.analyze_invalid, (r.result_invalid, r.analyze_invalid)
    assert r.readable, r.bag
    ceiling_n, limit_n = bench.ceilings()
    assert ceiling_n <= limit_n
    assert r.max_tension_n is not None and r.true_max_tension_n is not None
    assert r.highest_n <= ceiling_n, (r.max_tension_n, r.true_max_tension_n)


@pytest.mark.parametrize("fault", FAULTS)
def test_the_motors_are_at_zero_within_two_control_periods(campaign, fault):
    r = campaign[fault]
    assert r.zero_periods is not None, "the motor commands never all went to zero"
    assert r.zero_periods <= bench.ZERO_WITHIN_PERIODS, r.zero_periods
