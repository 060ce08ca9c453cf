"""The package's one exception family (``common/errors.py``): every exception class the
package defines derives from ``TendonGraspError``, the tree its docstring draws is the
classes' own, and the old names are the same classes."""

from __future__ import annotations

import builtins
import importlib
import inspect
import re
from pathlib import Path

import pytest

from tendon_grasp_ros.common import errors
from tendon_grasp_ros.common.errors import TendonGraspError

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "tendon_grasp_ros"


def package_modules() -> list[str]:
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out.append(".".join(parts))
    return out


def defined_exceptions() -> dict[str, type]:
    """``module.Class`` -> class, for every exception class a module of the package
    defines (imported, not started: no ROS process)."""
    found = {}
    for name in package_modules():
        try:
            module = importlib.import_module(name)
        except ImportError as err:  # an optional extra (foxglove-sdk) not installed
            if (err.name or "").startswith("tendon_grasp_ros"):
                raise
            continue
        for obj in vars(module).values():
            if (
                inspect.isclass(obj)
                and issubclass(obj, BaseException)
                and obj.__module__ == module.__name__
            ):
                found[f"{name}.{obj.__qualname__}"] = obj
    return found


def test_every_exception_of_the_package_is_a_tendon_grasp_error():
    found = defined_exceptions()
    assert "tendon_grasp_ros.common.errors.ConfigError" in found  # the reading itself
    assert "tendon_grasp_ros.nodes.params_check._Refused" in found
    outside = sorted(name for name, cls in found.items() if not issubclass(cls, TendonGraspError))
    assert not outside, (
        f"exception classes outside the family (derive from TendonGraspError): {outside}"
    )


def drawn_tree() -> dict[str, tuple[str | None, tuple[str, ...]]]:
    """The tree of the module's docstring: class -> (its parent, the built-in bases named)."""
    tree: dict[str, tuple[str | None, tuple[str, ...]]] = {}
    stack: list[tuple[int, str]] = []
    for line in errors.__doc__.splitlines():
        m = re.match(r"^(\s*(?:[│ ]   )*)(?:[├└]── )?([A-Z]\w+)(?: \(([\w, ]+)\))?(?:\s|$)", line)
        if not m or ("──" not in line and m.group(2) != "TendonGraspError"):
            continue
        depth = len(m.group(1)) // 4 + (1 if "──" in line else 0)
        while stack and stack[-1][0] >= depth:
            stack.pop()
        builtin = tuple(b.strip() for b in (m.group(3) or "").split(",") if b.strip())
        tree[m.group(2)] = (stack[-1][1] if stack else None, builtin)
        stack.append((depth, m.group(2)))
    return tree


def test_the_drawn_tree_is_the_classes_own():
    tree = drawn_tree()
    public = {n for n in errors.__all__}
    assert set(tree) == public, set(tree) ^ public
    for name, (parent, builtin) in tree.items():
        cls = getattr(errors, name)
        family = [b.__name__ for b in cls.__bases__ if b.__module__ == errors.__name__]
        assert family == ([parent] if parent else []), (name, family, parent)
        others = tuple(b.__name__ for b in cls.__bases__ if b.__module__ != errors.__name__)
        assert others == (builtin or (("Exception",) if parent is None else ())), (name, others)
        for b in builtin:
            assert issubclass(cls, getattr(builtins, b)), (name, b)


@pytest.mark.parametrize(
    ("module", "name"),
    [
        ("tendon_grasp_ros.common.config_loader", "ConfigError"),
        ("tendon_grasp_ros.hardware", "ConfigError"),
        ("tendon_grasp_ros.hardware", "DriverError"),
        ("tendon_grasp_ros.hardware", "DriverFaultError"),
        ("tendon_grasp_ros.hardware", "DriverIOError"),
        ("tendon_grasp_ros.hardware", "DriverTimeoutError"),
        ("tendon_grasp_ros.control.pi", "PiConfigError"),
        ("tendon_grasp_ros.control", "SetpointRefused"),
        ("tendon_grasp_ros.analysis.calibration", "CalibrationError"),
        ("tendon_grasp_ros.experiment.request", "TrialFailed"),
    ],
)
def test_the_old_names_are_the_family_s_classes(module, name):
    assert getattr(importlib.import_module(module), name) is getattr(errors, name)


def test_an_error_keeps_its_built_in_kind_and_its_fields():
    err = errors.ConfigError("rig.yaml", "motor.rate_hz", "is 0", "a rate > 0")
    assert isinstance(err, ValueError) and isinstance(err, TendonGraspError)
    assert str(err) == "rig.yaml: key 'motor.rate_hz': is 0; expected a rate > 0"
    assert (err.file, err.key, err.problem, err.expected) == (
        "rig.yaml", "motor.rate_hz", "is 0", "a rate > 0"
    )  # fmt: skip
    assert isinstance(errors.DriverTimeoutError("late"), TimeoutError)
    assert errors.SetpointRefused("not yours", late=True).late is True
    with pytest.raises(TendonGraspError):
        raise errors.TrialFailed("the rig ended")
