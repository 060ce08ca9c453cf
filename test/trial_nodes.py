"""The nodes of a trial started one by one as processes, as the DDS tests start them: a
simulated rig beside the trial's, an experiment node of a short plan; and a bag's phase
markers."""

from __future__ import annotations

import time
from pathlib import Path

from trial_config import PHASES, REAL_TIME_FACTOR, SETTLE_S

from tendon_grasp_ros.bag.reader import read_bag
from tendon_grasp_ros.bag.run_info import PHASE_TOPIC, parse_phase_marker
from tendon_grasp_ros.common.ros_env import ros_environment
from tendon_grasp_ros.experiment.request import TrialRequest
from tendon_grasp_ros.trial_processes.trial import NodeProcess

STEPS = 12  # the smallest informative plan of grasp 1 whose predicted quality is > 0


def start_extra_rig(tmp_path: Path, name: str) -> NodeProcess:
    """A simulated rig as every trial route starts one: the JR3 at the trial's 100 Hz (its
    node's 1 kHz default is for live inspection; a full trial's load beside it thins it)."""
    rate = TrialRequest().jr3_rate_hz
    rig = NodeProcess(
        "extra_rig",
        ["tendon_grasp_ros.nodes.sim_rig", "--real-time-factor", str(REAL_TIME_FACTOR),
         "--ros-args",
         "-p", f"sim_rig:rig_id:={name}", "-p", f"jr3_node:publish_rate_hz:={rate}"],
        ros_environment(), tmp_path / f"{name}.log",
    )  # fmt: skip
    deadline = time.monotonic() + 60.0
    while not any(line.startswith("sim_rig ready") for line in list(rig.lines)):
        assert rig.alive() and time.monotonic() < deadline, "\n".join(rig.lines)
        time.sleep(0.05)
    return rig


def start_experiment(tmp_path: Path, rig_id: str, name: str, **params) -> NodeProcess:
    """An experiment node process of this test's short plan, on simulated time, for the rig
    ``rig_id``, with ``params`` (autostart, exit_when_done, ...) over the plan's."""
    from tendon_grasp_ros.trial_processes.trial import _param

    request = TrialRequest(
        max_steps=STEPS, output_dir=str(tmp_path / "runs"), bag_name=name,
        ramp_up_s=PHASES[0], hold_s=PHASES[1], ramp_down_s=PHASES[2], rig_id=rig_id,
        settle_s=SETTLE_S,
    )  # fmt: skip
    args = ["tendon_grasp_ros.nodes.experiment_node", "--ros-args", "-p", "use_sim_time:=true"]
    for k, v in {**request.node_params(), "bag_name": name, **params}.items():
        args += ["-p", f"{k}:={_param(v)}"]
    return NodeProcess("experiment", args, ros_environment(), tmp_path / "experiment.log")


def markers(bag_dir: str) -> list[tuple[int, dict]]:
    bag = read_bag(bag_dir, [PHASE_TOPIC])
    return [(t, parse_phase_marker(m.data)) for t, m in bag.decode(PHASE_TOPIC)]
