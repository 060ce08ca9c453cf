"""The theory node latches the predictions of evaluate_design and recomputes on request."""

import json
import threading

import numpy as np
import pytest

from tendon_grasp_ros.design.study import evaluate_design, load_study

rclpy = pytest.importorskip("rclpy")
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from std_msgs.msg import Float64MultiArray, String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402
from waits import require  # noqa: E402

from tendon_grasp_ros.nodes.msg_convert import multiarray_to_array  # noqa: E402
from tendon_grasp_ros.nodes.ros_common import LATCHED_QOS  # noqa: E402
from tendon_grasp_ros.nodes.theory_node import TheoryNode  # noqa: E402

pytestmark = pytest.mark.rig  # starts ROS processes or joins DDS

TIMEOUT_S = 20.0


@pytest.fixture
def graph():
    """A theory node (publishing grasp_1 only) and a probe node, spun by one executor thread."""
    rclpy.init()
    theory = TheoryNode(parameter_overrides=[Parameter("grasp", value="grasp_1")])
    probe = rclpy.create_node("theory_probe")
    executor = SingleThreadedExecutor()
    executor.add_node(theory)
    executor.add_node(probe)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    yield theory, probe
    executor.shutdown()
    thread.join(timeout=5.0)
    theory.destroy_node()
    probe.destroy_node()
    rclpy.try_shutdown()


def latest(probe, msg_type, topics):
    """Subscribe (transient local) to ``topics``; return a dict filled as messages arrive."""
    got = {}
    for topic in topics:
        probe.create_subscription(
            msg_type, topic, lambda m, t=topic: got.__setitem__(t, m), LATCHED_QOS
        )
    return got


def test_latched_predictions_equal_evaluate_design(graph):
    _, probe = graph
    ev = evaluate_design(load_study())["grasp_1"]
    base = "/theory/grasp_1"
    arrays = [
        f"{base}/grasp_wrench_vertices",
        f"{base}/quality",
        *(f"{base}/finger_{k}/{n}" for k in (1, 2) for n in ("force_vertices", "vertex_tensions")),
    ]
    got = latest(probe, Float64MultiArray, arrays)
    text = latest(probe, String, [f"{base}/summary"])
    markers = latest(probe, MarkerArray, [f"{base}/force_set_marker"])
    require(lambda: len(got) == len(arrays) and text and markers, "the latched predictions")
    V = got[f"{base}/grasp_wrench_vertices"]
    assert V.layout.dim[0].label == "vertex"
    assert V.layout.dim[1].label.startswith("wrench[fx,fy,fz,tx/L")
    assert np.allclose(multiarray_to_array(V), ev.vertices)
    q, vol, dim = multiarray_to_array(got[f"{base}/quality"])
    assert (q, vol, dim) == pytest.approx((ev.quality, ev.volume, ev.dimension))
    for k, ofs in enumerate(ev.object_force_sets, start=1):
        F = got[f"{base}/finger_{k}/force_vertices"]
        T = got[f"{base}/finger_{k}/vertex_tensions"]
        assert np.allclose(multiarray_to_array(F), ofs.vertices_n)
        assert np.allclose(multiarray_to_array(T), ofs.tensions_n)
        assert (
            T.layout.dim[1].label == "tendon[" + ",".join(f"f{k}_t{j}" for j in range(1, 7)) + "]"
        )
    summary = json.loads(text[f"{base}/summary"].data)
    assert summary["quality_n"] == pytest.approx(ev.quality) and summary["dimension"] == 5
    (marker,) = markers[f"{base}/force_set_marker"].markers
    assert marker.type == Marker.TRIANGLE_LIST and marker.header.frame_id == "jr3_sensor"
    assert len(marker.points) % 3 == 0 and len(marker.points) >= 12


def test_recompute_after_a_parameter_change(graph):
    theory, probe = graph
    ev2 = evaluate_design(load_study())["grasp_2"]
    client = probe.create_client(Trigger, "/theory_node/recompute")
    assert client.wait_for_service(timeout_sec=TIMEOUT_S)

    def call():
        future = client.call_async(Trigger.Request())
        require(future.done, "the recompute response")
        return future.result()

    theory.set_parameters([Parameter("grasp", value="grasp_2")])
    got = latest(probe, Float64MultiArray, ["/theory/grasp_2/quality"])
    response = call()
    assert response.success and "grasp_2" in response.message
    require(lambda: got, "grasp_2's quality")
    assert multiarray_to_array(got["/theory/grasp_2/quality"])[0] == pytest.approx(ev2.quality)
    theory.set_parameters([Parameter("design", value="no_such_design")])
    response = call()
    assert not response.success and "no_such_design" in response.message


def test_a_losses_file_changes_the_latched_prediction(graph, tmp_path):
    """With a rig's measured losses (a uniform 0.8 here) the node latches the quality that
    rig will measure: 0.8 x the lossless one, the whole set scaled."""
    from tendon_grasp_ros.design.rig_losses import RigLosses

    theory, probe = graph
    losses = tmp_path / "losses.yaml"
    losses.write_text(RigLosses(base_efficiency=0.8).to_yaml())
    lossless = evaluate_design(load_study())["grasp_1"].quality
    client = probe.create_client(Trigger, "/theory_node/recompute")
    assert client.wait_for_service(timeout_sec=TIMEOUT_S)
    theory.set_parameters([Parameter("losses_file", value=str(losses))])
    got = latest(probe, Float64MultiArray, ["/theory/grasp_1/quality"])
    future = client.call_async(Trigger.Request())
    require(future.done, "the recompute response")
    assert future.result().success and "measured losses" in future.result().message
    require(
        lambda: (
            "/theory/grasp_1/quality" in got
            and multiarray_to_array(got["/theory/grasp_1/quality"])[0] < 0.9 * lossless
        ),
        "the prediction with the losses",
    )
    q = multiarray_to_array(got["/theory/grasp_1/quality"])[0]
    assert q == pytest.approx(0.8 * lossless, rel=1e-9)
    theory.set_parameters([Parameter("losses_file", value=str(tmp_path / "none.yaml"))])
    future = client.call_async(Trigger.Request())
    require(future.done, "the recompute response")
    assert not future.result().success and "none.yaml" in future.result().message
