"""The resumable design study behind `tendon-grasp reproduce`."""

import json

import numpy as np
import pytest

from tendon_grasp_ros.cli import main
from tendon_grasp_ros.design.optimization import (
    OptimizationSettings,
    ResultsFile,
    evaluate_routings,
    study_fingerprint,
)
from tendon_grasp_ros.design.study import StudyFitness, load_study
from tendon_grasp_ros.theory.routing_enumeration import enumerate_routings


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    args = [
        "reproduce",
        "--out",
        str(out),
        "--families",
        "N+1",
        "--no-naive",
        "--mcmc-steps",
        "40",
        "--no-progress",
        "--workers",
        "1",
    ]
    assert main(args) == 0
    return out


def test_outputs_written(small_run):
    data = json.loads((small_run / "results.json").read_text())
    assert {f: len(v) for f, v in data["routings"].items()} == {
        f: len(enumerate_routings(f)) for f in ("N+1", "N+2", "2N")
    }
    assert "best N+1" in data["designs"]
    table = (small_run / "designs.md").read_text()
    assert "best N+1" in table and "improvement" in table
    png = (small_run / "fig7_routings_fitness.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_every_optimization_step_keeps_or_raises_fitness(small_run):
    data = json.loads((small_run / "results.json").read_text())
    e = data["designs"]["best N+1"]
    fam = data["routings"]["N+1"]
    assert e["initial"]["fitness"] == pytest.approx(max(v["fitness"] for v in fam.values()))
    assert e["pulley"]["fitness"] >= e["initial"]["fitness"]
    assert max(e["pulley"]["fitness_all"]) == pytest.approx(e["pulley"]["fitness"])
    chain = e["mcmc"]["chain_fitness"]
    assert all(b > a for a, b in zip(chain, chain[1:]))
    assert e["mcmc"]["fitness"] >= e["pulley"]["fitness"]
    F = np.array(e["mcmc"]["max_tensions_n"])
    assert F.sum() == pytest.approx(60.0) and np.all(F >= 0)


def test_interrupted_stage_resumes_to_the_same_result(tmp_path):
    study = load_study()
    settings = OptimizationSettings()
    fitness = StudyFitness(study)
    fp = study_fingerprint(study, settings)
    seen = []

    def stop_after_40(n):
        seen.append(n)
        if len(seen) == 40:
            raise KeyboardInterrupt

    results = ResultsFile(tmp_path, fp)
    with pytest.raises(KeyboardInterrupt):
        evaluate_routings(fitness, results, settings, stop_after_40)
    kept = json.loads((tmp_path / "results.json").read_text())["routings"]
    assert 0 < sum(len(v) for v in kept.values()) < 260  # finished families were saved
    resumed = ResultsFile(tmp_path, fp)
    evaluate_routings(fitness, resumed, settings)
    fresh = ResultsFile(tmp_path / "fresh", fp)
    evaluate_routings(fitness, fresh, settings)
    assert resumed.data["routings"] == fresh.data["routings"]


def test_other_settings_refuse_to_resume(tmp_path):
    study = load_study()
    ResultsFile(tmp_path, study_fingerprint(study, OptimizationSettings(seed=1)))
    with pytest.raises(ValueError, match="other settings"):
        ResultsFile(tmp_path, study_fingerprint(study, OptimizationSettings(seed=2)))


def test_a_rigs_losses_change_the_study_and_refuse_to_resume_without_them(tmp_path):
    from tendon_grasp_ros.design.rig_losses import RigLosses

    study = load_study()
    plain = StudyFitness(study)
    # every tendon 0.9 x 0.8^(joints wrapped - 1): a tendon to the last joint loses most
    losses = RigLosses(base_efficiency=0.9, per_joint_efficiency=0.8)
    lossy = StudyFitness(study, losses)
    d = study.designs["best_2n_optimized"]
    R, F = d.moment_arms, d.max_tensions_n
    wraps = np.count_nonzero(R, axis=0)
    for name, q in lossy.qualities(R, F).items():
        assert q < 0.9 * plain.qualities(R, F)[name]
    # a routing-independent loss scales every quality exactly
    uniform = StudyFitness(study, RigLosses(base_efficiency=0.75))
    assert uniform(R, F) == pytest.approx(0.75 * plain(R, F), rel=1e-9)
    # the efficiencies follow the wraps
    np.testing.assert_allclose(
        losses.efficiencies(None, R, 0), 0.9 * 0.8 ** (wraps - 1), rtol=1e-12
    )
    ResultsFile(tmp_path, study_fingerprint(study, OptimizationSettings()))
    with pytest.raises(ValueError, match="other settings"):
        ResultsFile(tmp_path, study_fingerprint(study, OptimizationSettings(), losses))


def test_the_documented_design_study_figures_are_what_reproduce_computes(tmp_path):
    """The table of the design study in docs/theory.md (seed 0, the default 600 MCMC
    steps) is what ``tendon-grasp reproduce`` computes, and holds the paper's findings:
    every step raises fitness, the naive 2N design gains the most, and the optimized N+1
    design beats every unoptimized N+2 and 2N design."""
    import re
    from pathlib import Path

    page = (Path(__file__).resolve().parents[2] / "docs" / "theory.md").read_text()
    section = page.split("## The design study", 1)[1].split("\n## ", 1)[0]
    rows = {
        m[0]: [float(x) for x in m[1:4]] + [float(m[4])]
        for m in re.findall(
            r"^\| (best N\+1|best N\+2|best 2N|naive 2N) \| ([\d.]+) \| ([\d.]+) \| ([\d.]+)"
            r" \| \+(\d+) %",
            section,
            re.M,
        )
    }
    assert set(rows) == {"best N+1", "best N+2", "best 2N", "naive 2N"}, rows
    out = tmp_path / "study"
    assert main(["reproduce", "--out", str(out), "--no-progress", "--seed", "0"]) == 0
    designs = json.loads((out / "results.json").read_text())["designs"]
    for name, (before, pulleys, tensions, gain) in rows.items():
        e = designs[name]
        got = [e["initial"]["fitness"], e["pulley"]["fitness"], e["mcmc"]["fitness"]]
        assert [round(x, 3) for x in got] == [before, pulleys, tensions], name
        assert round(100 * (got[2] / got[0] - 1)) == gain, name
        assert got[0] <= got[1] <= got[2], name
    gains = {n: designs[n]["mcmc"]["fitness"] / designs[n]["initial"]["fitness"] for n in rows}
    assert max(gains, key=gains.get) == "naive 2N"
    unoptimized = [designs[n]["initial"]["fitness"] for n in ("best N+2", "best 2N")]
    assert designs["best N+1"]["mcmc"]["fitness"] > max(unoptimized)
    said = re.search(r"naive 2N optimization made (\d+) of its 12 moment arms small", section)
    assert said and int(said.group(1)) == designs["naive 2N"]["pulley"]["small_count"]
