"""CPU per publication of the rig's stream messages: CDR bytes built without a message object
(what the nodes publish) beside the message object and rclpy's conversion of it (the
baseline), in the same run, with a subscriber of each topic in the process.

For each stream (the 12-tendon JointState, the controller's 5 x 12 state array, the JR3's
WrenchStamped): 5,000 publications of each kind, alternating, three rounds; the median and the
spread of the CPU time per publication (``time.process_time``).

Run: ``. scripts/env.sh && python bench/bench_publish.py [--json FILE] [--quick]``
(``--quick``: 200 publications of each kind, one round)
"""

from __future__ import annotations

import argparse
import statistics
import time

from results import Results, add_option

from tendon_grasp_ros.common.ros_env import use_free_domain

N = 5000
ROUNDS = 3


def main(results: Results) -> None:
    import numpy as np
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from tendon_grasp_ros.nodes import ros_common as rc
    from tendon_grasp_ros.nodes.tension_controller import STATE_FIELDS

    rclpy.init()
    node = rclpy.create_node("bench_publish")
    rng = np.random.default_rng(1)
    names = [f"f{k // 6 + 1}_t{k % 6 + 1}" for k in range(12)]
    effort, rows = rng.normal(5.0, 2.0, 12), rng.normal(size=(len(STATE_FIELDS), 12))
    force, torque = rng.normal(size=3), rng.normal(size=3)
    pubs = {}
    for topic, kind in (("js", JointState), ("state", Float64MultiArray), ("w", WrenchStamped)):
        name = f"/bench_publish/{topic}"
        pubs[topic] = node.create_publisher(kind, name, rc.STREAM_QOS)
        node.create_subscription(kind, name, lambda _m: None, rc.STREAM_QOS, raw=True)

    def wrench_object(t: float) -> WrenchStamped:
        msg = WrenchStamped()
        msg.header.stamp, msg.header.frame_id = rc.stamp(t), "jr3_sensor"
        f, q = msg.wrench.force, msg.wrench.torque
        f.x, f.y, f.z = (float(v) for v in force)
        q.x, q.y, q.z = (float(v) for v in torque)
        return msg

    cases = {
        "JointState (12 tendons)": (
            pubs["js"],
            lambda t: rc.joint_state_cdr(names, effort, t),
            lambda t: rc.joint_state(names, effort, t),
        ),
        "controller state (5 x 12)": (
            pubs["state"],
            lambda t: rc.state_array_cdr(rows, STATE_FIELDS, names),
            lambda t: rc.state_array(rows, STATE_FIELDS, names),
        ),
        "WrenchStamped": (
            pubs["w"],
            lambda t: rc.wrench_stamped_cdr(force, torque, t, "jr3_sensor"),
            wrench_object,
        ),
    }
    for label, (pub, as_bytes, as_object) in cases.items():
        got: dict[str, list[float]] = {"bytes": [], "object": []}
        for k in range(ROUNDS):
            order = (("bytes", as_bytes), ("object", as_object))
            for kind, make in order if k % 2 == 0 else order[::-1]:
                t0 = time.process_time()
                for i in range(N):
                    pub.publish(make(1.8e9 + i * 1e-3))
                got[kind].append(1e6 * (time.process_time() - t0) / N)
        a, b = sorted(got["bytes"]), sorted(got["object"])
        print(
            f"{label}: bytes {statistics.median(a):.1f} us of CPU per publication"
            f" ({a[0]:.1f}-{a[-1]:.1f}), message object {statistics.median(b):.1f} us"
            f" ({b[0]:.1f}-{b[-1]:.1f})",
            flush=True,
        )
        results.add(
            f"{label}: one publication as CDR bytes ({N} per round)", "µs of CPU", a,
            baseline=b, baseline_label="message object",
        )  # fmt: skip
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    results = Results(__file__)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_option(ap)
    ap.add_argument("--quick", action="store_true", help="seconds: 200 publications, 1 round")
    args = ap.parse_args()
    if args.quick:
        N, ROUNDS = 200, 1
    use_free_domain(67)  # before any rclpy: LOCALHOST, a domain no other graph is on
    main(results)
    results.write(args.json_out)
