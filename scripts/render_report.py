"""Render a run's report.html in headless Chromium and save a screenshot, to look at the
page as a browser shows it (the suite checks the HTML itself offline).

Usage: python scripts/render_report.py RUN_DIR OUT.png [--width 1200] [--height 2600]

Needs Debian's ``chromium-headless-shell`` (``apt-get install chromium-headless-shell``)
or a ``chromium`` on the path; writes the report first if the run has none.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

from tendon_grasp_ros.analysis.trial_report import REPORT_NAME, write_trial_report

BROWSERS = ("chromium-headless-shell", "chromium", "chromium-browser")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run")
    p.add_argument("out")
    p.add_argument("--width", type=int, default=1200)
    p.add_argument("--height", type=int, default=2600)
    args = p.parse_args()
    browser = next((b for b in map(shutil.which, BROWSERS) if b), None)
    if browser is None:
        print("render_report: no headless Chromium: apt-get install chromium-headless-shell",
              file=sys.stderr)  # fmt: skip
        return 2
    page = Path(args.run) / REPORT_NAME
    if not page.is_file():
        write_trial_report(Path(args.run))
    out = Path(args.out).resolve()
    run = subprocess.run(
        [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
         f"--window-size={args.width},{args.height}", f"--screenshot={out}",
         page.resolve().as_uri()],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    if run.returncode != 0 or not out.is_file():
        print(f"render_report: {browser} failed: {run.stderr[-2000:]}", file=sys.stderr)
        return 1
    print(f"render_report: {out} ({out.stat().st_size} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
