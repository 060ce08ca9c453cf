"""How fast the nodes engine runs: one trial over DDS per asked real-time factor.

Runs the same 24-step trial (rig, theory and experiment processes) at each
``--factors`` and prints the wall time of its plan, the factor the simulated rig achieved
(the median ``achieved_factor`` of its ``/sim_rig/state`` in the bag), the CPU time the rig
and the experiment node processes used per simulated second of the plan (from
``/proc/<pid>/stat`` at the first and the last progress report, and those reports' times in
the bag: steadier than the factor on a noisy machine) and whether the trial was valid.
Faster than real time the asked factor is an upper bound: the rig runs as fast
as the machine lets it and says what it achieved.

``--baseline DIR`` measures other code beside this: DIR is a tree of the package to compare
with (``git worktree add /tmp/base HEAD~1``, or ``git archive REV | tar -x -C DIR``). Each
trial then runs in a process of its own, ``--rounds`` times per factor, this code and DIR's
(its processes on ``PYTHONPATH=DIR``) alternating, their order swapped each round; the
medians are printed side by side.

``--quick``: seconds, one 12-step trial at x4 (with ``--baseline``: one round).

Usage: python bench/bench_nodes_rtf.py [--factors 2 4 8] [--steps 24]
       [--baseline DIR --rounds 3] [--json FILE] [--quick]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

from results import Results, add_option

from tendon_grasp_ros.bag.reader import read_bag
from tendon_grasp_ros.common.ros_env import use_free_domain
from tendon_grasp_ros.experiment.request import TrialRequest
from tendon_grasp_ros.trial_processes.trial import run_trial

STATE_TOPIC = "/sim_rig/state"
PROGRESS_TOPIC = "/experiment/progress"
#: More of the trial's settings (``--quick``: a short rest at the pretension).
MORE: dict = {}


#: The node processes whose CPU is counted: the simulated rig and the experiment node.
PROCESSES = {"rig": "tendon_grasp_ros.nodes.sim_rig", "experiment": "nodes.experiment_node"}
RESULTS = Results(__file__)


def add_figures(steps: int, factor: float, mine: list[dict], base: list[dict] | None) -> None:
    """The figures of the trials asked for ``factor``: this code's, beside the baseline's."""
    where = f"{steps}-step trial over DDS asked for x{factor:g}"

    def pick(rs, f):
        return None if rs is None else [f(r) for r in rs]

    for name, unit, f in (
        ("real-time factor achieved", "x", lambda r: r["achieved"]),
        ("plan's wall time", "s", lambda r: r["plan_s"]),
        ("rig process's CPU", "ms per simulated s",
         lambda r: r["cpu_ms_per_sim_s"].get("rig", math.nan)),
        ("experiment node's CPU", "ms per simulated s",
         lambda r: r["cpu_ms_per_sim_s"].get("experiment", math.nan)),
    ):  # fmt: skip
        RESULTS.add(
            f"nodes engine, {where}: {name}", unit, pick(mine, f), baseline=pick(base, f),
            baseline_label="--baseline DIR",
        )  # fmt: skip
    RESULTS.add(f"nodes engine, {where}: trials valid", f"of {len(mine)}",
                sum(r["valid"] for r in mine))  # fmt: skip


def _children() -> dict[str, int]:
    """pid of each of :data:`PROCESSES` among this process's children."""
    me, found = str(os.getpid()), {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if stat[stat.rindex(")") + 2 :].split()[1] != me:
            continue
        for name, marker in PROCESSES.items():
            if marker in cmd:
                found[name] = int(entry.name)
    return found


def _cpu_s(pid: int) -> float:
    """User and system CPU time (s) of process ``pid`` so far (NaN once it is gone)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return math.nan
    fields = stat[stat.rindex(")") + 2 :].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def one_trial(out: Path, factor: float, steps: int) -> dict:
    marks: list[tuple[float, dict[str, float]]] = []  # (wall, CPU s per process) per progress
    pids: dict[str, int] = {}

    def progress(info: dict) -> None:
        if info.get("step", -1) < 0 or "progress" not in info:
            return
        if not pids:
            pids.update(_children())
        marks.append((time.monotonic(), {n: _cpu_s(p) for n, p in pids.items()}))

    req = TrialRequest(
        max_steps=steps, real_time_factor=factor, output_dir=str(out),
        bag_name=f"rtf_{factor:g}", timeout_s=900.0, **MORE,
    )  # fmt: skip
    result = run_trial(req, progress)
    end = time.monotonic()
    bag = read_bag(result["bag"], [STATE_TOPIC, PROGRESS_TOPIC])
    achieved = [
        s["achieved_factor"]
        for s in (json.loads(m.data) for _, m in bag.decode(STATE_TOPIC))
        if s.get("achieved_factor")
    ]
    # The same progress messages, as recorded: their simulated times
    sim_ns = [t for t, m in bag.decode(PROGRESS_TOPIC) if json.loads(m.data).get("step", -1) >= 0]
    k = min(len(sim_ns), len(marks)) - 1
    cpu = {}
    if k > 0:
        sim_s = (sim_ns[k] - sim_ns[0]) * 1e-9
        for name in PROCESSES:
            used = marks[k][1].get(name, math.nan) - marks[0][1].get(name, math.nan)
            cpu[name] = 1e3 * used / sim_s  # ms of CPU per simulated second
    return {
        "plan_s": end - marks[0][0] if marks else float("nan"),
        "achieved": statistics.median(achieved) if achieved else float("nan"),
        "valid": bool(result.get("valid")),
        "cpu_ms_per_sim_s": cpu,
    }


def _subprocess_trial(tree: Path, factor: float, steps: int) -> dict:
    """One trial of the code in ``tree`` (this script run on ``PYTHONPATH=tree``)."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    cmd = [sys.executable, __file__, "--one", str(factor), "--steps", str(steps)]
    cmd += ["--quick"] if MORE else []
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=1200)
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("{")]
    if out.returncode != 0 or not lines:
        raise SystemExit(f"trial of {tree} failed ({out.returncode}):\n{out.stderr[-2000:]}")
    return json.loads(lines[-1])


