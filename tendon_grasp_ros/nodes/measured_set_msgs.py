"""The measured set's messages: what the experiment node publishes (and both engines record)
as each hold is accepted (see :mod:`tendon_grasp_ros.experiment.live_set`).

- ``/experiment/measured_vertex`` String, JSON: the hold's step, attempt, vertex pair, mean
  wrench (N, N·m, the JR3 frame) and its sample count;
- ``/experiment/measured_set`` Float64MultiArray, k x 6: the measured vertices so far;
- ``/experiment/measured_quality`` Float64MultiArray: measured quality (N), the prediction's
  quality for the same pairs (N), their ratio, measured volume, predicted volume (N^d), their
  ratio, vertices measured (NaN while the vertices span no hull);
- ``/experiment/measured_set_marker`` MarkerArray in the JR3 frame: the predicted force
  portion (torque zero, as the paper's Fig. 9 right; blue, ns ``predicted``), the measured
  force portion so far (orange, ns ``measured``; deleted while it does not hold the origin)
  and the measured vertices' forces (points, ns ``measured_vertices``), for RViz and
  Foxglove.

All latched: a late subscriber gets the set as it stands.
"""

from __future__ import annotations

import json
import math

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA, Float64MultiArray, String
from visualization_msgs.msg import Marker, MarkerArray

from tendon_grasp_ros.experiment.live_set import NUMBERS_LABEL, LiveMeasuredSet, SetUpdate
from tendon_grasp_ros.nodes.msg_convert import array_to_multiarray, triangle_marker
from tendon_grasp_ros.nodes.params import FRAME_ID, MARKER_SCALE_M_PER_N

MEASURED_TOPICS = {
    "/experiment/measured_vertex": String,
    "/experiment/measured_set": Float64MultiArray,
    "/experiment/measured_quality": Float64MultiArray,
    "/experiment/measured_set_marker": MarkerArray,
}
PREDICTED_RGBA = (0.2, 0.6, 1.0, 0.35)
MEASURED_RGBA = (1.0, 0.55, 0.1, 0.6)


def hull_triangles(points: np.ndarray | None) -> np.ndarray | None:
    """Triangles (m, 3, 3) of the convex hull of 3-D points; None when they span no volume."""
    if points is None or len(points) < 4:
        return None
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(np.asarray(points, dtype=float))
    except QhullError:
        return None
    return hull.points[hull.simplices]


def measured_set_messages(
    update: SetUpdate,
    predicted_portion: np.ndarray | None,
    frame_id: str,
    scale_m_per_n: float,
    stamp,
) -> list[tuple[str, object]]:
    """(topic, message) of one update; ``stamp`` (builtin_interfaces/Time) on the markers;
    forces drawn at ``scale_m_per_n`` metres per newton, as the theory node's marker."""
    v = update.vertex
    vertex = String(
        data=json.dumps(
            {
                "step": v.step,
                "attempt": v.attempt,
                "pair": list(v.pair),
                "wrench": list(v.wrench),
                "samples": v.samples,
                "frame_id": frame_id,
            }
        )
    )
    vertices = array_to_multiarray(update.vertices, ["vertex", "wrench[fx,fy,fz,tx,ty,tz]"])
    numbers = array_to_multiarray(update.numbers(), [NUMBERS_LABEL])
    markers = []
    tri = hull_triangles(predicted_portion)
    if tri is not None:
        markers.append(triangle_marker(tri * scale_m_per_n, frame_id, "predicted", 0,
                                       PREDICTED_RGBA))  # fmt: skip
    tri = hull_triangles(update.force_portion)
    if tri is not None:
        markers.append(triangle_marker(tri * scale_m_per_n, frame_id, "measured", 0,
                                       MEASURED_RGBA))  # fmt: skip
    else:
        gone = Marker()
        gone.header.frame_id = frame_id
        gone.ns, gone.id, gone.action = "measured", 0, Marker.DELETE
        markers.append(gone)
    points = Marker()
    points.header.frame_id = frame_id
    points.ns, points.id = "measured_vertices", 0
    points.type, points.action = Marker.SPHERE_LIST, Marker.ADD
    points.pose.orientation.w = 1.0
    points.scale.x = points.scale.y = points.scale.z = 0.05 * scale_m_per_n
    points.color = ColorRGBA(r=0.9, g=0.3, b=0.0, a=1.0)
    points.points = [
        Point(x=float(w[0] * scale_m_per_n), y=float(w[1] * scale_m_per_n),
              z=float(w[2] * scale_m_per_n))
        for w in update.vertices
    ]  # fmt: skip
    markers.append(points)
    for m in markers:
        m.header.stamp = stamp
    return [
        ("/experiment/measured_vertex", vertex),
        ("/experiment/measured_set", vertices),
        ("/experiment/measured_quality", numbers),
        ("/experiment/measured_set_marker", MarkerArray(markers=markers)),
    ]


def measured_updates(
    live: LiveMeasuredSet, seq, markers, now_s: float
) -> list[tuple[str, object]]:
    """What one tick adds to the measured set, as (topic, message): ``markers`` (the phase
    markers the tick publishes) go to ``live``, then each hold the sequencer ``seq`` accepted
    since its last tick (``seq.take_accepted()``) becomes an update. Both engines call it
    once a tick."""
    live.on_markers(markers)
    out: list[tuple[str, object]] = []
    for step, attempt in seq.take_accepted():
        update = live.accept(step, attempt)
        if update is None:
            continue
        sec = math.floor(now_s)
        stamp = Time(sec=int(sec), nanosec=min(round((now_s - sec) * 1e9), 999_999_999))
        out += measured_set_messages(
            update, live.predicted_force_portion(), FRAME_ID, MARKER_SCALE_M_PER_N, stamp
        )
    return out
