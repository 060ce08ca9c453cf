"""The one-page report (analysis/trial_report.py, `tendon-grasp report`): it parses as HTML,
every figure it announces is an inline PNG, its verdict is the result's, and its numbers are
the analysis's (synthetic trials with a known loss; one lockstep trial on the rig tier)."""

from __future__ import annotations

import base64
import json
import re
from html.parser import HTMLParser
from pathlib import Path

import pytest

from tendon_grasp_ros.analysis.run_analysis import analyze_run
from tendon_grasp_ros.analysis.trial_report import REPORT_NAME, write_trial_report
from tendon_grasp_ros.cli import main
from tendon_grasp_ros.experiment.synthetic import write_trial

PNG = b"\x89PNG\r\n\x1a\n"


class Page(HTMLParser):
    """The parts of a report the tests look at: ids, images, table rows, text."""

    def __init__(self, text: str) -> None:
        super().__init__()
        self.ids: dict[str, str] = {}
        self.images: list[bytes] = []
        self.rows: dict[str, list[list[str]]] = {}
        self.classes: dict[str, list[str]] = {}
        self._table: list[str] = []
        self._cell: list[str] | None = None
        self._row: list[str] | None = None
        self._row_class = ""
        self.text: list[str] = []
        self.open: list[str] = []
        self.feed(text)
        self.close()

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag not in ("img", "meta", "br"):
            self.open.append(tag)
        if "id" in a:
            self.ids[a["id"]] = tag
        if tag == "img":
            src = a.get("src", "")
            assert src.startswith("data:image/png;base64,"), src[:60]
            self.images.append(base64.b64decode(src.split(",", 1)[1]))
        elif tag == "table":
            self._table.append(a.get("id", ""))
        elif tag == "tr":
            self._row, self._row_class = [], a.get("class", "")
        elif tag in ("td", "th"):
            self._cell = []

    def handle_endtag(self, tag):
        assert self.open and self.open[-1] == tag, (tag, self.open[-5:])
        self.open.pop()
        if tag in ("td", "th") and self._cell is not None and self._row is not None:
            self._row.append("".join(self._cell).strip())
            self._cell = None
        elif tag == "tr" and self._row is not None and self._table:
            self.rows.setdefault(self._table[-1], []).append(self._row)
            self.classes.setdefault(self._table[-1], []).append(self._row_class)
            self._row = None
        elif tag == "table":
            self._table.pop()

    def handle_data(self, data):
        self.text.append(data)
        if self._cell is not None:
            self._cell.append(data)


def parse(path: Path) -> Page:
    page = Page(path.read_text(encoding="utf-8"))
    assert page.open == [], page.open  # every element closed
    assert all(img.startswith(PNG) for img in page.images)
    return page


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("report_runs")
    out = {}
    for name, kwargs in {
        "loss_1": {"grasp": "grasp_1", "efficiency": 0.7},
        "loss_2": {"grasp": "grasp_2", "efficiency": 0.7},
        "spoiled": {"grasp": "grasp_1", "efficiency": 0.7, "spoiled_steps": (3, 40)},
        "cut": {"grasp": "grasp_1", "stop_in_last_hold": True},
    }.items():
        write_trial(root / name, **kwargs)
        out[name] = root / name
    return out


def test_a_valid_trial_reads_valid_with_the_analysis_numbers(runs):
    run = analyze_run(runs["loss_1"])
    page = parse(write_trial_report(runs["loss_1"]))
    verdict = "".join(page.text)
    assert "VALID" in verdict and "INVALID" not in verdict
    assert "judged from the bag alone" in verdict  # a synthetic trial writes no result.json
    quality = page.rows["quality"][1]
    assert float(quality[1]) == pytest.approx(run.reference_quality, rel=1e-3)
    assert float(quality[2]) == pytest.approx(run.measured_quality, rel=1e-3)
    assert float(quality[3]) == pytest.approx(0.7, rel=1e-3)  # the trial's known loss
    vertices = page.rows["vertices"][1:]
    assert len(vertices) == 81 and {r[-1] for r in vertices} == {"accepted"}
    # the force error of a hold is the loss: |0.3 w| of its predicted wrench's force
    pred = [float(v) for v in vertices[5][3].split()]
    meas = [float(v) for v in vertices[5][4].split()]
    assert meas[:3] == pytest.approx([0.7 * p for p in pred[:3]], abs=2e-3)
    assert len(page.images) == 1  # the force portions (a synthetic bag has no set-points)