def _line(name: str, factor: float, r: dict) -> str:
    cpu = r.get("cpu_ms_per_sim_s", {})
    return (
        f"{name}: asked x{factor:g}: achieved x{r['achieved']:.2f}, plan {r['plan_s']:.1f} s"
        f" of wall time; CPU per simulated second: rig {cpu.get('rig', math.nan):.0f} ms,"
        f" experiment node {cpu.get('experiment', math.nan):.0f} ms; valid {r['valid']}"
    )


def _compare(args) -> None:
    here = Path(__file__).resolve().parents[1]
    trees = {"this code": here, "baseline": Path(args.baseline).resolve()}
    if not (trees["baseline"] / "tendon_grasp_ros" / "__init__.py").is_file():
        raise SystemExit(f"--baseline {args.baseline}: no tendon_grasp_ros package in it")
    runs: dict[tuple[str, float], list[dict]] = {}
    for k in range(args.rounds):
        for factor in args.factors:
            order = list(trees) if k % 2 == 0 else list(trees)[::-1]
            for name in order:
                r = _subprocess_trial(trees[name], factor, args.steps)
                runs.setdefault((name, factor), []).append(r)
                print(f"round {k + 1}: " + _line(name, factor, r), flush=True)
    for factor in args.factors:
        for name in trees:
            rs = runs[(name, factor)]
            ach = sorted(r["achieved"] for r in rs)
            plan = sorted(r["plan_s"] for r in rs)
            rig = sorted(r["cpu_ms_per_sim_s"].get("rig", math.nan) for r in rs)
            exp = sorted(r["cpu_ms_per_sim_s"].get("experiment", math.nan) for r in rs)
            print(
                f"{name:>9s} x{factor:g}: achieved {ach[0]:.2f} / {statistics.median(ach):.2f}"
                f" / {ach[-1]:.2f}, plan {plan[0]:.1f} / {statistics.median(plan):.1f} /"
                f" {plan[-1]:.1f} s (min / median / max of {len(rs)}),"
                f" valid {sum(r['valid'] for r in rs)} of {len(rs)}; CPU per simulated"
                f" second: rig {rig[0]:.0f} / {statistics.median(rig):.0f} / {rig[-1]:.0f} ms,"
                f" experiment node {exp[0]:.0f} / {statistics.median(exp):.0f} /"
                f" {exp[-1]:.0f} ms",
                flush=True,
            )
        add_figures(args.steps, factor, runs[("this code", factor)], runs[("baseline", factor)])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_option(ap)
    ap.add_argument("--factors", type=float, nargs="+", default=[2.0, 4.0, 8.0])
    ap.add_argument("--steps", type=int, default=24)
    ap.add_argument("--baseline", help="a tree of the package to run beside this code")
    ap.add_argument("--rounds", type=int, default=3, help="trials per factor and code")
    ap.add_argument("--one", type=float, help=argparse.SUPPRESS)  # one trial, as JSON
    ap.add_argument("--quick", action="store_true", help="seconds: one 12-step trial at x4")
    if "--quick" in sys.argv[1:]:
        ap.set_defaults(factors=[4.0], steps=12, rounds=1)
    args = ap.parse_args()
    if args.quick:
        MORE["pretension_settle_s"] = 0.2
    if args.baseline:
        _compare(args)
        RESULTS.write(args.json_out)
        return None
    with tempfile.TemporaryDirectory() as tmp:
        if args.one is not None:
            print(json.dumps(one_trial(Path(tmp), args.one, args.steps)), flush=True)
            return None
        for factor in args.factors:
            r = one_trial(Path(tmp), factor, args.steps)
            print(_line("this code", factor, r), flush=True)
            add_figures(args.steps, factor, [r], None)
    RESULTS.write(args.json_out)
    return None


if __name__ == "__main__":
    use_free_domain(66)  # before any rclpy: LOCALHOST, a domain no other graph is on
    main()
