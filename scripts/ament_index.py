"""Register this package in a venv's ament index, as a colcon install would, so the ROS 2
tools find it on the pip route: ``ros2 pkg prefix tendon_grasp_ros`` (the marker under
``share/ament_index/resource_index/packages``), ``ros2 run tendon_grasp_ros <node>`` and
``ros2 pkg executables`` (one wrapper per console script in ``lib/tendon_grasp_ros``), and
the package's ``share`` directory (``package.xml``, ``config/``, and ``launch/`` for
``ros2 launch tendon_grasp_ros <file>.launch.py``). Idempotent.

Usage: python scripts/ament_index.py [PREFIX]   (default: this interpreter's prefix)
"""

from __future__ import annotations

import shutil
import sys
from importlib.metadata import distribution
from pathlib import Path

PACKAGE = "tendon_grasp_ros"


def register(prefix: Path, source: Path) -> list[str]:
    """Write the marker, the share directory and the executables; returns their names."""
    marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.write_text("")
    share = prefix / "share" / PACKAGE
    share.mkdir(parents=True, exist_ok=True)
    shutil.copy2(source / "package.xml", share / "package.xml")
    config = share / "config"
    _remove(config)
    config.symlink_to(source / "config", target_is_directory=True)
    # ros2 launch looks for the file with os.walk, which does not enter a linked folder:
    # a folder of links to the files, as colcon's --symlink-install makes
    launch = share / "launch"
    _remove(launch)
    launch.mkdir()
    for file in sorted((source / "launch").glob("*.launch.py")):
        (launch / file.name).symlink_to(file)
    lib = prefix / "lib" / PACKAGE
    lib.mkdir(parents=True, exist_ok=True)
    scripts = sorted(
        ep.name for ep in distribution(PACKAGE).entry_points if ep.group == "console_scripts"
    )
    for name in scripts:
        target = prefix / "bin" / name
        if not target.exists():
            raise SystemExit(f"ament_index: {target} is missing; install the package first")
        exe = lib / name
        exe.write_text(f'#!/bin/sh\nexec "{target}" "$@"\n')
        exe.chmod(0o755)
    return scripts


def _remove(path: Path) -> None:
    if path.is_symlink() or path.is_file():
        path.unlink()
    elif path.is_dir():
        shutil.rmtree(path)


def main() -> None:
    prefix = Path(sys.argv[1] if len(sys.argv) > 1 else sys.prefix).resolve()
    source = Path(__file__).resolve().parents[1]
    names = register(prefix, source)
    print(f"ament_index: {PACKAGE} registered in {prefix} ({len(names)} executables)")


if __name__ == "__main__":
    main()