def test_rejected_holds_say_why_and_an_invalid_result_says_every_reason(runs, tmp_path):
    page = parse(write_trial_report(runs["spoiled"]))
    vertices = page.rows["vertices"][1:]
    rejected = [r for r, c in zip(vertices, page.classes["vertices"][1:], strict=True) if c]
    assert [int(r[0]) for r in rejected] == [3, 40]
    assert all(r[-1].startswith("rejected: ") and "f1_t1" in r[-1] for r in rejected)

    result = {**analyze_run(runs["loss_1"]).as_dict(), "valid": False,
              "reasons": ["the rig faulted: broken tendon f1_t3", "too few holds"]}  # fmt: skip
    (runs["loss_1"] / "result.json").write_text(json.dumps(result))
    try:
        page = parse(write_trial_report(runs["loss_1"]))
    finally:
        (runs["loss_1"] / "result.json").unlink()
    text = "".join(page.text)
    assert "INVALID" in text and "judged from the bag alone" not in text
    assert all(reason in text for reason in result["reasons"])


def test_a_cut_trial_is_invalid_with_the_analysis_reasons(runs):
    run = analyze_run(runs["cut"])
    assert not run.valid
    text = "".join(parse(write_trial_report(runs["cut"])).text)
    assert "INVALID" in text and all(r in text for r in run.reasons)


def test_the_report_of_several_runs_fits_their_known_loss(runs, tmp_path, capsys):
    out = tmp_path / "set.html"
    rc = main(["report", str(runs["loss_1"]), str(runs["loss_2"]), "--out", str(out)])
    assert rc == 0, capsys.readouterr()
    page = parse(out)
    assert len(page.images) == 2  # Fig. 9 and Fig. 10
    slopes = {r[0]: r for r in page.rows["slopes"][1:]}
    assert float(slopes["quality"][1]) == pytest.approx(0.7, rel=1e-3)
    # a set scaled by 0.7 has volume 0.7^d times the prediction's: volume^(1/d) 0.7 times
    assert float(slopes["volume"][1]) == pytest.approx(0.7, rel=1e-3)
    assert [r[3] for r in page.rows["runs"][1:]] == ["valid", "valid"]


def test_the_command_exits_1_for_an_invalid_run_and_writes_beside_the_bag(runs, capsys):
    rc = main(["report", str(runs["cut"])])
    assert rc == 1
    assert (runs["cut"] / REPORT_NAME).is_file()
    assert re.search(r"1 run, 1 invalid", capsys.readouterr().out)


def test_a_directory_that_is_no_run_is_one_line_and_status_2(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "neither a run" in err and "Traceback" not in err


@pytest.mark.rig
def test_a_lockstep_trial_writes_its_report_with_every_part(tmp_path):
    import argparse

    from tendon_grasp_ros.commands import demo
    from tendon_grasp_ros.trial_processes.trial import run_trial

    parser = argparse.ArgumentParser()
    demo.register(parser.add_subparsers())
    args = parser.parse_args(
        ["demo", "--no-progress", "--engine", "lockstep", "--out", str(tmp_path)]
    )
    req = demo.trial_request(args)
    result = run_trial(req)
    bag = Path(result["bag"])
    page = parse(bag / REPORT_NAME)
    text = "".join(page.text)
    assert ("INVALID" not in text) is (result["valid"] is True)
    assert len(page.images) == 2  # force portions, tension tracking
    assert len(page.rows["vertices"]) - 1 == result["steps_planned"]
    assert len(page.rows["tracking"]) - 1 == 12  # a row per tendon
    assert {"tension_controller: loop", "tension_controller: motor array"} <= {
        r[0] for r in page.rows["diagnostics"][1:]
    }
    assert float(page.rows["quality"][1][2]) == pytest.approx(result["measured_quality"], 1e-3)
