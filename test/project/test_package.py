"""The package itself: metadata, the ament index, configuration lookup and the command
line (its layering: test_layers.py)."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

import tendon_grasp_ros
from tendon_grasp_ros.cli import main
from tendon_grasp_ros.common.paths import config_dir

ROOT = Path(__file__).resolve().parents[2]
PKG = ROOT / "tendon_grasp_ros"


def test_versions_agree():
    """package.xml, setup.py, the package and the newest section of CHANGELOG.rst (the ROS
    changelog convention: ``X.Y.Z (YYYY-MM-DD)`` underlined, newest first) say one version."""
    xml = (ROOT / "package.xml").read_text()
    setup = (ROOT / "setup.py").read_text()
    assert re.search(r"<version>(.+?)</version>", xml).group(1) == tendon_grasp_ros.__version__
    assert f'version="{tendon_grasp_ros.__version__}"' in setup
    changelog = (ROOT / "CHANGELOG.rst").read_text()
    assert "Changelog for package tendon_grasp_ros" in changelog
    sections = re.findall(r"^(\d+\.\d+\.\d+) \((\d{4}-\d\d-\d\d)\)\n-+$", changelog, re.M)
    assert sections and sections[0][0] == tendon_grasp_ros.__version__, sections[:1]
    versions = [tuple(map(int, v.split("."))) for v, _ in sections]
    assert versions == sorted(versions, reverse=True), "newest first"
    dates = [d for _, d in sections]
    assert dates == sorted(dates, reverse=True), "newest first"


def test_the_license_is_the_one_package_xml_declares():
    """Apache-2.0, as package.xml and setup.py say, its full text installed with the package."""
    assert "<license>Apache-2.0</license>" in (ROOT / "package.xml").read_text()
    text = (ROOT / "LICENSE").read_text()
    assert "Apache License" in text and "Version 2.0, January 2004" in text
    assert "TERMS AND CONDITIONS FOR USE, REPRODUCTION, AND DISTRIBUTION" in text
    assert "END OF TERMS AND CONDITIONS" in text
    setup = (ROOT / "setup.py").read_text()
    assert 'license="Apache-2.0"' in setup and '"LICENSE"' in setup


def test_ament_layout():
    assert (ROOT / "resource" / "tendon_grasp_ros").is_file()
    cfg = (ROOT / "setup.cfg").read_text()
    assert "script_dir=$base/lib/tendon_grasp_ros" in cfg
    xml = (ROOT / "package.xml").read_text()
    assert '<package format="3">' in xml
    for dep in (
        "rclpy",
        "std_msgs",
        "geometry_msgs",
        "sensor_msgs",
        "visualization_msgs",
        "diagnostic_msgs",
        "std_srvs",
        "python3-numpy",
        "python3-scipy",
        "python3-can",
    ):
        assert f"<exec_depend>{dep}</exec_depend>" in xml


def test_config_dir_has_the_study():
    assert (config_dir() / "study.yaml").is_file()


def test_quality_json(capsys):
    assert main(["quality", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report) >= {"grasps", "fitness"}
    grasps = report["grasps"]
    assert set(grasps) == {"grasp_1", "grasp_2"}
    for g in grasps.values():
        assert g["dimension"] == 5
        assert g["quality"] > 0 and g["volume"] > 0 and g["vertices"] > 0
    assert report["fitness"] == pytest.approx(sum(g["quality"] for g in grasps.values()))


def test_quality_bad_config_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "study.yaml"
    bad.write_text("finger: missing.yaml\n")
    assert main(["quality", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "missing.yaml" in err and "Traceback" not in err


def test_console_entry_point_runs():
    out = subprocess.run(
        [sys.executable, "-m", "tendon_grasp_ros.cli", "quality"],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    ).stdout
    assert "fitness" in out and "grasp_1" in out


def test_no_code_reaches_outside_the_repository():
    """A user's clone has only the repository: no test, bench or module names an absolute
    path of a development machine or a folder beside the repository."""
    import re

    root = Path(__file__).resolve().parents[2]
    pattern = re.compile(r"""["'](/work/|/farm/|/home/|/root/)|\.\./shared""")
    offenders = []
    for folder in ("test", "bench", "tendon_grasp_ros", "scripts"):
        for path in sorted((root / folder).rglob("*")):
            if path.suffix in (".py", ".sh", ".yaml", ".cfg") and path.is_file():
                for k, line in enumerate(path.read_text().splitlines(), 1):
                    if pattern.search(line) and "pattern = re.compile" not in line:
                        offenders.append(f"{path.relative_to(root)}:{k}: {line.strip()}")
    assert offenders == []


