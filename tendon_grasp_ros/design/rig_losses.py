"""A rig's measured losses (``tendon-grasp calibrate --out``), given back to the theory.

The file holds what a calibration learnt from recorded runs:

* ``tendon_efficiencies``: per design, each tendon's transmission efficiency (load-cell
  tension to the tension at the joints) by tendon name (``f1_t1`` ...);
* ``base_efficiency`` and ``per_joint_efficiency``: the efficiency of a tendon as a function
  of how many joints it wraps, :math:`e = e_0\\, e_j^{w - 1}`, fitted to all the tendons
  above, for designs that were not calibrated (every joint a tendon wraps adds its pulleys);
* ``contact_offsets_m``: per grasp, each finger's contact offset (m, object frame; it
  includes the JR3 origin's offset, which point contacts cannot tell apart);
* ``jr3_rotation_deg``: the sensor's rotation against the object frame (it changes no
  quality; kept for the record).

With it, a design's moment arms become :math:`R\\,\\mathrm{diag}(e)` and its contact points
move by the offsets, so ``quality``, ``reproduce`` and the theory node predict what this rig
will measure.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from tendon_grasp_ros.common.config_loader import Section, load_yaml_mapping

LOSSES_FORMAT = "tendon_grasp_ros/rig_losses/1"


@dataclass(frozen=True)
class RigLosses:
    """Measured losses of a rig (see the module docstring)."""

    base_efficiency: float = 1.0
    per_joint_efficiency: float = 1.0
    tendon_efficiencies: dict[str, dict[str, float]] = field(default_factory=dict)
    contact_offsets_m: dict[str, list[tuple[float, float, float]]] = field(default_factory=dict)
    jr3_rotation_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    runs: tuple[str, ...] = ()
    source: str = ""

    def efficiencies(
        self, design: str | None, moment_arms: np.ndarray, finger_index: int
    ) -> np.ndarray:
        """Each tendon's efficiency (n,) for finger ``finger_index`` (0-based) of ``design``:
        the calibrated value where the file has it, else the wraps model."""
        R = np.asarray(moment_arms)
        wraps = np.count_nonzero(R, axis=0)
        model = self.base_efficiency * self.per_joint_efficiency ** np.maximum(wraps - 1, 0)
        given = self.tendon_efficiencies.get(design or "", {})
        names = [f"f{finger_index + 1}_t{j + 1}" for j in range(R.shape[1])]
        return np.array([given.get(n, m) for n, m in zip(names, model)], dtype=float)

    def offsets(self, grasp: str, fingers: int) -> list[np.ndarray]:
        """Each finger's contact offset (m) in ``grasp``; zero where none was calibrated."""
        given = self.contact_offsets_m.get(grasp)
        if not given:
            return [np.zeros(3) for _ in range(fingers)]
        if len(given) != fingers:
            raise ValueError(
                f"{self.source}: contact_offsets_m.{grasp} has {len(given)} offsets for a"
                f" grasp of {fingers} fingers; calibrate again from a run of this grasp"
            )
        return [np.asarray(g, dtype=float) for g in given]

    def to_yaml(self) -> str:
        data = {
            "format": LOSSES_FORMAT,
            "runs": list(self.runs),
            "base_efficiency": float(self.base_efficiency),
            "per_joint_efficiency": float(self.per_joint_efficiency),
            "tendon_efficiencies": {
                d: {n: float(e) for n, e in v.items()} for d, v in self.tendon_efficiencies.items()
            },
            "contact_offsets_m": {
                g: [[float(x) for x in row] for row in rows]
                for g, rows in self.contact_offsets_m.items()
            },
            "jr3_rotation_deg": [float(x) for x in self.jr3_rotation_deg],
        }
        head = (
            "# Losses of the rig measured by `tendon-grasp calibrate` from the runs listed;\n"
            "# give this file to `quality --losses`, `reproduce --losses` or the theory\n"
            "# node's losses_file parameter.\n"
        )
        return head + yaml.safe_dump(data, sort_keys=False)


def load_losses(path: str | Path) -> RigLosses:
    """Read and check a losses file.

    Raises
    ------
    ConfigError
        Naming the file, the key, the value and what is expected.
    """
    file = str(path)
    top = Section(load_yaml_mapping(path), file)
    fmt = top.string("format")
    if fmt != LOSSES_FORMAT:
        raise top.error("format", f"is {fmt!r}", f"{LOSSES_FORMAT!r} (a file of calibrate)")
    eff = {"minimum": 0.0, "exclusive_minimum": True, "maximum": 1.5}
    runs = top.raw("runs", [])
    if not isinstance(runs, list) or not all(isinstance(r, str) for r in runs):
        raise top.error("runs", f"expected a list of run paths, got {runs!r}")
    tendons = {}
    te = top.section("tendon_efficiencies", {})
    for design in list(te.data):
        sec = te.section(design)
        tendons[str(design)] = {str(n): sec.number(n, **eff) for n in list(sec.data)}
        sec.done()
    te.done()
    offsets = {}
    co = top.section("contact_offsets_m", {})
    for grasp in list(co.data):
        rows = co.raw(grasp)
        if not isinstance(rows, list) or not rows:
            raise co.error(grasp, f"expected a list of [x, y, z] (m), got {rows!r}")
        out = []
        for i, row in enumerate(rows):
            if not isinstance(row, list) or len(row) != 3:
                raise co.error(f"{grasp}[{i}]", f"expected [x, y, z] (m), got {row!r}")
            out.append(
                tuple(
                    co.check_number(
                        f"{grasp}[{i}][{j}]", v, "a finite number in [-0.02, 0.02] m", -0.02, 0.02
                    )
                    for j, v in enumerate(row)
                )
            )
        offsets[str(grasp)] = out
    co.done()
    losses = RigLosses(
        base_efficiency=top.number("base_efficiency", **eff),
        per_joint_efficiency=top.number("per_joint_efficiency", **eff),
        tendon_efficiencies=tendons,
        contact_offsets_m=offsets,
        jr3_rotation_deg=top.vector(  # type: ignore[arg-type]
            "jr3_rotation_deg", 3, [0.0, 0.0, 0.0], minimum=-10.0, maximum=10.0, unit="deg"
        ),
        runs=tuple(runs),
        source=file,
    )
    top.done()
    return losses
