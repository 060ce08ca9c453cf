"""From a study (finger, grasp, design) to what the rig and the simulator need.

Tendon names follow the rig's channel map: finger ``k`` (1-based, in the grasp's order) uses
the first ``n`` channels named ``f{k}_t1 .. f{k}_tn`` for a design of ``n`` tendons.
"""

from __future__ import annotations

from tendon_grasp_ros.design.study import Design, Study, grasp_geometry
from tendon_grasp_ros.hardware.sim.statics import SimFinger


def finger_tendon_names(finger_index: int, tendon_count: int) -> tuple[str, ...]:
    """Names of the tendons of finger ``finger_index`` (0-based) in the channel map."""
    return tuple(f"f{finger_index + 1}_t{j + 1}" for j in range(tendon_count))


def sim_fingers(study: Study, grasp_name: str, design: Design | None = None) -> list[SimFinger]:
    """The simulator's fingers for one grasp of the study, built with ``design``."""
    design = design or study.selected
    names = [g.name for g in study.grasps]
    if grasp_name not in names:
        raise ValueError(f"grasp '{grasp_name}' is not in the study; choose one of {names}")
    grasp = study.grasps[names.index(grasp_name)]
    return [
        SimFinger(
            placement.finger,
            finger_tendon_names(i, design.tendon_count),
            geometry.jacobian,
            design.moment_arms,
            geometry.point_m,
        )
        for i, (placement, geometry) in enumerate(
            zip(grasp.placements, grasp_geometry(study, grasp), strict=True)
        )
    ]
