"""Parameters of the simulated rig (``config/sim.yaml``) as validated dataclasses.

Every motor/tendon/load-cell value applies to all tendons alike. Units are in the names.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from tendon_grasp_ros.common.config_loader import Section, load_yaml_mapping
from tendon_grasp_ros.common.paths import config_file

SIM_FILE = "sim.yaml"
FRICTION_MODELS = ("none", "uniform", "per_tendon", "per_pulley", "capstan")


@dataclass(frozen=True)
class MotorParams:
    """DC motor with a current-controlled driver (torque = k_t i), at the spool shaft."""

    torque_constant_nm_per_a: float = 0.06
    spool_radius_m: float = 0.006
    rotor_inertia_kg_m2: float = 2e-6
    viscous_damping_nm_s_per_rad: float = 1e-3
    current_time_constant_s: float = 0.0005
    overspeed_rad_per_s: float = 200.0


@dataclass(frozen=True)
class TendonParams:
    """Tendon elasticity: tension = max(0, k stretch + c stretch_rate)."""

    stiffness_n_per_m: float = 3000.0
    damping_n_s_per_m: float = 2.0


@dataclass(frozen=True)
class FrictionParams:
    """Loss of tension between the load cell and the joints (see ``hardware.sim.statics``).

    ``model``: ``none``; ``uniform`` (every joint sees ``transmission_efficiency`` x the
    tension); ``per_tendon`` (tendon ``name`` loses ``tendon_efficiencies[name]`` at every
    joint, the others ``transmission_efficiency``); ``per_pulley`` (``pulley_efficiency``
    per pulley passed) or ``capstan`` (the same count, each pulley a capstan of friction
    coefficient ``pulley_friction_coefficient`` over ``wrap_angle_deg``).
    """

    model: str = "uniform"
    transmission_efficiency: float = 0.7
    pulley_efficiency: float = 0.97
    base_pulleys: int = 2
    pulleys_per_joint: int = 1
    pulley_friction_coefficient: float = 0.005
    wrap_angle_deg: float = 180.0
    tendon_efficiencies: dict[str, float] = field(default_factory=dict)

    @property
    def per_pulley_efficiency(self) -> float:
        """The efficiency of one pulley: given (``per_pulley``) or exp(-mu theta)."""
        if self.model == "capstan":
            return math.exp(-self.pulley_friction_coefficient * math.radians(self.wrap_angle_deg))
        return self.pulley_efficiency


@dataclass(frozen=True)
class LoadCellParams:
    """Load cell (motor side): reading = quantize(gain tension + offset + noise).

    Each channel's calibration error is drawn once from the seed: gain
    ``1 + N(0, gain_error_std)``, offset ``offset_n + N(0, offset_error_std_n)``.
    """

    noise_std_n: float = 0.01
    offset_n: float = 0.0
    resolution_n: float = 0.002
    gain_error_std: float = 0.0
    offset_error_std_n: float = 0.0


@dataclass(frozen=True)
class MountingParams:
    """How the fingers and the JR3 sit on the rig, fixed for one mounting.

    Each finger's ball seats ``contact_offsets_m[k]`` away from its designed contact point
    (object frame, m); when that list is empty, each offset is drawn per axis from
    N(0, ``contact_offset_std_m``) with the seed and the finger's design and placement (so
    every test of a campaign is a mounting of its own, the same on every rerun). The JR3
    frame is the object frame turned by ``jr3_rotation_deg`` (roll, pitch, yaw about the
    fixed x, y, z axes) with its origin at ``jr3_offset_m`` (object frame, m).
    """

    contact_offset_std_m: float = 0.0
    contact_offsets_m: tuple[tuple[float, float, float], ...] = ()
    jr3_rotation_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    jr3_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Jr3SimParams:
    """Simulated JR3: full scales, noise, built-in bias and the default filter stage."""

    force_full_scale_n: tuple[float, float, float] = (100.0, 100.0, 200.0)
    torque_full_scale_nm: tuple[float, float, float] = (5.0, 5.0, 5.0)
    force_noise_std_n: float = 0.02
    torque_noise_std_nm: float = 0.0005
    force_bias_n: tuple[float, float, float] = (0.0, 0.0, 0.0)
    torque_bias_nm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    near_saturation_fraction: float = 0.9
    filter_stage: int = 0


@dataclass(frozen=True)
class FirmwareParams:
    """Simulated motor-driver firmware: telemetry rate, heartbeat watchdog (0: off), and
    whether a frozen load cell is flagged (``LoadCellStale``)."""

    telemetry_rate_hz: float = 200.0
    heartbeat_timeout_s: float = 0.5
    flag_stale_load_cell: bool = True


@dataclass(frozen=True)
class SimConfig:
    """All simulator parameters."""

    physics_rate_hz: float = 1000.0
    seed: int = 0
    motor: MotorParams = field(default_factory=MotorParams)
    tendon: TendonParams = field(default_factory=TendonParams)
    friction: FrictionParams = field(default_factory=FrictionParams)
    load_cell: LoadCellParams = field(default_factory=LoadCellParams)
    mounting: MountingParams = field(default_factory=MountingParams)
    jr3: Jr3SimParams = field(default_factory=Jr3SimParams)
    firmware: FirmwareParams = field(default_factory=FirmwareParams)

    @property
    def dt_s(self) -> float:
        """Physics step (s)."""
        return 1.0 / self.physics_rate_hz


def load_sim_config(path: Path | str | None = None) -> SimConfig:
    """Load and validate ``sim.yaml`` (default: the package's ``config/sim.yaml``).

    Raises
    ------
    ConfigError
        Naming the file, the key, the problem and what is expected.
    """
    path = Path(path) if path is not None else config_file(SIM_FILE)
    return sim_config_from_mapping(load_yaml_mapping(path), str(path))


def rig_record(sim: SimConfig) -> dict:
    """What a run records of the simulated rig it ran on (the trial config's ``extra.rig``):
    the seed and a digest of every value of ``sim``. Two runs of one record ran on one rig
    mounted alike: the same JR3 mounting and load cells, and per design and grasp the same
    seating (:func:`~tendon_grasp_ros.hardware.sim.statics.contact_offsets`), which is what
    ``tendon-grasp calibrate --joint`` asks of the runs it fits together."""
    text = json.dumps(dataclasses.asdict(sim), sort_keys=True, default=list)
    return {
        "simulated": True,
        "seed": int(sim.seed),
        "config_sha256": hashlib.sha256(text.encode()).hexdigest(),
    }


def sim_config_from_mapping(data: dict, file: str) -> SimConfig:
    """Validate a parsed ``sim.yaml`` mapping.

    Every key is read with its range (documented next to the value in ``config/sim.yaml``);
    a key no reader knows is refused, naming the closest known one.
    """
    top = Section(data, file)
    pos = {"minimum": 0.0, "exclusive_minimum": True}
    m = top.section("motor")
    motor = MotorParams(
        torque_constant_nm_per_a=m.number(
            "torque_constant_nm_per_a", **pos, maximum=10.0, unit="N m/A"
        ),
        spool_radius_m=m.number("spool_radius_m", minimum=0.0005, maximum=0.1, unit="m"),
        rotor_inertia_kg_m2=m.number("rotor_inertia_kg_m2", **pos, maximum=0.01, unit="kg m^2"),
        viscous_damping_nm_s_per_rad=m.number(
            "viscous_damping_nm_s_per_rad", minimum=0.0, maximum=1.0, unit="N m s/rad"
        ),
        current_time_constant_s=m.number(
            "current_time_constant_s", minimum=0.0, maximum=0.1, unit="s"
        ),
        overspeed_rad_per_s=m.number("overspeed_rad_per_s", **pos, maximum=10_000.0, unit="rad/s"),
    )
    m.done()
    t = top.section("tendon")
    tendon = TendonParams(
        stiffness_n_per_m=t.number("stiffness_n_per_m", **pos, maximum=1e6, unit="N/m"),
        damping_n_s_per_m=t.number("damping_n_s_per_m", minimum=0.0, maximum=1000.0, unit="N s/m"),
    )
    t.done()
    f = top.section("friction")
    friction = FrictionParams(
        model=f.string("model", choices=FRICTION_MODELS),
        transmission_efficiency=f.number("transmission_efficiency", 0.7, **pos, maximum=1.0),
        pulley_efficiency=f.number("pulley_efficiency", 0.97, **pos, maximum=1.0),
        base_pulleys=f.integer("base_pulleys", 0, minimum=0, maximum=50),
        pulleys_per_joint=f.integer("pulleys_per_joint", 1, minimum=1, maximum=10),
        pulley_friction_coefficient=f.number(
            "pulley_friction_coefficient", 0.005, minimum=0.0, maximum=0.5
        ),
        wrap_angle_deg=f.number("wrap_angle_deg", 180.0, minimum=0.0, maximum=720.0, unit="deg"),
        tendon_efficiencies=_efficiencies(f.section("tendon_efficiencies", {})),
    )
    f.done()
    lc = top.section("load_cell")
    load_cell = LoadCellParams(
        noise_std_n=lc.number("noise_std_n", minimum=0.0, maximum=10.0, unit="N"),
        offset_n=lc.number("offset_n", 0.0, minimum=-100.0, maximum=100.0, unit="N"),
        resolution_n=lc.number("resolution_n", minimum=0.0, maximum=1.0, unit="N"),
        gain_error_std=lc.number("gain_error_std", 0.0, minimum=0.0, maximum=0.2),
        offset_error_std_n=lc.number(
            "offset_error_std_n", 0.0, minimum=0.0, maximum=5.0, unit="N"
        ),
    )
    lc.done()
    mt = top.section("mounting", {})
    mounting = MountingParams(
        contact_offset_std_m=mt.number(
            "contact_offset_std_m", 0.0, minimum=0.0, maximum=0.005, unit="m"
        ),
        contact_offsets_m=_offsets(mt, "contact_offsets_m"),
        jr3_rotation_deg=mt.vector(  # type: ignore[arg-type]
            "jr3_rotation_deg", 3, [0.0, 0.0, 0.0], minimum=-5.0, maximum=5.0, unit="deg"
        ),
        jr3_offset_m=mt.vector(  # type: ignore[arg-type]
            "jr3_offset_m", 3, [0.0, 0.0, 0.0], minimum=-0.01, maximum=0.01, unit="m"
        ),
    )
    mt.done()
    j = top.section("jr3")
    force_fs = j.vector("force_full_scale_n", 3, **pos, maximum=10_000.0, unit="N")
    torque_fs = j.vector("torque_full_scale_nm", 3, **pos, maximum=1000.0, unit="N m")
    jr3 = Jr3SimParams(
        force_full_scale_n=force_fs,
        torque_full_scale_nm=torque_fs,
        force_noise_std_n=j.number("force_noise_std_n", minimum=0.0, maximum=100.0, unit="N"),
        torque_noise_std_nm=j.number("torque_noise_std_nm", minimum=0.0, maximum=10.0, unit="N m"),
        force_bias_n=_bias(j, "force_bias_n", force_fs, "N"),
        torque_bias_nm=_bias(j, "torque_bias_nm", torque_fs, "N m"),
        near_saturation_fraction=j.number("near_saturation_fraction", 0.9, **pos, maximum=1.0),
        filter_stage=j.integer("filter_stage", 0, minimum=0, maximum=6),
    )
    j.done()
    fw = top.section("firmware")
    firmware = FirmwareParams(
        telemetry_rate_hz=fw.number("telemetry_rate_hz", minimum=1.0, maximum=10_000.0, unit="Hz"),
        heartbeat_timeout_s=fw.number("heartbeat_timeout_s", minimum=0.0, maximum=60.0, unit="s"),
        flag_stale_load_cell=fw.boolean("flag_stale_load_cell", True),
    )
    fw.done()
    rate = top.number("physics_rate_hz", minimum=100.0, maximum=100_000.0, unit="Hz")
    if firmware.telemetry_rate_hz > rate:
        raise fw.error(
            "telemetry_rate_hz",
            f"{firmware.telemetry_rate_hz} Hz exceeds physics_rate_hz ({rate} Hz)",
            "a telemetry rate at most the physics rate",
        )
    seed = top.integer("seed", 0, minimum=0, maximum=2**32 - 1)
    top.done()
    return SimConfig(rate, seed, motor, tendon, friction, load_cell, mounting, jr3, firmware)


def _efficiencies(sec: Section) -> dict[str, float]:
    """``tendon_efficiencies``: tendon name -> efficiency in (0, 1]."""
    out = {
        str(name): sec.number(name, minimum=0.0, exclusive_minimum=True, maximum=1.0)
        for name in list(sec.data)
    }
    sec.done()
    return out


def _offsets(sec: Section, name: str) -> tuple[tuple[float, float, float], ...]:
    """A list of 3-vectors (m), one per finger in the grasp's order, each axis within 5 mm."""
    what = "a list of [x, y, z] offsets (m), one per finger in the grasp's order"
    value = sec.raw(name, [], what)
    if not isinstance(value, list):
        raise sec.error(name, f"expected {what}, got {value!r}")
    out = []
    for i, row in enumerate(value):
        if not isinstance(row, list) or len(row) != 3:
            raise sec.error(f"{name}[{i}]", f"expected 3 numbers [x, y, z] (m), got {row!r}")
        each = "a finite number in [-0.005, 0.005] m"
        out.append(
            tuple(
                sec.check_number(f"{name}[{i}][{j}]", v, each, -0.005, 0.005)
                for j, v in enumerate(row)
            )
        )
    return tuple(out)  # type: ignore[return-value]


def _bias(
    sec: Section, name: str, full_scale: tuple[float, ...], unit: str
) -> tuple[float, float, float]:
    """A bias vector, each axis within that axis' full scale."""
    bias = sec.vector(name, 3, unit=unit)
    for i, (b, fs) in enumerate(zip(bias, full_scale)):
        if abs(b) > fs:
            raise sec.error(
                f"{name}[{i}]",
                f"expected a bias within the full scale of its axis ({fs:g} {unit}), got {b:g}",
            )
    return bias  # type: ignore[return-value]
