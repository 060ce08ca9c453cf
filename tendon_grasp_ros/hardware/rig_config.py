"""The rig configuration (``config/rig.yaml``) as validated dataclasses."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from tendon_grasp_ros.common.config_loader import Section, load_yaml_mapping
from tendon_grasp_ros.common.errors import ConfigError
from tendon_grasp_ros.common.paths import config_file

RIG_FILE = "rig.yaml"
BUS_INTERFACES = ("socketcan", "virtual", "pcan", "kvaser", "slcan", "vector", "gs_usb")

#: Physical maximum of ``limits.tension_ceiling_n`` (N): the load cells (Interface SML-25)
#: measure up to 25 lbf = 111 N; above 100 N the loop would control on readings at the end
#: of the cells' range, or past it.
PHYSICAL_MAX_TENSION_N = 100.0
#: Physical maximum of ``limits.current_limit_a`` (A): the motor drivers' peak current, also
#: the range of the DBC's ``CurrentSetpoint`` signal (+-10 A).
PHYSICAL_MAX_CURRENT_A = 10.0


@dataclass(frozen=True)
class RigLimits:
    """The rig's absolute limits (``rig.yaml`` ``limits``); no parameter may exceed them.

    ``tension_ceiling_n``: the most any tendon may be asked to carry (N), the bound of every
    set-point ceiling. ``current_limit_a``: the drivers' absolute current limit (A), the bound
    of the controller's output and of the driver's operating limit
    ``motor.current_limit_a``. ``drivers_can_push``: whether a negative current command is
    meaningful (a tendon cannot push: false on this rig). Both numbers must be finite, > 0 and
    at most :data:`PHYSICAL_MAX_TENSION_N` / :data:`PHYSICAL_MAX_CURRENT_A`; a violation is a
    :class:`ConfigError` naming ``source``.
    """

    tension_ceiling_n: float = 30.0
    current_limit_a: float = 3.0
    drivers_can_push: bool = False
    source: str = field(default="<defaults>", compare=False)

    def __post_init__(self) -> None:
        for name, value, maximum, unit, why in (
            ("tension_ceiling_n", self.tension_ceiling_n, PHYSICAL_MAX_TENSION_N, "N",
             "range of the SML-25 load cells, 111 N"),
            ("current_limit_a", self.current_limit_a, PHYSICAL_MAX_CURRENT_A, "A",
             "peak current of the motor drivers"),
        ):  # fmt: skip
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(
                    self.source, f"limits.{name}", f"expected a number, got {value!r}"
                )
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(
                    self.source, f"limits.{name}", f"expected a finite number > 0, got {value}"
                )
            if value > maximum:
                raise ConfigError(
                    self.source,
                    f"limits.{name}",
                    f"{value} {unit} is above the physical maximum {maximum} {unit} ({why})",
                )
        if not isinstance(self.drivers_can_push, bool):
            raise ConfigError(
                self.source,
                "limits.drivers_can_push",
                f"expected true or false, got {self.drivers_can_push!r}",
            )

    @property
    def output_min_a(self) -> float:
        """The lowest current command allowed (A): 0 unless the drivers can push."""
        return -self.current_limit_a if self.drivers_can_push else 0.0


@dataclass(frozen=True)
class BusConfig:
    """python-can bus: ``interface`` (socketcan on the rig), ``channel`` and ``bitrate_bps``."""

    interface: str = "socketcan"
    channel: str = "can0"
    bitrate_bps: int = 1_000_000


@dataclass(frozen=True)
class MotorSafetyConfig:
    """Command limits, heartbeat, and the telemetry checks that trip the motor array.

    ``current_limit_a`` is the driver's operating limit (A): a larger command is refused; it
    is at most the rig's absolute :attr:`RigLimits.current_limit_a`. A check set to 0 is
    disabled. ``frozen_load_cell_frames``: a tension reading that stays
    bit-identical for that many frames while the measured motor current moves by more than
    ``frozen_load_cell_current_change_a`` is a frozen load cell. ``broken_tendon_*``: tension
    below ``broken_tendon_tension_n`` while the motor current exceeds
    ``broken_tendon_current_a`` for that many frames is a broken or slipped tendon; a tendon
    that read at least ``broken_tendon_taut_n`` just before it went slack (a taut tendon does
    not lose its tension within a frame or two unless it breaks) trips after
    ``broken_tendon_sudden_frames`` such frames. ``telemetry_skew_s``: a channel whose latest
    frame is older than the newest frame of the bus by more than this (on the frames' bus
    timestamps, so a host that reads its socket late sees no skew) has gone silent while the
    others report.
    """

    current_limit_a: float = 3.0
    heartbeat_period_s: float = 0.02
    telemetry_timeout_s: float = 0.1
    telemetry_skew_s: float = 0.012
    max_consecutive_lost_frames: int = 5
    frozen_load_cell_frames: int = 10
    frozen_load_cell_current_change_a: float = 0.1
    broken_tendon_tension_n: float = 0.2
    broken_tendon_current_a: float = 0.3
    broken_tendon_frames: int = 20
    broken_tendon_taut_n: float = 1.0
    broken_tendon_sudden_frames: int = 2


@dataclass(frozen=True)
class Jr3Config:
    """The JR3 receiver: device node, sensor index on the card, filter stage and units.

    ``force_unit_n`` / ``torque_unit_nm``: the SI value of one unit of the integer full scales
    the driver reports (metric JR3 sensors: N and dN·m, i.e. 1.0 and 0.1).
    ``ioctl_commands_per_sensor``: 10 in the original jr3pci driver (reset, 7 filters, zero
    offsets, get full scales), 11 in versions that add set full scales.
    """

    device: str = "/dev/jr3"
    sensor_index: int = 0
    filter_stage: int = 2
    force_unit_n: float = 1.0
    torque_unit_nm: float = 0.1
    ioctl_commands_per_sensor: int = 10
    near_saturation_fraction: float = 0.9
    tare_samples: int = 50


@dataclass(frozen=True)
class RigConfig:
    """Everything the hardware drivers need: bus, DBC, channel map, safety, JR3.

    ``channels`` maps tendon name -> motor channel, in the order tensions are reported.
    ``sim_bus_channel`` is the python-can virtual channel the simulated rig listens on.
    ``limits`` are the rig's absolute limits; ``motor.current_limit_a`` must stay within
    them, however the configuration is built (checked on every construction and replace).
    """

    bus: BusConfig = field(default_factory=BusConfig)
    dbc_path: Path = field(default_factory=lambda: config_file("tendon_rig.dbc"))
    channels: dict[str, int] = field(default_factory=dict)
    motor: MotorSafetyConfig = field(default_factory=MotorSafetyConfig)
    jr3: Jr3Config = field(default_factory=Jr3Config)
    sim_bus_channel: str = "tendon_rig_sim"
    source: str = "<defaults>"
    limits: RigLimits = field(default_factory=RigLimits)

    def __post_init__(self) -> None:
        op = self.motor.current_limit_a
        if not (math.isfinite(op) and 0 < op <= self.limits.current_limit_a):
            raise ConfigError(
                self.source,
                "motor.current_limit_a",
                f"expected a finite number > 0 and <= limits.current_limit_a "
                f"({self.limits.current_limit_a} A), got {op}",
            )

    @property
    def tendon_names(self) -> tuple[str, ...]:
        """Tendon names in channel-map order."""
        return tuple(self.channels)


def load_rig_config(path: Path | str | None = None) -> RigConfig:
    """Load and validate ``rig.yaml`` (default: the package's ``config/rig.yaml``).

    Raises
    ------
    ConfigError
        Naming the file, the key, the problem and what is expected.
    """
    path = Path(path) if path is not None else config_file(RIG_FILE)
    return rig_config_from_mapping(load_yaml_mapping(path), str(path), path.parent)


def rig_config_from_mapping(data: dict, file: str, base_dir: Path) -> RigConfig:
    """Validate a parsed rig mapping; relative paths resolve against ``base_dir``.

    Every key is read with its range (documented next to the value in ``config/rig.yaml``);
    a key no reader knows is refused, naming the closest known one.
    """
    top = Section(data, file)
    b = top.section("bus")
    bus = BusConfig(
        interface=b.string("interface", choices=BUS_INTERFACES),
        channel=b.string("channel"),
        bitrate_bps=b.integer("bitrate_bps", 1_000_000, minimum=10_000, maximum=8_000_000),
    )
    b.done()
    dbc = Path(top.string("dbc_file"))
    dbc = dbc if dbc.is_absolute() else base_dir / dbc
    if not dbc.is_file():
        raise top.error("dbc_file", f"file {dbc} does not exist", "the path of the DBC file")
    ch = top.section("channels")
    channels: dict[str, int] = {}
    for name in ch.data:
        if not isinstance(name, str):
            raise ch.error(str(name), "is not a name", "tendon names (strings) as keys")
        channels[name] = ch.integer(name, minimum=0, maximum=63)
    if not channels:
        raise top.error("channels", "is empty", "each tendon name mapped to a motor channel")
    dup = {c for c in channels.values() if list(channels.values()).count(c) > 1}
    if dup:
        raise top.error(
            "channels", f"channel(s) {sorted(dup)} used by several tendons", "one per tendon"
        )
    lim = top.section("limits")
    limits = RigLimits(
        tension_ceiling_n=lim.number("tension_ceiling_n"),
        current_limit_a=lim.number("current_limit_a"),
        drivers_can_push=lim.boolean("drivers_can_push"),
        source=file,
    )
    lim.done()
    m = top.section("motor")
    amps = dict(minimum=0.0, maximum=PHYSICAL_MAX_CURRENT_A, unit="A")
    frames = dict(minimum=0, maximum=10_000)
    motor = MotorSafetyConfig(
        current_limit_a=m.number(  # <= limits.current_limit_a: RigConfig checks it
            "current_limit_a", limits.current_limit_a, minimum=0.0, exclusive_minimum=True
        ),
        heartbeat_period_s=m.number("heartbeat_period_s", minimum=0.001, maximum=1.0, unit="s"),
        telemetry_timeout_s=m.number("telemetry_timeout_s", minimum=0.001, maximum=10.0, unit="s"),
        telemetry_skew_s=m.number("telemetry_skew_s", 0.012, minimum=0.0, maximum=10.0, unit="s"),
        max_consecutive_lost_frames=m.integer("max_consecutive_lost_frames", 5, **frames),
        frozen_load_cell_frames=m.integer("frozen_load_cell_frames", 10, **frames),
        frozen_load_cell_current_change_a=m.number(
            "frozen_load_cell_current_change_a", 0.1, **amps
        ),
        broken_tendon_tension_n=m.number(
            "broken_tendon_tension_n", 0.2, minimum=0.0, maximum=PHYSICAL_MAX_TENSION_N, unit="N"
        ),
        broken_tendon_current_a=m.number("broken_tendon_current_a", 0.3, **amps),
        broken_tendon_frames=m.integer("broken_tendon_frames", 20, **frames),
        broken_tendon_taut_n=m.number(
            "broken_tendon_taut_n", 1.0, minimum=0.0, maximum=PHYSICAL_MAX_TENSION_N, unit="N"
        ),
        broken_tendon_sudden_frames=m.integer("broken_tendon_sudden_frames", 2, **frames),
    )
    m.done()
    if motor.heartbeat_period_s >= motor.telemetry_timeout_s:
        raise m.error(
            "heartbeat_period_s",
            f"{motor.heartbeat_period_s} s is not shorter than telemetry_timeout_s "
            f"({motor.telemetry_timeout_s} s)",
            "a heartbeat period below the telemetry timeout",
        )
    j = top.section("jr3")
    unit = dict(minimum=0.0, maximum=100.0, exclusive_minimum=True)
    jr3 = Jr3Config(
        device=j.string("device"),
        sensor_index=j.integer("sensor_index", 0, minimum=0, maximum=3),
        filter_stage=j.integer("filter_stage", 2, minimum=0, maximum=6),
        force_unit_n=j.number("force_unit_n", 1.0, **unit, unit="N"),
        torque_unit_nm=j.number("torque_unit_nm", 0.1, **unit, unit="N m"),
        ioctl_commands_per_sensor=j.integer(
            "ioctl_commands_per_sensor", 10, minimum=10, maximum=11
        ),
        near_saturation_fraction=j.number(
            "near_saturation_fraction", 0.9, minimum=0.0, maximum=1.0, exclusive_minimum=True
        ),
        tare_samples=j.integer("tare_samples", 50, minimum=1, maximum=100_000),
    )
    j.done()
    sim = top.section("sim")
    sim_channel = sim.string("bus_channel")
    sim.done()
    top.done()
    return RigConfig(bus, dbc, channels, motor, jr3, sim_channel, file, limits)
