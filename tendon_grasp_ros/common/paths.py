"""Where the package's data files are: the `config/` directory of YAML and DBC files, and the
Foxglove layout."""

from __future__ import annotations

import os
import sys
from pathlib import Path

PACKAGE = "tendon_grasp_ros"


def config_dir() -> Path:
    """The package's `config/` directory.

    Looked up, in order: ``$TENDON_GRASP_CONFIG_DIR``; the source tree next to the package
    (a checkout or an editable install); the ament share directory (``colcon build`` or a pip
    install, both of which put `config/` under ``share/tendon_grasp_ros``).
    """
    env = os.environ.get("TENDON_GRASP_CONFIG_DIR")
    candidates = [Path(env)] if env else []
    candidates.append(Path(__file__).resolve().parents[2] / "config")
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory(PACKAGE)) / "config")
    except Exception:
        pass
    candidates.append(Path(sys.prefix) / "share" / PACKAGE / "config")
    for path in candidates:
        if (path / "study.yaml").is_file():
            return path
    raise FileNotFoundError(
        "cannot find the tendon_grasp_ros config directory (looked in "
        + ", ".join(str(p) for p in candidates)
        + "); reinstall the package or set TENDON_GRASP_CONFIG_DIR"
    )


def config_file(name: str | Path) -> Path:
    """Path of ``name`` inside :func:`config_dir`; absolute paths are returned unchanged."""
    path = Path(name)
    return path if path.is_absolute() else config_dir() / path


#: The Foxglove / Lichtblick layout of a trial, under the package's `foxglove/` directory.
LAYOUT_NAME = "grasp_trial_layout.json"


def foxglove_layout() -> Path:
    """The trial's Foxglove layout file (``foxglove/grasp_trial_layout.json``): in the source
    tree next to the package, else in the share directory (``share/tendon_grasp_ros/foxglove``,
    where ``colcon build`` and pip put it)."""
    candidates = [Path(__file__).resolve().parents[2] / "foxglove"]
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory(PACKAGE)) / "foxglove")
    except Exception:
        pass
    candidates.append(Path(sys.prefix) / "share" / PACKAGE / "foxglove")
    for path in candidates:
        if (path / LAYOUT_NAME).is_file():
            return path / LAYOUT_NAME
    raise FileNotFoundError(
        f"cannot find {LAYOUT_NAME} (looked in {', '.join(str(p) for p in candidates)});"
        " reinstall the package"
    )
