"""How much the suite notices: one-line mutations of the theory core, each must fail a test.

Each mutation changes one line of the grasp-quality computation (the statics, the friction
pyramid, the kinematics, the quality and its regression) the way a slip of the pen would.
The package is copied to a temporary directory, the mutation applied there, and the
unit tier of the suite runs against the copy (``PYTHONPATH``); a mutation is *killed*
when some test fails. The unmutated copy must pass first. Prints a table and the kill
rate; exits 1 if a mutation survives, 2 if a mutation no longer matches the code (the line
it changes was rewritten: update the mutation here).

Usage: python bench/mutation_check.py [--only NAME] [--tests FILE ...]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: The tests run against each mutation: the unit tier (no ROS process) over every core,
#: stopping at the first failure (a killed mutation costs seconds, a surviving one the
#: whole tier).
TESTS = ["-m", "not rig", "-n", "auto", "test"]


@dataclass(frozen=True)
class Mutation:
    name: str
    file: str
    old: str
    new: str


MUTATIONS = [
    Mutation(
        "R^2 of the zero-intercept fit taken about zero",
        "tendon_grasp_ros/analysis/run_analysis.py",
        "ss_tot = float(np.sum((y - y.mean()) ** 2))",
        "ss_tot = float(np.sum(y**2))",
    ),
    Mutation(
        "hold reference rate over 200 samples, not 400",
        "tendon_grasp_ros/analysis/hold_validation.py",
        "RATE_SAMPLES = 400\n",
        "RATE_SAMPLES = 200\n",
    ),
    Mutation(
        "hold sample count without its one-sample slack",
        "tendon_grasp_ros/analysis/hold_validation.py",
        "count < rules.min_sample_fraction * window * rate - 1:",
        "count < rules.min_sample_fraction * window * rate:",
    ),
    Mutation(
        "fingertip force J^-T -> J^-1",
        "tendon_grasp_ros/theory/tendons.py",
        "np.linalg.solve(np.asarray(J, dtype=float).T, tau.T).T",
        "np.linalg.solve(np.asarray(J, dtype=float), tau.T).T",
    ),
    Mutation(
        "moment arms lose their sign",
        "tendon_grasp_ros/theory/tendons.py",
        "    return S * r\n",
        "    return np.abs(S) * r\n",
    ),
    Mutation(
        "friction pyramid edges twice as wide",
        "tendon_grasp_ros/theory/friction.py",
        "edges = n + mu * (np.cos(phi)",
        "edges = n + 2 * mu * (np.cos(phi)",
    ),
    Mutation(
        "D-H: link twist sign",
        "tendon_grasp_ros/theory/kinematics.py",
        "[0.0, sa, ca, link.d_m],",
        "[0.0, -sa, ca, link.d_m],",
    ),
    Mutation(
        "hull inradius: nearest facet -> farthest",
        "tendon_grasp_ros/theory/polytope.py",
        "return max(0.0, float(np.min(-hull.equations[:, -1])))",
        "return max(0.0, float(np.max(-hull.equations[:, -1])))",
    ),
    Mutation(
        "measured torques scaled by L instead of 1/L",
        "tendon_grasp_ros/analysis/measured.py",
        "out[:, 3:] /= float(torque_scale_m)",
        "out[:, 3:] *= float(torque_scale_m)",
    ),
    Mutation(
        "zero-intercept slope: divided by sum y^2",
        "tendon_grasp_ros/analysis/run_analysis.py",
        "slope = float(x @ y / (x @ x))",
        "slope = float(x @ y / (y @ y))",
    ),
    Mutation(
        "simulated wrench: contact offset ignored",
        "tendon_grasp_ros/hardware/sim/statics.py",
        "SimFinger(f.name, f.tendon_names, f.J, f.R, f.point_m + d)",
        "SimFinger(f.name, f.tendon_names, f.J, f.R, f.point_m)",
    ),
    Mutation(
        "support-function quality: weakest direction -> strongest",
        "tendon_grasp_ros/theory/grasp.py",
        "return max(0.0, float(min(h_pos.min(), h_neg.min())))",
        "return max(0.0, float(max(h_pos.min(), h_neg.min())))",
    ),
    Mutation(
        "safety: the tension ceiling may exceed the rig's absolute limit",
        "tendon_grasp_ros/control/pi.py",
        "above = [c for c in ceiling if c > lim.tension_ceiling_n]",
        "above = [c for c in ceiling if c > 10 * lim.tension_ceiling_n]",
    ),
    Mutation(
        "safety: the driver's last current check off",
        "tendon_grasp_ros/hardware/motor_array.py",
        "limit = min(self.config.motor.current_limit_a, limits.current_limit_a)",
        "limit = 10 * max(self.config.motor.current_limit_a, limits.current_limit_a)",
    ),
    Mutation(
        "capstan pulleys: count off by one joint",
        "tendon_grasp_ros/hardware/sim/statics.py",
        "return base_pulleys + pulleys_per_joint * before + pulleys_per_joint // 2",
        "return base_pulleys + pulleys_per_joint * (before + 1) + pulleys_per_joint // 2",
    ),
]


#: What the copy leaves out: version control, the environment, runs and build output.
NOT_COPIED = {".git", ".venv", "runs", "build", "install", "log", ".pytest_cache"}


def copy_tree(dest: Path) -> None:
    """The repository (what the unit tier reads: package, tests, configs, docs, benches)."""
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for path in ROOT.iterdir():
        if path.name in NOT_COPIED or path.name.endswith(".egg-info"):
            continue
        if path.is_dir():
            shutil.copytree(path, dest / path.name, ignore=ignore, symlinks=True)
        else:
            shutil.copy2(path, dest / path.name)


def run_tests(tree: Path, tests: list[str]) -> tuple[bool, str, float]:
    env = dict(os.environ, PYTHONPATH=str(tree), PYTHONDONTWRITEBYTECODE="1")
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    t0 = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *tests],
        cwd=tree, env=env, capture_output=True, text=True, timeout=1800,
    )  # fmt: skip
    failed = [ln for ln in done.stdout.splitlines() if ln.startswith(("FAILED", "ERROR"))]
    return done.returncode == 0, (failed[0] if failed else ""), time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", help="run only the mutations whose name contains this")
    ap.add_argument("--tests", nargs="+", default=TESTS,
                    help="pytest arguments (default: the unit tier)")  # fmt: skip
    args = ap.parse_args()
    chosen = [m for m in MUTATIONS if not args.only or args.only in m.name]
    with tempfile.TemporaryDirectory(prefix="mutation_") as tmp:
        tree = Path(tmp) / "tree"
        copy_tree(tree)
        ok, first, seconds = run_tests(tree, args.tests)
        if not ok:
            print(f"the unmutated code fails its tests ({first}); fix that first")
            return 1
        print(f"baseline: the unmutated tree passes its tests in {seconds:.0f} s")
        killed = survived = stale = 0
        for m in chosen:
            path = tree / m.file
            original = path.read_text()
            if original.count(m.old) != 1:
                print(f"STALE     {m.name}: the line it changes is not in {m.file} once")
                stale += 1
                continue
            path.write_text(original.replace(m.old, m.new))
            try:
                passed, first, seconds = run_tests(tree, args.tests)
            finally:
                path.write_text(original)
            if passed:
                survived += 1
                print(f"SURVIVED  {m.name} ({seconds:.0f} s): no test noticed")
            else:
                killed += 1
                print(f"killed    {m.name} ({seconds:.0f} s): {first}")
    total = killed + survived
    print(f"{killed} of {total} mutations killed ({killed / max(total, 1):.0%}); {stale} stale")
    return 2 if stale else (1 if survived else 0)


if __name__ == "__main__":
    sys.exit(main())
