"""Publish the predicted grasp wrench sets of a design, latched, for the rig and RViz/Foxglove.

Per grasp ``<g>`` of the study (all, or the one named by ``grasp``), transient-local:

- ``/theory/<g>/grasp_wrench_vertices`` Float64MultiArray, vertex x wrench
  (fx, fy, fz, tx/L, ty/L, tz/L; N)
- ``/theory/<g>/finger_<k>/force_vertices`` Float64MultiArray, vertex x force (N)
- ``/theory/<g>/finger_<k>/vertex_tensions`` Float64MultiArray, vertex x tendon (N); the
  tendon dimension's label lists the tendon names
- ``/theory/<g>/quality`` Float64MultiArray [quality (N), volume (N^d), dimension]
- ``/theory/<g>/summary`` String, JSON of the same and the design, L, tendon names
- ``/theory/<g>/force_set_marker`` MarkerArray, the 3-D force portion (TRIANGLE_LIST)

``~/recompute`` (std_srvs/Trigger) reloads the study and republishes after a parameter change.
"""

from __future__ import annotations

import json

from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from tendon_grasp_ros.analysis.measured import force_portion_triangles
from tendon_grasp_ros.design.rig_losses import load_losses
from tendon_grasp_ros.design.study import evaluate_design, load_study
from tendon_grasp_ros.hardware.sim.fingers import finger_tendon_names
from tendon_grasp_ros.nodes import ros_common as rc
from tendon_grasp_ros.nodes.msg_convert import array_to_multiarray, triangle_marker
from tendon_grasp_ros.nodes.params import THEORY_NODE_PARAMS as PARAMS

WRENCH_LABEL = "wrench[fx,fy,fz,tx/L,ty/L,tz/L]"
VERTEX_LABELS = ["vertex", WRENCH_LABEL]


class TheoryNode(Node):
    """Evaluates a design's grasps with the theory and latches the results."""

    def __init__(self, **kwargs) -> None:
        super().__init__("theory_node", **kwargs)
        rc.declare(self, PARAMS)
        self._pubs: dict[str, object] = {}
        self.create_service(Trigger, "~/recompute", self._on_recompute)
        ok, message = self.publish_predictions()
        (self.get_logger().info if ok else self.get_logger().error)(message)

    def _pub(self, msg_type, topic: str):
        if topic not in self._pubs:
            self._pubs[topic] = self.create_publisher(msg_type, topic, rc.LATCHED_QOS)
        return self._pubs[topic]

    def publish_predictions(self) -> tuple[bool, str]:
        """Evaluate and publish; (success, what was done or what is wrong)."""
        names = ("study", "design", "grasp", "frame_id", "losses_file")
        p = {n: self.get_parameter(n).value for n in names}
        try:
            study = load_study(p["study"] or None, p["design"] or None)
            losses = load_losses(p["losses_file"]) if p["losses_file"] else None
            evaluations = evaluate_design(study, losses=losses)
            grasps = [p["grasp"]] if p["grasp"] else list(evaluations)
            missing = [g for g in grasps if g not in evaluations]
            if missing:
                raise ValueError(f"grasp {missing[0]} is not in the study: {list(evaluations)}")
        except (ValueError, OSError) as err:
            return False, f"cannot evaluate: {err}"
        scale = float(self.get_parameter("marker_scale_m_per_n").value)
        for g in grasps:
            self._publish_grasp(g, evaluations[g], study.selected, p["frame_id"], scale)
        summary = ", ".join(f"{g}: quality {evaluations[g].quality:.4g} N" for g in grasps)
        rig = f" with the measured losses of {p['losses_file']}" if losses else ""
        return True, f"design {study.design}{rig}: {summary}"

    def _publish_grasp(self, g, ev, design, frame_id, scale_m_per_n) -> None:
        stamp = self.get_clock().now().to_msg()
        for topic, msg in prediction_messages(g, ev, design, frame_id, scale_m_per_n, stamp):
            self._pub(type(msg), topic).publish(msg)

    def _on_recompute(self, request, response):
        response.success, response.message = self.publish_predictions()
        return response


def prediction_messages(g, ev, design, frame_id: str, scale_m_per_n: float, stamp) -> list:
    """The latched messages of grasp ``g`` (evaluation ``ev`` of ``design``): a list of
    (topic, message); ``stamp`` (builtin_interfaces/Time) goes on the marker."""
    base = f"/theory/{g}"
    out = [(f"{base}/grasp_wrench_vertices", array_to_multiarray(ev.vertices, VERTEX_LABELS))]
    names = []
    for k, ofs in enumerate(ev.object_force_sets):
        tendons = finger_tendon_names(k, design.tendon_count)
        names.append(list(tendons))
        out.append(
            (
                f"{base}/finger_{k + 1}/force_vertices",
                array_to_multiarray(ofs.vertices_n, ["vertex", "force[fx,fy,fz]"]),
            )
        )
        out.append(
            (
                f"{base}/finger_{k + 1}/vertex_tensions",
                array_to_multiarray(ofs.tensions_n, ["vertex", f"tendon[{','.join(tendons)}]"]),
            )
        )
    numbers = [ev.quality, ev.volume, float(ev.dimension)]
    out.append(
        (f"{base}/quality", array_to_multiarray(numbers, ["quality_n,volume_n^d,dimension"]))
    )
    info = {
        "grasp": g,
        "design": design.name,
        "quality_n": ev.quality,
        "volume": ev.volume,
        "dimension": ev.dimension,
        "torque_scale_m": ev.torque_scale_m,
        "vertex_counts": [len(s.vertices_n) for s in ev.object_force_sets],
        "grasp_vertex_count": len(ev.vertices),
        "tendon_names": names,
    }
    out.append((f"{base}/summary", String(data=json.dumps(info))))
    tri = force_portion_triangles([s.vertices_n for s in ev.object_force_sets])
    marker = triangle_marker(tri * scale_m_per_n, frame_id, f"theory/{g}")
    marker.header.stamp = stamp
    out.append((f"{base}/force_set_marker", MarkerArray(markers=[marker])))
    return out


def main(args: list[str] | None = None) -> None:
    rc.spin_node(TheoryNode, args)


if __name__ == "__main__":
    main()
