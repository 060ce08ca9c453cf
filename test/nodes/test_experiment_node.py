"""The experiment node (nodes/experiment_node.py): its settings declared from one table,
the QoS its bag records for each topic, ``~/abort`` after the trial's end, its idling and
latched last progress once the trial has ended, and over DDS, beside a simulated rig
process: an inactive rig brought to active, and the operator's start, pause, resume and
abort.

The nodes run in this process against a simulated rig (``driver: sim``, the ``ctx`` fixture
of conftest.py), each test in a context of its own; the DDS cases start the rig and the
experiment node as processes.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time

import pytest
from node_fixtures import SIM
from rclpy.context import Context
from rclpy.parameter import Parameter
from ros_probe import call, probe_node
from std_srvs.srv import Trigger
from trial_nodes import markers, start_experiment, start_extra_rig
from waits import require

from tendon_grasp_ros.nodes import ros_common as rc
from tendon_grasp_ros.nodes.jr3_node import Jr3Node
from tendon_grasp_ros.nodes.tension_controller import TensionControllerNode

pytestmark = pytest.mark.rig  # starts ROS processes or joins DDS


@pytest.fixture(scope="module")
def ros():
    """An rclpy node of this test, spun in a thread, to call the rig's and the experiment
    node's services as an operator would."""
    with probe_node("test_experiment_node") as node:
        yield node


def test_the_experiment_node_declares_its_settings_from_one_table(ctx: Context, tmp_path) -> None:
    """Every trial setting is a parameter with its description and the range of the rule it
    sets (the rule classes' own ranges), and the node's defaults are TrialSettings'."""
    from tendon_grasp_ros.analysis.hold_validation import HoldRules
    from tendon_grasp_ros.experiment.request import TrialSettings
    from tendon_grasp_ros.nodes.experiment_node import ExperimentNode

    node = ExperimentNode(
        context=ctx, parameter_overrides=[Parameter("output_dir", value=str(tmp_path))]
    )
    try:
        defaults = TrialSettings()
        for f in dataclasses.fields(TrialSettings):
            if f.name == "extra":
                continue
            assert node.get_parameter(f.name).value == (
                str(tmp_path) if f.name == "output_dir" else getattr(defaults, f.name)
            )
            d = node.describe_parameters([f.name])[0]
            assert d.description == TrialSettings.DESCRIPTIONS[f.name]
            assert not d.description.startswith("trial setting")
        r = node.describe_parameters(["min_sample_fraction"])[0].floating_point_range[0]
        assert (r.from_value, r.to_value) == HoldRules.RANGES["min_sample_fraction"]
        r = node.describe_parameters(["max_steps"])[0].integer_range[0]
        assert (r.from_value, r.to_value) == TrialSettings.RANGES["max_steps"]
    finally:
        node.destroy_node()


def test_the_bag_records_the_qos_each_publisher_offers(ctx: Context, tmp_path) -> None:
    """Every topic the experiment node records carries, as its ``offered_qos_profiles``, the
    QoS its publisher was made with (the rig's streams depth 50, the experiment's events
    depth 100, latched states and predictions), not a preset of depth 10."""
    from tendon_grasp_ros.nodes.experiment_node import ExperimentNode
    from tendon_grasp_ros.nodes.sim_rig import SimRigNode
    from tendon_grasp_ros.nodes.theory_node import TheoryNode

    nodes = [
        TensionControllerNode(context=ctx, parameter_overrides=SIM),
        Jr3Node(context=ctx, parameter_overrides=SIM),
        TheoryNode(context=ctx, parameter_overrides=[Parameter("grasp", value="grasp_1")]),
        SimRigNode(context=ctx),
    ]
    nodes[-1].watch_clock(lambda: None)  # the simulated rig's /sim_rig/state
    try:
        nodes.append(
            ExperimentNode(
                context=ctx, parameter_overrides=[Parameter("output_dir", value=str(tmp_path))]
            )
        )
        offered = {}
        for node in nodes:
            for pub in node.publishers:
                offered.setdefault(pub.topic_name, set()).add(rc.offered_qos(pub.qos_profile))
        recorded = {t.name: t.qos for t in nodes[-1].session.recorder.info.topics}
        assert set(recorded) <= set(offered), set(recorded) - set(offered)
        for topic, qos in recorded.items():
            assert set(qos) == offered[topic], topic
        depths = {t: q[0].depth for t, q in recorded.items()}
        assert depths["/tendons/tension"] == 50 and depths["/tendons/setpoint"] == 100
        assert depths["/theory/grasp_1/quality"] == 1 and depths["/sim_rig/state"] == 1
    finally:
        for node in nodes:
            node.destroy_node()


