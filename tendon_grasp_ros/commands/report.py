"""`tendon-grasp report`: the one-page HTML report of a trial, or of a set of runs."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from tendon_grasp_ros.analysis.trial_report import (
    REPORT_NAME,
    run_result,
    runs_report_html,
    trial_report_html,
)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "report",
        help="write the one-page HTML report of a trial or of a set of runs",
        description="One run: its report.html (the verdict and its reasons, predicted against "
        "measured quality and volume, the 3-D force portions, a row per vertex pair, the "
        "tension tracking, the diagnostics), written beside its bag unless --out says "
        "elsewhere. Several runs, or a campaign directory (a directory of runs): one page "
        "with the Fig. 9 / Fig. 10 parity plots, the paper's slopes beside the set's, and a "
        "row per run (written to --out, by default report.html in the directory the runs "
        "share). Self-contained HTML: figures inline, no script. Exit status 0 when every "
        "run is valid, 1 when one is not, 2 when a report cannot be written.",
    )
    p.add_argument("runs", nargs="+", help="run (bag) directories, or a campaign directory")
    p.add_argument("--out", help="the HTML file to write")
    p.set_defaults(func=run)


def _runs(paths: list[str]) -> list[Path]:
    """The run directories named (a directory without a bag of its own but with runs in
    it, a campaign's, stands for those runs)."""
    out: list[Path] = []
    for name in paths:
        d = Path(name)
        if not d.is_dir():
            raise FileNotFoundError(f"{d}: no such run directory")
        if any(d.glob("*.mcap")) or (d / "metadata.yaml").is_file():
            out.append(d)
            continue
        inner = sorted(p.parent for p in d.glob("*/metadata.yaml"))
        if not inner:
            raise FileNotFoundError(f"{d}: neither a run (no bag in it) nor a directory of runs")
        out += inner
    return out


def run(args: argparse.Namespace) -> int:
    runs = _runs(args.runs)
    if len(runs) == 1:
        out = Path(args.out) if args.out else runs[0] / REPORT_NAME
    else:
        shared = Path(os.path.commonpath([str(r.resolve().parent) for r in runs]))
        out = Path(args.out) if args.out else shared / REPORT_NAME
    try:
        page = trial_report_html(runs[0]) if len(runs) == 1 else runs_report_html(runs)
        out.write_text(page, encoding="utf-8")
    except OSError as err:
        print(f"tendon-grasp report: error: {err}", file=sys.stderr)
        return 2
    invalid = sum(run_result(r)[0].get("valid") is not True for r in runs)
    print(f"report: {out} ({len(runs)} run{'s' if len(runs) > 1 else ''}, {invalid} invalid)")
    return 1 if invalid else 0
