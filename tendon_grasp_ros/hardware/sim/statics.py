"""Finger statics of the simulated rig: tendon tensions to the wrench the JR3 reads.

Each finger is held at the object by a ball-and-socket (seed paper Sec. 2.4.2), so it
exerts a pure force at its contact point. With per-joint effective moment arms
:math:`\\tilde R = R \\circ E` (``E`` the friction efficiency of each tendon at each joint),
the fingertip force is :math:`f = J^{-T} \\tilde R t` and the wrench on the object, in the
object frame, is :math:`w = \\sum_i [f_i;\\ (p_i + \\delta_i) \\times f_i]` (N, N·m), with
:math:`\\delta_i` the seating error of finger ``i``'s ball. The JR3 reads it in its own
frame (rotation :math:`Q`, origin :math:`r` in the object frame):
:math:`[Q^T f;\\ Q^T (\\tau - r \\times f)]`.

Friction counting (``per_pulley`` and ``capstan``): joints are ordered proximal (row 0) to
distal. A tendon passes ``base_pulleys`` routing pulleys (load cell to finger base) and then
``pulleys_per_joint`` pulleys at every joint it wraps (a non-zero moment arm), the joint's
own pulley in their middle. The tension acting at joint ``k`` is :math:`\\eta^{m_k}\\, t`
with :math:`m_k` = ``base_pulleys`` + ``pulleys_per_joint`` x (joints before ``k`` that the
tendon wraps) + ``pulleys_per_joint // 2``. ``capstan`` takes each pulley as a capstan
(Euler-Eytelwein): :math:`\\eta = e^{-\\mu \\theta}` with the effective friction coefficient
:math:`\\mu` of the pulley (its bearing friction referred to the rope) and the wrap angle
:math:`\\theta`. ``uniform``: every joint sees :math:`\\eta\\, t`; ``per_tendon``: tendon
``j`` sees :math:`\\eta_j\\, t_j` at every joint. The losses act in the direction of a
tension that is being raised, as in every ramp up to a hold.
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tendon_grasp_ros.theory.tendons import fingertip_force


@dataclass(frozen=True)
class SimFinger:
    """One finger as the simulator needs it.

    Parameters
    ----------
    name : str
        Finger name.
    tendon_names : tuple of str
        Its tendons, in the column order of ``R``.
    J : ndarray (3, 3)
        Fingertip Jacobian expressed in the object frame.
    R : ndarray (3, n)
        Moment-arm matrix (m), rows proximal to distal joint.
    point_m : ndarray (3,)
        Contact point in the object frame (m).
    """

    name: str
    tendon_names: tuple[str, ...]
    J: np.ndarray
    R: np.ndarray
    point_m: np.ndarray

    def __post_init__(self) -> None:
        J = np.asarray(self.J, dtype=float)
        R = np.asarray(self.R, dtype=float)
        p = np.asarray(self.point_m, dtype=float)
        if J.shape != (3, 3):
            raise ValueError(f"finger '{self.name}': J must be 3x3, got {J.shape}")
        if np.linalg.cond(J) > 1e12:
            raise ValueError(f"finger '{self.name}': J is singular; choose a non-singular posture")
        if R.ndim != 2 or R.shape[0] != 3 or R.shape[1] != len(self.tendon_names):
            raise ValueError(
                f"finger '{self.name}': R must be 3 x {len(self.tendon_names)} (one column per "
                f"tendon), got {R.shape}"
            )
        if p.shape != (3,):
            raise ValueError(f"finger '{self.name}': point_m must have 3 elements, got {p.shape}")
        object.__setattr__(self, "tendon_names", tuple(self.tendon_names))
        object.__setattr__(self, "J", J)
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "point_m", p)


def pulley_counts(R: np.ndarray, base_pulleys: int = 0, pulleys_per_joint: int = 1) -> np.ndarray:
    """Pulleys (joints x tendons) each tendon has passed where it acts on each joint.

    For a tendon that wraps every joint of a 3-joint finger, ``base_pulleys`` 3 and
    ``pulleys_per_joint`` 3 give 4, 7 and 10 at its three joints, and 12 pulleys in all.
    """
    wraps = (np.asarray(R) != 0).astype(float)
    before = np.cumsum(wraps, axis=0) - wraps
    return base_pulleys + pulleys_per_joint * before + pulleys_per_joint // 2


def joint_efficiencies(
    R: np.ndarray,
    model: str,
    efficiency: float,
    base_pulleys: int = 0,
    pulleys_per_joint: int = 1,
) -> np.ndarray:
    """Efficiency ``E`` (joints x tendons) of the tension reaching each joint.

    Parameters
    ----------
    R : ndarray (joints, tendons)
        Moment arms; the routing is its sign pattern.
    model : {"none", "uniform", "per_pulley", "capstan"}
        Friction model (see module docstring; ``per_tendon``: :func:`finger_efficiencies`).
    efficiency : float
        Transmission efficiency (``uniform``) or the efficiency of one pulley.
    base_pulleys, pulleys_per_joint : int
        The pulley count of :func:`pulley_counts` (``per_pulley`` and ``capstan``).
    """
    wraps = (np.asarray(R) != 0).astype(float)
    if model == "none":
        return np.ones_like(wraps)
    if model == "uniform":
        return np.full_like(wraps, efficiency)
    if model in ("per_pulley", "capstan"):
        return efficiency ** pulley_counts(R, base_pulleys, pulleys_per_joint)
    raise ValueError(f"unknown friction model '{model}'; use none, uniform, per_pulley or capstan")


def finger_efficiencies(finger: SimFinger, friction) -> np.ndarray:
    """``E`` (joints x tendons) of ``finger`` under a :class:`FrictionParams`."""
    if friction.model == "per_tendon":
        each = [
            friction.tendon_efficiencies.get(name, friction.transmission_efficiency)
            for name in finger.tendon_names
        ]
        return np.broadcast_to(np.asarray(each, dtype=float), finger.R.shape).copy()
    efficiency = (
        friction.transmission_efficiency
        if friction.model == "uniform"
        else friction.per_pulley_efficiency
    )
    return joint_efficiencies(
        finger.R, friction.model, efficiency, friction.base_pulleys, friction.pulleys_per_joint
    )


def rotation_rpy(rpy_deg: Sequence[float]) -> np.ndarray:
    """Rotation matrix of roll, pitch, yaw (deg) about the fixed x, y, z axes: Rz Ry Rx."""
    r, p, y = np.radians(np.asarray(rpy_deg, dtype=float))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def sensor_transform(rotation_deg: Sequence[float], origin_m: Sequence[float]) -> np.ndarray:
    """The 6 x 6 map of an object-frame wrench to the wrench the JR3 reads in its frame.

    The sensor frame is the object frame turned by ``rotation_deg`` (:func:`rotation_rpy`)
    with its origin at ``origin_m``: :math:`f_s = Q^T f`, :math:`\\tau_s = Q^T(\\tau - r
    \\times f)`.
    """
    Q = rotation_rpy(rotation_deg)
    r = np.asarray(origin_m, dtype=float)
    rx = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
    T = np.zeros((6, 6))
    T[:3, :3] = Q.T
    T[3:, 3:] = Q.T
    T[3:, :3] = -Q.T @ rx
    return T


def _finger_key(finger: SimFinger) -> str:
    """A finger's name, design (its moment arms) and placement (its contact point)."""
    return f"{finger.name}|{np.round(finger.R, 9).tolist()}|{np.round(finger.point_m, 9).tolist()}"