def test_abort_after_the_trial_has_ended_says_so(ctx: Context, tmp_path) -> None:
    from tendon_grasp_ros.nodes.experiment_node import ExperimentNode

    node = ExperimentNode(
        context=ctx, parameter_overrides=[Parameter("output_dir", value=str(tmp_path))]
    )
    try:
        first = node._on_abort(Trigger.Request(), Trigger.Response())
        assert first.success
        assert first.message == "aborted before the trial started: nothing was enabled"
        again = node._on_abort(Trigger.Request(), Trigger.Response())
        assert not again.success
        assert again.message == "the trial has already ended (aborted)"
    finally:
        node.destroy_node()


def test_after_its_trial_the_experiment_node_idles_and_latches_its_last_progress(
    ctx: Context, tmp_path
) -> None:
    """Once the trial has ended the node drops every subscription, /clock included (it
    followed the rig's time at hundreds of messages a second), and a subscriber that comes
    later (``ros2 topic echo`` with transient-local durability) gets the last progress: the
    end of the trial."""
    import json

    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import String

    from tendon_grasp_ros.nodes.experiment_node import ExperimentNode

    node = ExperimentNode(
        context=ctx,
        parameter_overrides=[
            Parameter("output_dir", value=str(tmp_path)),
            Parameter("use_sim_time", value=True),
        ],
    )
    late = Node("late_echo", context=ctx)
    try:
        assert "/clock" in {s.topic_name for s in node.subscriptions}
        node._on_abort(Trigger.Request(), Trigger.Response())
        node._tick()  # the tick that ends the trial
        assert node.finished is not None and node.finished["state"] == "aborted"
        assert list(node.subscriptions) == []
        got: list[dict] = []
        late.create_subscription(
            String,
            "/experiment/progress",
            lambda m: got.append(json.loads(m.data)),
            rc.LATCHED_QOS,
        )
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(late)
        deadline = time.monotonic() + 10.0
        while not got and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        executor.shutdown(timeout_sec=1.0)
        assert got and got[-1]["state"] == "aborted", got
    finally:
        late.destroy_node()
        node.destroy_node()


def test_the_node_records_what_it_publishes_as_it_publishes_it(ctx: Context, tmp_path) -> None:
    """Its set-points, markers and progress go into the bag as it publishes them, with no
    subscription of its own: one set-point per tick, and the last tick's messages (after
    which the bag closes) too."""
    from tendon_grasp_ros.bag.reader import read_bag
    from tendon_grasp_ros.nodes.experiment_node import OWN_TOPICS, ExperimentNode

    node = ExperimentNode(
        context=ctx, parameter_overrides=[Parameter("output_dir", value=str(tmp_path))]
    )
    try:
        assert not {s.topic_name for s in node.subscriptions} & set(OWN_TOPICS)
        for _ in range(12):
            node._tick()
        node._on_abort(Trigger.Request(), Trigger.Response())
        node._tick()  # the last tick: its set-point, marker and progress, then the bag closes
        assert node.finished is not None and node.finished["state"] == "aborted"
        bag = read_bag(node.session.bag_dir)
        assert not bag.damaged
        assert node.ticks == 13 and bag.count("/tendons/setpoint") == 13
        progress = [json.loads(m.data) for _, m in bag.decode("/experiment/progress")]
        assert len(progress) == 2  # every tenth tick's and the last one's
        assert progress[-1]["state"] == "aborted", progress
        phases = [m.data for _, m in bag.decode("/experiment/phase")]
        assert phases and '"aborted"' in phases[-1], phases
    finally:
        node.destroy_node()


