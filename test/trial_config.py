"""Settings shared by the whole-trial tests: plan size, phase timing, simulator configs."""

from pathlib import Path

import yaml

from tendon_grasp_ros.paths import config_dir

STEPS = 24
PHASES = (0.3, 0.6, 0.3)  # ramp up, hold, ramp down (s)
SETTLE_S = 0.3


def sim_config(tmp_path: Path, name: str, noise: bool = True, **friction) -> str:
    data = yaml.safe_load((config_dir() / "sim.yaml").read_text())
    data["friction"].update(friction)
    if not noise:
        data["load_cell"].update(noise_std_n=0.0, resolution_n=0.0)
        data["jr3"].update(force_noise_std_n=0.0, torque_noise_std_nm=0.0)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)
