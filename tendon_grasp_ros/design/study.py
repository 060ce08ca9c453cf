"""Finger geometry, grasps and designs from YAML: the inputs of the grasp-quality model.

A *study* file names a finger, its grasps and a set of designs; each may be given inline or
as the path of another YAML file (relative to the study file). Everything is validated on
load, and every error names the file, the key, what is wrong and what is expected.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tendon_grasp_ros.common.config_loader import ConfigError, Section, load_yaml_mapping
from tendon_grasp_ros.common.paths import config_dir
from tendon_grasp_ros.design.rig_losses import RigLosses
from tendon_grasp_ros.theory import DHLink, FingerContact, GraspEvaluation, fingertip_jacobian
from tendon_grasp_ros.theory.grasp import ContactGeometry, GraspModel, GraspSet
from tendon_grasp_ros.theory.kinematics import check_posture
from tendon_grasp_ros.theory.tendons import LARGE_PULLEY_M, SMALL_PULLEY_M, moment_arm_matrix

PULLEY_CODES = {"L": LARGE_PULLEY_M, "S": SMALL_PULLEY_M}
# ConfigError (tendon_grasp_ros.common.config_loader) is the package's one configuration error; it
# stays importable from here (``from tendon_grasp_ros.design.study import ConfigError``).

# Ranges of the study's values (SI units), each documented next to the values in
# config/finger.yaml, grasps.yaml and designs.yaml. They bound what is physical for a
# human-sized tendon-driven finger on the rig; beyond them a value is a typo, not a design.

#: Joints of a finger: the model and the rig's fingers have 3 (abduction, MCP, PIP).
FINGER_JOINTS = 3
#: D-H link length ``a_m`` in [0, 0.2] m and offset ``d_m`` in [-0.2, 0.2] m: the finger's
#: links are 15-50 mm; a link of more than 20 cm is not a finger's.
MAX_LINK_M = 0.2
#: Every angle (D-H twist and offset, posture, base orientation) in [-180, 180] deg.
MAX_ANGLE_DEG = 180.0
#: Each component of the fingertip offset in [-0.05, 0.05] m (the fingertip ball).
MAX_TIP_OFFSET_M = 0.05
#: Coulomb friction coefficient in (0, 2]: 0.5 in the paper; rubber on plastic reaches ~1.5,
#: nothing on the rig grips like mu > 2.
MAX_MU = 2.0
#: Faces of the friction pyramid in [3, 64] (GraspIt: 8); more only costs time.
CONE_FACES_RANGE = (3, 64)
#: Distance of a contact point from the object centre (the JR3 origin) in [0.001, 0.2] m:
#: on the object's surface (the printed object is 40 mm wide), within the fingers' reach.
CONTACT_RADIUS_RANGE_M = (0.001, 0.2)
#: Torque scaling length ``L`` in (0, 0.5] m: an object radius.
MAX_TORQUE_SCALE_M = 0.5
#: Fingers of a grasp: the rig has two (rig.yaml channels f1_*, f2_*), and one point contact
#: cannot resist every wrench (its quality would be 0).
GRASP_FINGERS = 2
#: A pulley radius (m) given as a number: in (0, 0.05] (the rig's are 8 and 4.4 mm).
MAX_PULLEY_RADIUS_M = 0.05
#: Maximal tension of one tendon, and their sum ``tension_sum_n``: in (0, 1000] N (the
#: designs use 60 N per finger; the rig's limit is 30 N per tendon, rig.yaml limits).
MAX_TENSION_N = 1000.0


@dataclass(frozen=True)
class FingerGeometry:
    """D-H links of a 3-joint finger and the fingertip offset in the last frame (m)."""

    links: list[DHLink]
    tip_offset_m: np.ndarray
    joint_names: list[str]


@dataclass(frozen=True)
class FingerPlacement:
    """One finger in one grasp: posture, base orientation and contact (object frame)."""

    finger: str
    posture_rad: np.ndarray
    base_rotation: np.ndarray
    point_m: np.ndarray
    normal: np.ndarray
    tangent: np.ndarray | None


@dataclass(frozen=True)
class GraspSpec:
    """A grasp: finger placements, friction and the wrench torque scaling."""

    name: str
    placements: list[FingerPlacement]
    mu: float
    cone_faces: int
    torque_scale_m: float | None
    description: str = ""


@dataclass(frozen=True)
class Design:
    """A finger design: routing signs, pulley radii (m) and maximal tensions (N)."""

    name: str
    signs: np.ndarray
    radii_m: np.ndarray
    max_tensions_n: np.ndarray
    description: str = ""

    @property
    def moment_arms(self) -> np.ndarray:
        """Moment-arm matrix R (m), joints x tendons."""
        return moment_arm_matrix(self.signs, self.radii_m)

    @property
    def tendon_count(self) -> int:
        return int(self.signs.shape[1])


@dataclass(frozen=True)
class Study:
    """A finger, its grasps and the designs to evaluate, with the selected design."""

    finger: FingerGeometry
    grasps: list[GraspSpec]
    designs: dict[str, Design]
    design: str
    source: Path
    raw: dict[str, Any] = field(repr=False, default_factory=dict)

    @property
    def selected(self) -> Design:
        return self.designs[self.design]


# --------------------------------------------------------------------------- readers


def _fail(source: str, key: str, problem: str, expected: str) -> ConfigError:
    return ConfigError(source, key, problem, expected)


def _included(top: Section, key: str, base: Path) -> tuple[Any, str]:
    """The ``key`` section of the study: inline, or the ``key`` of the file it names."""
    what = f"a mapping, or the path (relative to the study) of a YAML file with '{key}'"
    value = top.raw(key, expected=what)
    if isinstance(value, Mapping):
        return value, top.file
    if not isinstance(value, str) or not value.strip():
        raise top.error(key, f"expected {what}, got {value!r}")
    path = (base / value).resolve()
    inc = Section(load_yaml_mapping(path), str(path))
    inner = inc.raw(key, expected=f"a top-level '{key}' mapping")
    inc.done()
    return inner, str(path)


def rpy_matrix(rpy_rad: np.ndarray) -> np.ndarray:
    """Rotation ``Rz(yaw) Ry(pitch) Rx(roll)`` (fixed-axis roll, pitch, yaw; REP-103)."""
    r, p, y = rpy_rad
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def parse_finger(data: Any, source: str) -> FingerGeometry:
    """The ``finger`` mapping of ``source``: 3 D-H links, tip offset and joint names."""
    sec = Section(data, source, "finger")
    links = []
    angle = dict(minimum=-MAX_ANGLE_DEG, maximum=MAX_ANGLE_DEG, unit="deg")
    for link in sec.sections("links", min_items=FINGER_JOINTS, max_items=FINGER_JOINTS):
        a = link.number("a_m", minimum=0.0, maximum=MAX_LINK_M, unit="m")
        alpha = link.number("alpha_deg", 0.0, **angle)
        d = link.number("d_m", 0.0, minimum=-MAX_LINK_M, maximum=MAX_LINK_M, unit="m")
        off = link.number("theta_offset_deg", 0.0, **angle)
        link.done()
        links.append(DHLink(a, float(np.radians(alpha)), d, float(np.radians(off))))
    tip = sec.vector(
        "tip_offset_m", 3, [0.0] * 3, minimum=-MAX_TIP_OFFSET_M, maximum=MAX_TIP_OFFSET_M,
        unit="m",
    )  # fmt: skip
    names = sec.strings(
        "joint_names", ["abduction", "mcp_flexion", "pip_flexion"], length=FINGER_JOINTS
    )
    sec.done()
    return FingerGeometry(links, np.array(tip), list(names))


def _direction(sec: Section, name: str, what: str) -> np.ndarray:
    """A non-zero 3-vector of components in [-1, 1] (only its direction counts)."""
    v = np.array(sec.vector(name, 3, minimum=-1.0, maximum=1.0, what=what))
    if not np.linalg.norm(v) > 1e-6:
        raise sec.error(name, f"is the zero vector ({v.tolist()})", f"a non-zero {what}")
    return v


def parse_grasp(name: str, data: Any, finger: FingerGeometry, source: str) -> GraspSpec:
    """The grasp ``name`` of the ``grasps`` mapping of ``source``."""
    sec = Section(data, source, f"grasps.{name}")
    description = sec.text("description", "")
    mu = sec.number(  # no default: friction is a property of the object and fingertips
        "mu", minimum=0.0, maximum=MAX_MU, exclusive_minimum=True
    )
    faces = sec.integer("cone_faces", 8, minimum=CONE_FACES_RANGE[0], maximum=CONE_FACES_RANGE[1])
    scale = None
    if sec.has("torque_scale_m"):
        scale = sec.number(
            "torque_scale_m", minimum=0.0, maximum=MAX_TORQUE_SCALE_M, exclusive_minimum=True,
            unit="m",
        )  # fmt: skip
    placements = []
    angle = dict(minimum=-MAX_ANGLE_DEG, maximum=MAX_ANGLE_DEG, unit="deg")
    for i, f in enumerate(
        sec.sections("fingers", min_items=GRASP_FINGERS, max_items=GRASP_FINGERS)
    ):
        fname = f.string("name", f"finger_{i + 1}")
        q = np.radians(f.vector("posture_deg", 3, what="(joint angles)", **angle))
        rot = rpy_matrix(
            np.radians(f.vector("base_rpy_deg", 3, what="(roll, pitch, yaw)", **angle))
        )
        lo, hi = CONTACT_RADIUS_RANGE_M
        p = np.array(f.vector("contact_point_m", 3, minimum=-hi, maximum=hi, unit="m"))
        if not lo <= np.linalg.norm(p) <= hi:
            raise f.error(
                "contact_point_m",
                f"is {np.linalg.norm(p):g} m from the object centre ({p.tolist()})",
                f"a point on the object's surface, {lo:g} to {hi:g} m from its centre",
            )
        n = _direction(f, "contact_normal", "vector pointing into the object")
        if not float(n @ p) < 0:
            raise f.error(
                "contact_normal",
                f"{n.tolist()} points away from the object centre at the contact {p.tolist()}",
                "a normal pointing into the object (towards its centre)",
            )
        t = None
        if f.has("tangent"):
            t = _direction(f, "tangent", "vector across the contact normal")
            if np.linalg.norm(np.cross(t, n)) < 1e-6 * np.linalg.norm(t) * np.linalg.norm(n):
                raise f.error(
                    "tangent", f"{t.tolist()} is parallel to the contact normal",
                    "a vector across the contact normal",
                )  # fmt: skip
        f.done()
        J = rot @ fingertip_jacobian(finger.links, q, finger.tip_offset_m)
        try:
            check_posture(J)
        except ValueError as err:
            raise f.error("posture_deg", str(err), "a non-singular posture") from err
        placements.append(FingerPlacement(fname, q, rot, p, n / np.linalg.norm(n), t))
    sec.done()
    return GraspSpec(name, placements, mu, faces, scale, description)


def parse_design(name: str, data: Any, source: str, joints: int = FINGER_JOINTS) -> Design:
    """The design ``name`` of the ``designs`` mapping of ``source``."""
    sec = Section(data, source, f"designs.{name}")
    key = sec.prefix
    description = sec.text("description", "")
    signs = _routing(sec, joints)
    radii = _parse_pulleys(sec, signs)
    n = signs.shape[1]
    tension = dict(minimum=0.0, maximum=MAX_TENSION_N, exclusive_minimum=True, unit="N")
    given = [k for k in ("max_tensions_n", "tension_sum_n") if sec.has(k)]
    if len(given) == 2:
        raise _fail(
            source, key, "gives both max_tensions_n and tension_sum_n", "only one of the two"
        )
    if not given:
        raise _fail(
            source,
            key,
            "gives no tensions",
            "max_tensions_n (one per tendon) or tension_sum_n (N)",
        )
    if given[0] == "max_tensions_n":
        F = np.array(sec.vector("max_tensions_n", n, what="(N, one per tendon)", **tension))
    else:
        F = np.full(n, sec.number("tension_sum_n", **tension) / n)
    sec.done()
    return Design(name, signs, radii, F, description)


def _routing(sec: Section, joints: int) -> np.ndarray:
    """The routing sign matrix: ``joints`` rows, N+1 to 2N columns of -1, 0, +1."""
    lo, hi = joints + 1, 2 * joints
    what = (
        f"{joints} rows (joints, from the base) of {lo} to {hi} entries (tendons: N+1 to 2N), "
        "each -1, 0 or +1"
    )
    value = sec.raw("routing", expected=f"a sign matrix of {what}")
    if not isinstance(value, list) or not all(isinstance(r, list) for r in value):
        raise sec.error("routing", f"is {value!r}, not a matrix", what)
    rows = value
    widths = sorted({len(r) for r in rows})
    width = widths[0] if len(widths) == 1 else None
    if len(rows) != joints or width is None or not lo <= width <= hi:
        shape = [len(rows), width if width is not None else "ragged"]
        raise sec.error("routing", f"has shape {shape}", what)
    for r, row in enumerate(rows):
        for c, v in enumerate(row):
            if isinstance(v, bool) or v not in (-1, 0, 1) or not isinstance(v, int):
                raise sec.error(
                    f"routing[{r}][{c}]", f"is {v!r}",
                    "-1, 0 or +1 (the sign of the joint torque when the tendon pulls)",
                )  # fmt: skip
    signs = np.array(rows, dtype=int)
    for c in range(signs.shape[1]):
        if not signs[:, c].any():
            raise sec.error(
                "routing", f"tendon {c + 1} (column {c}) crosses no joint",
                "every tendon crossing at least one joint",
            )  # fmt: skip
    return signs


def _parse_pulleys(sec: Section, signs: np.ndarray) -> np.ndarray:
    """Pulley radii (m), joints x tendons, from ``pulleys`` (no default: a design's own)."""
    expected = (
        "'L' (8 mm) or 'S' (4.4 mm) for all, or a matrix like the routing of L, S or radii "
        f"in (0, {MAX_PULLEY_RADIUS_M:g}] m, '-' where the tendon does not cross the joint"
    )
    value = sec.raw("pulleys", expected=expected)
    rows, cols = signs.shape
    if isinstance(value, str):
        value = [[value] * cols] * rows
    if not isinstance(value, list) or len(value) != rows:
        got = f"{len(value)} rows" if isinstance(value, list) else repr(value)
        raise sec.error("pulleys", f"does not match the routing's {rows} rows ({got})", expected)
    radii = np.zeros(signs.shape)
    for r, row in enumerate(value):
        if not isinstance(row, list) or len(row) != cols:
            raise sec.error(
                f"pulleys[{r}]", f"does not match the routing's {cols} columns ({row!r})", expected
            )
        for c, v in enumerate(row):
            crosses = signs[r, c] != 0
            if isinstance(v, str) and v.upper() in PULLEY_CODES:
                radius = PULLEY_CODES[v.upper()]
            elif isinstance(v, str) and v == "-" and not crosses:
                radius = 0.0
            elif (
                not isinstance(v, bool)
                and isinstance(v, (int, float))
                and 0 < v <= MAX_PULLEY_RADIUS_M
            ):
                radius = float(v)
            else:
                where = "where the tendon crosses the joint" if crosses else ""
                raise sec.error(f"pulleys[{r}][{c}]", f"is {v!r} {where}".rstrip(), expected)
            radii[r, c] = radius if crosses else 0.0
    return radii


def load_study(path: str | Path | None = None, design: str | None = None) -> Study:
    """Load and validate a study file (default: the package's `config/study.yaml`).

    Raises
    ------
    ConfigError
        Naming the file, the key, the value, what is wrong and what is expected: a file
        that cannot be read or is not YAML, a key given twice or not known, a value missing
        or out of its range (the ranges are documented in the YAML files).
    """
    path = Path(path) if path is not None else config_dir() / "study.yaml"
    source = str(path)
    data = load_yaml_mapping(path)
    top = Section(data, source)
    base = path.resolve().parent
    finger_raw, fsrc = _included(top, "finger", base)
    finger = parse_finger(finger_raw, fsrc)
    grasps_raw, gsrc = _included(top, "grasps", base)
    grasps_sec = Section(grasps_raw, gsrc, "grasps")
    if not grasps_raw:
        raise _fail(gsrc, "grasps", "is empty", "grasp name -> grasp")
    grasps = [parse_grasp(str(k), v, finger, gsrc) for k, v in grasps_raw.items()]
    grasps_sec.allow(*grasps_raw)
    designs_raw, dsrc = _included(top, "designs", base)
    Section(designs_raw, dsrc, "designs")
    if not designs_raw:
        raise _fail(dsrc, "designs", "is empty", "design name -> design")
    designs = {
        str(k): parse_design(str(k), v, dsrc, len(finger.links)) for k, v in designs_raw.items()
    }
    default = top.raw("design", None)
    if default is not None and (not isinstance(default, str) or not default):
        raise top.error("design", f"is {default!r}", "the name of one of the designs")
    top.done()
    chosen = design or default or next(iter(designs))
    if chosen not in designs:
        raise _fail(
            source,
            "design",
            f"names '{chosen}', which is not defined",
            "one of " + ", ".join(sorted(designs)),
        )
    return Study(finger, grasps, designs, str(chosen), path, data)


# --------------------------------------------------------------------------- evaluation


def grasp_contacts(study: Study, grasp: GraspSpec, design: Design) -> list[FingerContact]:
    """The fingers of ``grasp`` built with ``design`` (object-frame Jacobians)."""
    return [
        FingerContact(
            g.jacobian, design.moment_arms, design.max_tensions_n, g.point_m, g.normal, g.tangent
        )
        for g in grasp_geometry(study, grasp)
    ]


def grasp_geometry(
    study: Study, grasp: GraspSpec, losses: RigLosses | None = None
) -> list[ContactGeometry]:
    """Object-frame Jacobian and contact of each finger of ``grasp`` (each contact moved by
    its measured offset, given a rig's ``losses``)."""
    f = study.finger
    offsets = (
        losses.offsets(grasp.name, len(grasp.placements))
        if losses is not None
        else [np.zeros(3)] * len(grasp.placements)
    )
    return [
        ContactGeometry(
            p.base_rotation @ fingertip_jacobian(f.links, p.posture_rad, f.tip_offset_m),
            np.asarray(p.point_m, dtype=float) + d,
            p.normal,
            p.tangent,
        )
        for p, d in zip(grasp.placements, offsets)
    ]


def grasp_models(study: Study, losses: RigLosses | None = None) -> dict[str, GraspModel]:
    """A prepared :class:`GraspModel` per grasp of the study."""
    return {
        g.name: GraspModel(grasp_geometry(study, g, losses), g.mu, g.cone_faces, g.torque_scale_m)
        for g in study.grasps
    }


def lossy_moment_arms(
    moment_arms: np.ndarray, fingers: int, losses: RigLosses | None, design: str | None = None
) -> list[np.ndarray]:
    """Each finger's moment arms, every tendon's column scaled by its measured efficiency
    (``design``'s calibrated values where the losses have them, else their wraps model)."""
    R = np.asarray(moment_arms, dtype=float)
    if losses is None:
        return [R] * fingers
    return [R * losses.efficiencies(design, R, k) for k in range(fingers)]


class StudyFitness:
    """Fitness of a design in a study's grasps: ``fitness(R, F_max)``, picklable.

    The sum of the grasp qualities (seed paper Sec. 2.3), with the grasp geometry prepared
    once so that design searches pay only for the force sets and the quality. Given a rig's
    measured ``losses``, each design is judged as that rig would build it (its tendons'
    efficiencies from how many joints they wrap, the contacts where they were measured).
    """

    def __init__(self, study: Study, losses: RigLosses | None = None) -> None:
        self.models = grasp_models(study, losses)
        self.losses = losses
        self.grasps = GraspSet(list(self.models.values()))

    def qualities(self, moment_arms: np.ndarray, max_tensions_n: np.ndarray) -> dict[str, float]:
        """Quality (N) of each grasp; 0 where the tendons cannot push in every direction."""
        F = np.asarray(max_tensions_n, dtype=float)
        R, Fs = [], []
        for model in self.models.values():
            n = len(model.geometry)
            R.append(lossy_moment_arms(moment_arms, n, self.losses))
            Fs.append([F] * n)
        # failed: a rank-deficient force map, a flat force set, no closure
        q = self.grasps.qualities(R, Fs, failed=0.0)
        return dict(zip(self.models, q))

    def __call__(self, moment_arms: np.ndarray, max_tensions_n: np.ndarray) -> float:
        return float(sum(self.qualities(moment_arms, max_tensions_n).values()))


def evaluate_design(
    study: Study, design: Design | None = None, losses: RigLosses | None = None
) -> dict[str, GraspEvaluation]:
    """Grasp evaluation of every grasp of the study for ``design`` (default: selected),
    as built on a rig with the measured ``losses`` when given."""
    design = design or study.selected
    out = {}
    for name, model in grasp_models(study, losses).items():
        n = len(model.geometry)
        R = lossy_moment_arms(design.moment_arms, n, losses, design.name)
        out[name] = model.evaluate(R, [design.max_tensions_n] * n)
    return out


def design_fitness(
    study: Study, design: Design | None = None, losses: RigLosses | None = None
) -> float:
    """Fitness of a design: the sum of its grasp qualities (seed paper Sec. 2.3)."""
    design = design or study.selected
    return float(sum(ev.quality for ev in evaluate_design(study, design, losses).values()))