def test_the_operator_starts_pauses_resumes_and_aborts_a_trial_over_dds(ros, tmp_path):
    """The experiment node's services as an operator calls them (``ros2 service call``),
    on a rig whose managed nodes were deactivated by hand (``ros2 lifecycle set ...
    deactivate``): ``~/start`` brings both to active and the trial runs (a hold measured),
    ``~/pause`` true and false, ``~/abort``; the trial ends invalid with the operator's
    reason, and ``~/abort`` after the end says so."""
    from lifecycle_msgs.msg import State, Transition
    from lifecycle_msgs.srv import ChangeState, GetState
    from std_srvs.srv import SetBool, Trigger

    rig_id = f"operator-{os.getpid()}"
    rig = start_extra_rig(tmp_path, rig_id)
    exp = None
    try:
        for node in ("tension_controller", "jr3_node"):
            req = ChangeState.Request()
            req.transition.id = Transition.TRANSITION_DEACTIVATE
            assert call(ros, ChangeState, f"/{node}/change_state", req).success
            got = call(ros, GetState, f"/{node}/get_state", GetState.Request())
            assert got.current_state.id == State.PRIMARY_STATE_INACTIVE
        exp = start_experiment(
            tmp_path, rig_id, "operator", autostart=False, exit_when_done=False,
            progress_stdout=True,
        )  # fmt: skip

        def progress() -> dict:
            lines = [x for x in list(exp.lines) if x.startswith("PROGRESS ")]
            return json.loads(lines[-1][9:]) if lines else {}

        def state() -> str | None:
            return progress().get("state")

        def until(what: str, timeout_s: float = 60.0) -> None:
            require(lambda: state() == what or not exp.alive(), f"progress {what}", timeout_s)
            assert state() == what, "\n".join(list(exp.lines)[-20:])

        srv = "/experiment_node"
        res = call(ros, Trigger, f"{srv}/start", Trigger.Request(), timeout_s=30.0)
        assert res.success, res.message
        until("running")
        text = "\n".join(exp.lines)
        assert "/tension_controller is inactive: bringing it to active" in text, text
        assert "/jr3_node is inactive: bringing it to active" in text, text
        for node in ("tension_controller", "jr3_node"):
            got = call(ros, GetState, f"/{node}/get_state", GetState.Request())
            assert got.current_state.id == State.PRIMARY_STATE_ACTIVE
        require(lambda: progress().get("step", -1) >= 1 or not exp.alive(), "step 2", 60.0)
        res = call(ros, SetBool, f"{srv}/pause", SetBool.Request(data=True))
        assert res.success and res.message == "paused", res.message
        until("paused", 10.0)
        res = call(ros, SetBool, f"{srv}/pause", SetBool.Request(data=False))
        assert res.success and res.message == "resumed", res.message
        until("running", 10.0)
        res = call(ros, Trigger, f"{srv}/abort", Trigger.Request())
        assert res.success and "motors at zero" in res.message, res.message
        require(lambda: any(x.startswith("RESULT ") for x in exp.lines), "the result", 30.0)
        result = json.loads(next(x for x in exp.lines if x.startswith("RESULT "))[7:])
        assert not result["valid"], result
        assert "aborted by the operator (~/abort)" in result["reasons"], result["reasons"]
        assert result["holds_used"] >= 1  # the activated rig held a vertex pair
        res = call(ros, Trigger, f"{srv}/abort", Trigger.Request())
        assert not res.success and "already ended" in res.message, res.message
        phases = [m["phase"] for _, m in markers(result["bag"])]
        assert phases.count("paused") == 1 and phases[-1] == "aborted", phases
    finally:
        if exp is not None:
            exp.stop()
        rig.stop()
