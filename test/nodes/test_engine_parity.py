"""The lockstep engine is a fast simulation of the rig path, not another program: the same
request on both engines gives the same topics, the same phase markers, the same message
rates over the plan, and the same measured quality."""

import pytest
from trial_config import (
    CLOCK_LAG_LIMIT_S,
    PHASES,
    REAL_TIME_FACTOR,
    SETTLE_S,
    UNIFORM_EFFICIENCY,
    uniform_loss_config,
)

from tendon_grasp_ros.bag.reader import read_bag
from tendon_grasp_ros.bag.run_info import PHASE_TOPIC, parse_phase_marker
from tendon_grasp_ros.experiment.request import TrialRequest
from tendon_grasp_ros.trial_processes.trial import run_trial

pytestmark = pytest.mark.rig  # starts ROS processes or joins DDS

pytest.importorskip("rclpy")

STEPS = 12  # 12 vertex pairs span the set (the quality of a subset still scales by the loss)
#: Streams whose rates over the plan must agree, and how closely (fraction). Measured at
#: real time: 95-100 % of lockstep's 100 Hz, the set-points 92 % on a busy machine, where the
#: experiment node's timer skips the ticks its process was held up for. The tension stream
#: carries new telemetry only: on the nodes the 100 Hz telemetry and the 100 Hz loop run on
#: two threads and a tick now and then finds nothing new (87-98 % at real time, one in five
#: faster; 78 % once in a full suite, the two threads near in phase), while in lockstep
#: they are in phase; every other stream is one message a period, and the motor commands
#: and controller states (one per tick, within 5 %) show that no tick went unrecorded.
#: (The nodes engine now runs here at half real time, trial_config.REAL_TIME_FACTOR.)
RATE_TOLERANCE = {
    "/tendons/setpoint": 0.10,
    "/tendons/motor_command": 0.05,
    "/tendons/controller_state": 0.05,
    "/jr3/wrench": 0.05,
    "/tendons/tension": 0.30,
}


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("parity")
    sim = uniform_loss_config(tmp)
    out = {}
    for engine in ("lockstep", "nodes"):
        out[engine] = run_trial(
            TrialRequest(
                max_steps=STEPS,
                real_time_factor=REAL_TIME_FACTOR,
                clock_lag_limit_s=CLOCK_LAG_LIMIT_S,
                output_dir=str(tmp / "runs"),
                bag_name=engine,
                sim_config=sim,
                ramp_up_s=PHASES[0],
                hold_s=PHASES[1],
                ramp_down_s=PHASES[2],
                settle_s=SETTLE_S,
                timeout_s=240.0,
                engine=engine,
            )
        )
    return out


def plan_span(bag) -> tuple[int, int, list[tuple[int, str, int]]]:
    markers = [(t, parse_phase_marker(m.data)) for t, m in bag.decode(PHASE_TOPIC)]
    seq = [(m["step"], m["phase"], m.get("attempt", 1)) for _, m in markers]
    return markers[0][0], markers[-1][0], seq


def test_both_engines_measure_the_same_quality(both):
    lock, nodes = both["lockstep"], both["nodes"]
    for r in (lock, nodes):
        assert r["valid"], r["reasons"]
        assert r["holds_used"] == STEPS
        assert r["quality_ratio"] == pytest.approx(UNIFORM_EFFICIENCY, abs=0.03)
    assert nodes["measured_quality"] == pytest.approx(lock["measured_quality"], rel=0.02)
    assert nodes["measured_volume_root"] == pytest.approx(lock["measured_volume_root"], rel=0.02)


