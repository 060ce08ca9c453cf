"""Loading and validating finger, grasp and design configuration."""

import copy
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from tendon_grasp_ros.common.paths import config_dir
from tendon_grasp_ros.design.study import ConfigError, design_fitness, load_study


def read(name):
    return yaml.safe_load((config_dir() / name).read_text())


def write_study(tmp_path: Path, finger=None, grasps=None, designs=None, design="naive_2n"):
    data = {
        "finger": finger or read("finger.yaml")["finger"],
        "grasps": grasps or read("grasps.yaml")["grasps"],
        "designs": designs or read("designs.yaml")["designs"],
        "design": design,
    }
    path = tmp_path / "study.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_default_study_is_the_naive_2n_design():
    study = load_study()
    d = study.selected
    assert study.design == "naive_2n"
    assert np.array_equal(
        d.signs, [[1, -1, 1, -1, 1, -1], [0, 0, 1, -1, 1, -1], [0, 0, 0, 0, 1, -1]]
    )
    assert np.allclose(d.max_tensions_n, 10.0)  # 60 N split over 6 tendons
    assert np.allclose(d.moment_arms[d.signs != 0], d.signs[d.signs != 0] * 0.008)
    assert [g.name for g in study.grasps] == ["grasp_1", "grasp_2"]
    assert design_fitness(study) > 0


def test_inline_study_loads_like_the_default(tmp_path):
    path = write_study(tmp_path)
    assert design_fitness(load_study(path)) == pytest.approx(design_fitness(load_study()))


def designs_with(**changes):
    designs = copy.deepcopy(read("designs.yaml")["designs"])
    designs["naive_2n"].update(changes)
    return designs


def grasps_with(grasp, finger, **changes):
    grasps = copy.deepcopy(read("grasps.yaml")["grasps"])
    grasps[grasp]["fingers"][finger].update(changes)
    return grasps


@pytest.mark.parametrize(
    "kwargs, key, words",
    [
        (
            {"designs": designs_with(routing=[[1, -1, 1], [0, 1, -1]])},
            "designs.naive_2n.routing",
            "shape",
        ),
        (
            {
                "designs": designs_with(
                    routing=[[1, -1, 2, -1, 1, -1], [0, 0, 1, -1, 1, -1], [0, 0, 0, 0, 1, -1]]
                )
            },
            "designs.naive_2n.routing[0][2]",
            "-1, 0 or +1",
        ),
        (
            {"designs": designs_with(tension_sum_n=-60.0)},
            "designs.naive_2n.tension_sum_n",
            "(0, 1000] N",
        ),
        (
            {
                "designs": {
                    "naive_2n": {
                        "routing": [[1, -1, 1, -1], [0, 1, -1, 1], [0, 0, 1, -1]],
                        "pulleys": "L",
                        "max_tensions_n": [10, 0, 10, 10],
                    }
                }
            },
            "designs.naive_2n.max_tensions_n[1]",
            "(0, 1000] N",
        ),
        ({"designs": designs_with(max_tensions_n=[10, 10])}, "designs.naive_2n", "only one"),
        (
            {"designs": designs_with(pulleys=[["L"] * 6, ["L"] * 6])},
            "designs.naive_2n.pulleys",
            "rows",
        ),
        (
            {
                "grasps": {
                    **read("grasps.yaml")["grasps"],
                    "grasp_1": {**read("grasps.yaml")["grasps"]["grasp_1"], "mu": 0.0},
                }
            },
            "grasps.grasp_1.mu",
            "in (0, 2]",
        ),
        (
            {"grasps": grasps_with("grasp_2", 1, contact_normal=[0, 0, 0])},
            "grasps.grasp_2.fingers[1].contact_normal",
            "zero",
        ),
        (
            {"grasps": grasps_with("grasp_1", 0, posture_deg=[0, 0, 0])},
            "grasps.grasp_1.fingers[0].posture_deg",
            "singular",
        ),
        (
            {"grasps": grasps_with("grasp_1", 0, posture_deg=[0, 10])},
            "grasps.grasp_1.fingers[0].posture_deg",
            "a list of 3 numbers",
        ),
        ({"design": "nope"}, "design", "not defined"),
    ],
)
def test_bad_input_names_file_key_and_fix(tmp_path, kwargs, key, words):
    path = write_study(tmp_path, **kwargs)
    with pytest.raises(ConfigError) as info:
        load_study(path)
    msg = str(info.value)
    assert str(path) in msg
    assert f"key '{key}':" in msg
    assert re.search(re.escape(words), msg)
    assert "expected" in msg


def test_missing_and_broken_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_study(tmp_path / "none.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("finger: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_study(bad)
