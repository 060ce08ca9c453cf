"""Settings shared by the whole-trial tests: plan size, phase timing, simulator configs."""

from dataclasses import replace
from pathlib import Path

import pytest
import yaml

from tendon_grasp_ros.common.paths import config_dir

STEPS = 24
PHASES = (0.3, 0.6, 0.3)  # ramp up, hold, ramp down (s)
SETTLE_S = 0.3
#: The simulated rig's pace in the nodes-engine trials of the tests: half real time. At
#: twice real time a busy two-core machine starves the rig's loops below half their rate
#: (the trial is rightly aborted); at real time, on a slow phase of such a machine, the rig
#: process (physics, drivers, controller and JR3 on one interpreter) managed only 0.8-0.95
#: of it beside the experiment node for seconds at a time (its clock 0.1-0.5 s behind, then
#: time given up: the trial rightly invalid). Every rule of a trial is on the simulated
#: clock, so half real time leaves the machine twice the time for the same trial.
REAL_TIME_FACTOR = 0.5
#: The lag of the simulated rig's clock (wall s) the nodes-engine trials of the tests
#: tolerate: their subject is what the pipeline measures and records, not whether this
#: machine keeps the pace. A slow phase of a shared two-core machine held a rig at real time
#: 0.1-0.35 s behind for seconds (clean-clone runs of the suite), which the rig's default
#: 0.05 s rightly invalidates; time given up (beyond 0.5 s) still invalidates them here. The
#: lag rule itself is tested at its default (test_sequencer) and over DDS by the held-up rig
#: of test_trial_integrity.
CLOCK_LAG_LIMIT_S = 0.45


def sim_config(
    tmp_path: Path, name: str, noise: bool = True, mounting_errors: bool = False, **friction
) -> str:
    """The shipped sim.yaml with ``friction`` keys replaced; without ``mounting_errors`` the
    fingers and the JR3 sit exactly as designed and the load cells are calibrated, so that
    the friction model alone sets what is lost."""
    data = yaml.safe_load((config_dir() / "sim.yaml").read_text())
    data["friction"].update(friction)
    if not mounting_errors:
        data["mounting"] = {}
        data["load_cell"].update(gain_error_std=0.0, offset_error_std_n=0.0)
    if not noise:
        data["load_cell"].update(noise_std_n=0.0, resolution_n=0.0)
        data["jr3"].update(force_noise_std_n=0.0, torque_noise_std_nm=0.0)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


UNIFORM_EFFICIENCY = 0.7


def rig_yaml_of_own_channel(tmp_path: Path, prefix: str) -> Path:
    """The shipped rig.yaml, its simulated bus on a virtual channel of this test only
    (``<prefix>_<uuid>``), written under ``tmp_path``: nodes given it as their
    ``rig_config`` find this test's simulated rig and no other."""
    import uuid

    data = yaml.safe_load((config_dir() / "rig.yaml").read_text())
    data["sim"]["bus_channel"] = f"{prefix}_{uuid.uuid4().hex}"
    data["dbc_file"] = str(config_dir() / data["dbc_file"])
    path = tmp_path / "rig.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def calibrated_cells(sim):
    """``sim`` with load cells that read the true tension (no gain or offset error): for
    tests of the controller or the driver, which the cells' calibration cannot concern."""
    cells = replace(sim.load_cell, gain_error_std=0.0, offset_error_std_n=0.0)
    return replace(sim, load_cell=cells)


def uniform_loss_config(tmp_path: Path) -> str:
    """The simulator with a uniform transmission efficiency and no sensor noise: without
    noise the worst-case quality of 24 steps does not wander by a few per cent from run to
    run (the volume, an average, would not either way)."""
    return sim_config(
        tmp_path, "uniform", noise=False, model="uniform",
        transmission_efficiency=UNIFORM_EFFICIENCY,
    )  # fmt: skip


def assert_uniform_loss_measured(result: dict) -> None:
    """Quality and volume^(1/d) both scale by the configured efficiency (0.70 +- 0.03)."""
    assert result["quality_ratio"] == pytest.approx(UNIFORM_EFFICIENCY, abs=0.03)
    volume_ratio = result["measured_volume_root"] / result["predicted_volume_root"]
    assert volume_ratio == pytest.approx(UNIFORM_EFFICIENCY, abs=0.03)