def mounting_seed(seed: int, finger: SimFinger) -> np.random.SeedSequence:
    """The seed of one finger's mounting: the simulator's seed, the finger's name, design
    and placement (:func:`_finger_key`), so each test mounts anew."""
    return np.random.SeedSequence([int(seed), zlib.crc32(_finger_key(finger).encode())])


def noise_seed(seed: int, fingers: Sequence[SimFinger]) -> np.random.SeedSequence:
    """The seed of a test's noise (load cells, JR3, firmware): the simulator's seed and
    every finger's design and placement, so two tests of one campaign (another design or
    grasp) see independent noise, and a rerun of a test the same."""
    key = "noise|" + "|".join(_finger_key(f) for f in fingers)
    return np.random.SeedSequence([int(seed), zlib.crc32(key.encode())])


def contact_offsets(mounting, fingers: Sequence[SimFinger], seed: int) -> list[np.ndarray]:
    """Each finger's seating error (3,) in m: given in ``mounting.contact_offsets_m`` (one
    per finger), else drawn from N(0, ``contact_offset_std_m``) per axis."""
    given = mounting.contact_offsets_m
    if given:
        if len(given) != len(fingers):
            raise ValueError(
                f"mounting.contact_offsets_m has {len(given)} offsets for {len(fingers)}"
                " fingers; give one [x, y, z] per finger, in the grasp's order"
            )
        return [np.asarray(d, dtype=float) for d in given]
    sd = mounting.contact_offset_std_m
    if sd == 0:
        return [np.zeros(3) for _ in fingers]
    return [np.random.default_rng(mounting_seed(seed, f)).normal(0.0, sd, 3) for f in fingers]