def test_ament_index_finds_the_package_and_each_executable():
    """Where the package is installed (scripts/bootstrap.sh on the pip route, colcon on a ROS
    install), ``ros2 pkg prefix`` and ``ros2 run`` find it: the ament marker, and every
    console script as an executable in ``lib/tendon_grasp_ros``."""
    import os
    from importlib.metadata import distribution

    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    bootstrapped = (Path(sys.prefix) / ".tendon_grasp_installed").is_file()
    try:
        prefix = Path(get_package_prefix("tendon_grasp_ros"))
    except (PackageNotFoundError, OSError) as err:
        if bootstrapped:
            raise AssertionError(
                f"scripts/bootstrap.sh did not register the package: {err}"
            ) from err
        pytest.skip(f"not installed in an ament prefix ({err}); run scripts/bootstrap.sh")
    names = [ep.name for ep in distribution("tendon_grasp_ros").entry_points
             if ep.group == "console_scripts"]  # fmt: skip
    assert {"tension_controller", "jr3_node", "sim_rig", "experiment_node"} <= set(names)
    for name in names:
        exe = prefix / "lib" / "tendon_grasp_ros" / name
        assert exe.is_file() and os.access(exe, os.X_OK), exe
    if bootstrapped:
        out = subprocess.run(
            [str(prefix / "lib" / "tendon_grasp_ros" / "tendon-grasp"), "--help"],
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert out.returncode == 0 and "campaign" in out.stdout, out.stderr


def test_unclean_exits_follow_the_documented_statuses():
    from tendon_grasp_ros.trial_processes.trial import unclean_exits

    clean = {"sim_rig": 0, "theory_node": 0}
    assert unclean_exits({"valid": True, "exit_status": {**clean, "experiment_node": 0}}) == {}
    assert unclean_exits({"valid": False, "exit_status": {**clean, "experiment_node": 1}}) == {}
    # a valid result from a node that exited 1 is told
    assert unclean_exits({"valid": True, "exit_status": {**clean, "experiment_node": 1}}) == {
        "experiment_node": 1
    }
    assert unclean_exits({"valid": False, "exit_status": {"sim_rig": None}}) == {"sim_rig": None}


def test_the_tests_mirror_the_package_and_the_readme_names_every_folder():
    """Every test file is in a folder named after a layer of the package (or ``safety/``,
    ``project/``), every layer has its folder, none is at the top of ``test/``, and
    test/README.md names every folder: where a new test belongs needs no map."""
    package = ROOT / "tendon_grasp_ros"
    layers = {p.name for p in package.iterdir() if (p / "__init__.py").is_file()}
    folders = layers | {"safety", "project"}
    tests = sorted((ROOT / "test").rglob("test_*.py"))
    assert len(tests) > 50
    misplaced = [
        str(t.relative_to(ROOT))
        for t in tests
        if len(t.relative_to(ROOT / "test").parts) != 2 or t.parent.name not in folders
    ]
    assert misplaced == []
    have = {t.parent.name for t in tests}
    assert layers <= have, f"no test folder for {sorted(layers - have)}"
    assert have <= folders
    text = (ROOT / "test" / "README.md").read_text()
    for folder in sorted(have):
        assert f"`{folder}/`" in text, f"test/README.md does not name {folder}/"
    # one name, one file: the suite imports test modules by their file name
    names = [t.name for t in tests]
    assert len(names) == len(set(names))