def test_both_engines_record_the_same_topics_markers_and_rates(both):
    bags = {e: read_bag(r["bag"]) for e, r in both.items()}
    assert set(bags["lockstep"].topics) == set(bags["nodes"].topics)
    spans = {e: plan_span(b) for e, b in bags.items()}
    assert spans["lockstep"][2] == spans["nodes"][2]  # every marker, in order
    for topic, tol in RATE_TOLERANCE.items():
        rates = {}
        for e, bag in bags.items():
            t0, t1, _ = spans[e]
            n = sum(1 for t, _ in bag.messages[topic] if t0 <= t <= t1)
            rates[e] = n / ((t1 - t0) * 1e-9)
        print(f"{topic}: lockstep {rates['lockstep']:.1f} Hz, nodes {rates['nodes']:.1f} Hz")
        assert rates["nodes"] == pytest.approx(rates["lockstep"], rel=tol), topic
    for topic in bags["lockstep"].topics:
        if topic.startswith("/theory/"):
            assert bags["lockstep"].count(topic) == bags["nodes"].count(topic) == 1, topic


def measured_set(bag) -> tuple[list[int], list[list[float]], list[float]]:
    """The steps of the measured vertices in the order published, the last measured set
    (rows of 6) and the last running figures of a bag."""
    import json

    steps = [json.loads(m.data)["step"] for _, m in bag.decode("/experiment/measured_vertex")]
    last_set = bag.decode("/experiment/measured_set")[-1][1]
    rows = [list(last_set.data[k : k + 6]) for k in range(0, len(last_set.data), 6)]
    numbers = list(bag.decode("/experiment/measured_quality")[-1][1].data)
    return steps, rows, numbers


def test_both_engines_publish_the_same_measured_set_ending_at_the_analysis_quality(both):
    sets = {e: measured_set(read_bag(r["bag"])) for e, r in both.items()}
    for engine, (steps, rows, numbers) in sets.items():
        r = both[engine]
        assert steps == list(range(STEPS)) and len(rows) == STEPS, engine
        # the last running figures are the analysis's of the bag (the same computation)
        assert numbers[0] == pytest.approx(r["measured_quality"], rel=1e-9), engine
        assert numbers[1] == pytest.approx(r["predicted_quality"], rel=1e-9), engine
        assert numbers[3] == pytest.approx(r["measured_volume"], rel=1e-9), engine
        assert numbers[6] == STEPS
    lock, nodes = sets["lockstep"], sets["nodes"]
    assert nodes[2][1] == lock[2][1]  # the prediction for the pairs measured: one plan
    assert nodes[2][0] == pytest.approx(lock[2][0], rel=0.02)  # as the quality test's
    for a, b in zip(lock[1], nodes[1], strict=True):  # each vertex: the same hold's mean
        assert b[:3] == pytest.approx(a[:3], abs=0.05)


def test_both_engines_record_the_rig_they_ran_on(both, tmp_path):
    """A bag of either engine names its simulated rig (``calibrate --joint`` fits only runs
    of one rig): the record of the sim config the trial asked for, the same for both."""
    from tendon_grasp_ros.analysis.calibration import recorded_rig
    from tendon_grasp_ros.hardware.sim.sim_config import load_sim_config, rig_record

    records = {e: recorded_rig(read_bag(r["bag"])) for e, r in both.items()}
    # (the fixture's sim config, written again here: the record digests its values)
    want = rig_record(load_sim_config(uniform_loss_config(tmp_path)))
    assert records["lockstep"] == records["nodes"] == (want, "")


def test_both_engines_check_the_rig_before_its_motors_are_enabled(both):
    """The pre-flight on both engines: the same seven checks, in order, each passed, and
    the bag's record of them the result's."""
    import json

    from tendon_grasp_ros.bag.run_info import PREFLIGHT_RECORD
    from tendon_grasp_ros.experiment.preflight_checks import CHECKS

    for engine, r in both.items():
        pre = r["preflight"]
        assert pre["passed"] and not pre["override"], (engine, pre)
        assert [c["name"] for c in pre["checks"]] == list(CHECKS), engine
        assert all(c["ok"] for c in pre["checks"]), (engine, pre)
        record = json.loads(read_bag(r["bag"]).metadata[PREFLIGHT_RECORD]["json"])
        assert record == pre, engine
