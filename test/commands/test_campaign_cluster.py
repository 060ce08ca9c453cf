"""`tendon-grasp campaign --scheduler`: the tests on a Dask cluster, as a local run makes
them; a scheduler that is not there is said in one line."""

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from trial_config import PHASES, uniform_loss_config

from tendon_grasp_ros.bag.reader import read_bag
from tendon_grasp_ros.common.ros_env import ros_environment

TESTS = ("naive_2n__grasp_1", "naive_2n__grasp_2")
#: Vertex pairs of a test: the fewest whose set still holds the origin in both grasps.
STEPS = 12
#: A worker's own ROS_DOMAIN_ID: not a number, so rclpy refuses to start on it.
REFUSED_DOMAIN = "none-of-the-workers"
#: What differs between two runs of one campaign: where it is, and how long it took.
WHERE_AND_WHEN = {"run", "bag", "plots", "wall_s", "real_time_factor_achieved"}


def _campaign(out: Path, sim: str, *extra: str) -> subprocess.CompletedProcess:
    cmd = [
        sys.executable, "-m", "tendon_grasp_ros.cli", "campaign", "--out", str(out),
        "--designs", "naive_2n", "--steps", str(STEPS), "--phases", *map(str, PHASES),
        "--sim-config", sim, "--json", "--no-progress", *extra,
    ]  # fmt: skip
    return subprocess.run(cmd, env=ros_environment(), capture_output=True, text=True, timeout=200)


def _without(value, keys: set[str]):
    if isinstance(value, dict):
        return {k: _without(v, keys) for k, v in value.items() if k not in keys}
    if isinstance(value, list):
        return [_without(v, keys) for v in value]
    return value


def _summary(out: Path, *also_not: str) -> dict:
    """The campaign's summary and rows, without where it is and how long it took."""
    data = json.loads((out / "campaign_summary.json").read_text())
    return _without(data, WHERE_AND_WHEN | set(also_not))


@pytest.mark.rig  # the lockstep trials' nodes join DDS, on the workers
def test_a_campaign_on_a_dask_cluster_records_what_a_local_run_records(tmp_path):
    """Two tests on a local cluster of two worker processes, whose own environment has a
    ROS domain rclpy refuses: the campaign's domain reaches them, and they write the bags
    and the summary a local run of the same request writes (the same topics and message
    counts, the same analysis to the last digit). A rerun resumes (the recorded test is not
    run again) and runs a faulted test again on the cluster, its bag set aside."""
    from distributed import Client, LocalCluster

    sim = uniform_loss_config(tmp_path)
    local = _campaign(tmp_path / "local", sim, "--jobs", "2")
    assert local.returncode == 0, local.stderr[-2000:]
    out = tmp_path / "cluster"
    with LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        death_timeout=30,  # bounded: workers give up on a lost scheduler
        env={"ROS_DOMAIN_ID": REFUSED_DOMAIN},
    ) as cluster:
        with Client(cluster) as client:

            def domains() -> set[str]:
                def domain():  # a local function: sent by value, run on each worker
                    return os.environ.get("ROS_DOMAIN_ID")

                return set(client.run(domain).values())

            assert domains() == {REFUSED_DOMAIN}
            first = _campaign(out, sim, "--scheduler", cluster.scheduler_address)
            assert first.returncode == 0, first.stderr[-2000:]
            # rclpy refuses the workers' own domain: the trials ran on the campaign's,
            # given with each test, and left the workers' environment as it was
            assert domains() == {REFUSED_DOMAIN}
            assert _summary(out) == _summary(tmp_path / "local")
            for name in TESTS:
                mine, theirs = read_bag(out / name), read_bag(tmp_path / "local" / name)
                assert not mine.truncated and mine.counts == theirs.counts
                assert set(mine.topics) == set(theirs.topics)
            # the second test faulted (its result invalid): a rerun keeps the first and
            # runs the second again on the cluster
            faulted = out / TESTS[1] / "result.json"
            faulted.write_text(json.dumps(dict(json.loads(faulted.read_text()), valid=False,
                                               reasons=["faulted"])))  # fmt: skip
            again = _campaign(out, sim, "--scheduler", cluster.scheduler_address)
    assert again.returncode == 0, again.stderr[-2000:]
    assert f"{TESTS[0]}: already recorded" in again.stderr
    assert f"{TESTS[1]}: the recorded run is invalid (kept as {TESTS[1]}.invalid-1)" in (
        again.stderr
    )
    assert f"{TESTS[1]}: {STEPS} steps in" in again.stderr
    # (the simulated time is of the tests run this time: one)
    assert _summary(out, "simulated_plan_s") == _summary(tmp_path / "local", "simulated_plan_s")
    assert read_bag(out / TESTS[1]).counts == read_bag(tmp_path / "local" / TESTS[1]).counts


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize(
    "address, said",
    [
        ("no-port", "is not a scheduler's address"),
        ("udp://127.0.0.1:8786", "is not a scheduler's address"),
        ("tcp://127.0.0.1:CLOSED", "no Dask scheduler answers at"),
    ],
)
def test_a_scheduler_that_is_not_there_is_said_in_one_line(tmp_path, address, said):
    # (the closed port is taken when the test runs: the test's id is the same in every
    # process that collects it)
    address = address.replace("CLOSED", str(_closed_port()))
    out = tmp_path / "campaign"
    cmd = [
        sys.executable, "-m", "tendon_grasp_ros.cli", "campaign", "--out", str(out),
        "--scheduler", address, "--scheduler-timeout", "1",
    ]  # fmt: skip
    run = subprocess.run(cmd, env=ros_environment(), capture_output=True, text=True, timeout=60)
    assert run.returncode == 2, run.stderr
    assert run.stderr.startswith("tendon-grasp campaign: error: ") and said in run.stderr
    assert run.stderr.count("\n") == 1, run.stderr  # one line, no traceback
    assert not out.exists()  # nothing of the campaign was touched
