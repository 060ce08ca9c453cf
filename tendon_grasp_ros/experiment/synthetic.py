"""Bags of synthetic grasp trials with a known answer, for the analysis tests and benchmarks.

Each step holds the predicted wrench of one vertex pair scaled by ``efficiency`` (the loss a
real rig shows), with optional noise; markers (with their stamp times), the plan, the
load-cell tensions (tracking the plan exactly, or off by ``tension_error_n`` on the tendon
``f1_t1`` in the holds of ``spoiled_steps``), timing and topics follow a real trial.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from rosbags.typesys import Stores, get_typestore

from tendon_grasp_ros.analysis.hold_validation import HoldRules
from tendon_grasp_ros.bag.cdr import encode_joint_state
from tendon_grasp_ros.bag.recorder import BagRecorder
from tendon_grasp_ros.bag.run_info import (
    PHASE_TOPIC,
    PLAN_RECORD,
    PREDICTION_RECORD,
    RULES_RECORD,
    SATURATED_TOPIC,
    TENSION_TOPIC,
    WRENCH_TOPIC,
    Prediction,
    phase_marker,
)
from tendon_grasp_ros.design.study import evaluate_design, load_study
from tendon_grasp_ros.experiment.plan import plan_from_study

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
RATE_HZ = 100.0


def wrench_msg(t_ns: int, w: np.ndarray) -> bytes:
    V, Wr = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Wrench"]
    H, Tm = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    msg = T["geometry_msgs/msg/WrenchStamped"](
        header=H(stamp=Tm(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id="jr3_sensor"),
        wrench=Wr(force=V(x=w[0], y=w[1], z=w[2]), torque=V(x=w[3], y=w[4], z=w[5])),
    )
    return bytes(TS.serialize_cdr(msg, "geometry_msgs/msg/WrenchStamped"))


def string_msg(text: str) -> bytes:
    return bytes(TS.serialize_cdr(T["std_msgs/msg/String"](data=text), "std_msgs/msg/String"))


def predicted_pairs(grasp: str = "grasp_1"):
    """Prediction and the physical wrench (N, N·m) of every vertex pair."""
    ev = evaluate_design(load_study())[grasp]
    V1, V2 = ev.finger_wrench_vertices
    L = ev.torque_scale_m
    pairs, wrenches = [], []
    for i, a in enumerate(V1):
        for j, b in enumerate(V2):
            w = a + b
            pairs.append((i, j))
            wrenches.append(np.concatenate([w[:3], w[3:] * L]))
    return Prediction.from_evaluation(grasp, "naive_2n", ev), pairs, np.array(wrenches)


def write_trial(
    bag_dir: Path,
    grasp: str = "grasp_1",
    efficiency: float = 1.0,
    noise_n: float = 0.0,
    ramp_s: float = 0.2,
    hold_s: float = 0.5,
    markers: bool = True,
    wrench_topic: bool = True,
    stop_in_last_hold: bool = False,
    seed: int = 0,
    chunk_size_bytes: int = 1 << 20,
    spoiled_steps: tuple[int, ...] = (),
    tension_error_n: float = 2.0,
    saturated_steps: tuple[int, ...] = (),
    stamped_markers: bool = True,
    marker_delay_s: float = 0.0,
    rules: HoldRules | None = None,
) -> Prediction:
    """Write a trial bag; ``noise_n`` is the force noise (N) per sample, torque noise is
    ``noise_n`` times the torque scale (so both are alike in the theory's coordinates).
    ``saturated_steps``: one JR3 sample of those holds is saturated (on the saturated topic).
    ``marker_delay_s``: phase markers are logged this much after their phase began (a slow
    network, a busy recorder). ``rules``: the hold rules recorded, as a trial records the
    ones it ran with (default :class:`HoldRules`)."""
    rng = np.random.default_rng(seed)
    pred, pairs, wrenches = predicted_pairs(grasp)
    plan = plan_from_study(load_study(), grasp, ramp_up_s=ramp_s, hold_s=hold_s,
                           ramp_down_s=ramp_s)  # fmt: skip
    assert [s.pair for s in plan.steps] == pairs
    sigma = np.repeat([noise_n, noise_n * pred.torque_scale_m], 3)
    rec = BagRecorder(bag_dir, config={"synthetic": True}, chunk_size_bytes=chunk_size_bytes)
    rec.add_metadata(PREDICTION_RECORD, pred.to_record())
    rec.add_metadata(PLAN_RECORD, {"json": plan.to_json()})
    rec.add_metadata(RULES_RECORD, {"json": json.dumps((rules or HoldRules()).as_dict())})
    rec.add_topic(PHASE_TOPIC, "std_msgs/msg/String", "latched")
    rec.add_topic(TENSION_TOPIC, "sensor_msgs/msg/JointState", "reliable")
    rec.add_topic(SATURATED_TOPIC, "geometry_msgs/msg/WrenchStamped", "reliable")
    if wrench_topic:
        rec.add_topic(WRENCH_TOPIC, "geometry_msgs/msg/WrenchStamped", "reliable")
    dt_ns = int(1e9 / RATE_HZ)
    delay_ns = int(marker_delay_s * 1e9)
    names = plan.tendon_names
    base = np.full(len(names), plan.pretension_n)
    t = 10**9
    for k, (pair, w) in enumerate(zip(pairs, wrenches)):
        last = k == len(pairs) - 1
        target = np.asarray(plan.steps[k].tensions_n)
        for phase, dur, frac in (
            ("ramp_up", ramp_s, None),
            ("hold", hold_s, 1.0),
            ("ramp_down", ramp_s, None),
        ):
            if markers:
                stamp = t * 1e-9 if stamped_markers else None
                marker = phase_marker(k, phase, pair, t_s=stamp)
                rec.write(PHASE_TOPIC, string_msg(marker), t + delay_ns)
            n = round(dur * RATE_HZ)
            for s in range(n):
                level = frac if frac is not None else (s + 1) / n
                if phase == "ramp_down":
                    level = 1.0 - level
                sample = efficiency * level * w + rng.normal(0.0, 1.0, 6) * sigma
                tension = base + level * (target - base)
                if phase == "hold" and k in spoiled_steps:
                    tension[0] += tension_error_n
                sec, nsec = divmod(t, 10**9)
                rec.write(
                    TENSION_TOPIC, encode_joint_state(sec, nsec, "", names, effort=tension),
                    t,
                )  # fmt: skip
                saturated = phase == "hold" and k in saturated_steps and s == n // 2
                if wrench_topic:
                    topic = SATURATED_TOPIC if saturated else WRENCH_TOPIC
                    rec.write(topic, wrench_msg(t, sample), t)
                t += dt_ns
            if stop_in_last_hold and last and phase == "hold":
                rec.close()
                return pred
    if markers:
        stamp = t * 1e-9 if stamped_markers else None
        rec.write(PHASE_TOPIC, string_msg(phase_marker(len(pairs), "done", t_s=stamp)), t)
    rec.close()
    return pred