def wrench_map(fingers: Sequence[SimFinger], efficiencies: Sequence[np.ndarray]) -> np.ndarray:
    """The 6 x n matrix ``W`` with object wrench ``w = W t`` for all tendons, finger by finger.

    Built column by column from :func:`fingertip_force`, so the simulator and the theory
    share one statics formula.
    """
    blocks = []
    for finger, E in zip(fingers, efficiencies):
        n = len(finger.tendon_names)
        F = fingertip_force(finger.J, finger.R * E, np.eye(n)).T  # (3, n): force per unit t
        blocks.append(np.vstack([F, np.cross(finger.point_m, F.T).T]))
    return np.hstack(blocks)


@dataclass(frozen=True)
class RigStatics:
    """The static model of one mounting: what the simulated rig's JR3 reads per tension.

    ``W`` (6 x n) maps the tendon tensions (N, the fingers' tendons in order) to the wrench
    (N, N·m) on the object in the JR3's frame; ``efficiencies`` is each finger's ``E``,
    ``contact_offsets_m`` each finger's seating error and ``sensor_transform`` the 6 x 6
    object-to-sensor map.
    """

    W: np.ndarray
    efficiencies: list[np.ndarray]
    contact_offsets_m: list[np.ndarray]
    sensor_transform: np.ndarray


def rig_statics(sim_config, fingers: Sequence[SimFinger]) -> RigStatics:
    """The :class:`RigStatics` of ``fingers`` mounted on a rig of ``sim_config``."""
    friction = sim_config.friction
    names = [n for f in fingers for n in f.tendon_names]
    unknown = sorted(set(friction.tendon_efficiencies) - set(names))
    if friction.model == "per_tendon" and unknown:
        raise ValueError(
            f"friction.tendon_efficiencies names tendons {unknown} that this rig does not"
            f" have; its tendons are {names}"
        )
    efficiencies = [finger_efficiencies(f, friction) for f in fingers]
    offsets = contact_offsets(sim_config.mounting, fingers, sim_config.seed)
    mounted = [
        SimFinger(f.name, f.tendon_names, f.J, f.R, f.point_m + d)
        for f, d in zip(fingers, offsets, strict=True)
    ]
    mounting = sim_config.mounting
    T = sensor_transform(mounting.jr3_rotation_deg, mounting.jr3_offset_m)
    return RigStatics(T @ wrench_map(mounted, efficiencies), efficiencies, offsets, T)
