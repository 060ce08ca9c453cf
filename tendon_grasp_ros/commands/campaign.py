"""`tendon-grasp campaign`: the paper's 18 tests on the simulated rig, one bag per test."""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import sys
import threading
import time
from pathlib import Path

from tendon_grasp_ros.analysis.paper import comparison_table
from tendon_grasp_ros.analysis.run_analysis import analyze_run
from tendon_grasp_ros.analysis.run_plots import parity_rows_plot
from tendon_grasp_ros.analysis.trial_report import REPORT_NAME
from tendon_grasp_ros.commands.analyze import summarize
from tendon_grasp_ros.commands.demo import add_clock_lag_argument
from tendon_grasp_ros.common.config_loader import Section, load_yaml_mapping
from tendon_grasp_ros.common.errors import TendonGraspError
from tendon_grasp_ros.common.paths import config_dir
from tendon_grasp_ros.common.ros_env import ros_environment
from tendon_grasp_ros.design.study import Study, load_study
from tendon_grasp_ros.experiment.request import ENGINES, TrialFailed, TrialRequest
from tendon_grasp_ros.theory.pulley_search import DASK_CONNECT_TIMEOUT_S
from tendon_grasp_ros.trial_processes.trial import TerminateAsInterrupt, run_trial


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "campaign",
        help="run the paper's 18 tests on the simulated rig and compare with the theory",
        description="Every design of config/campaign.yaml in every grasp (the paper's 18 tests: "
        "four pulley-optimized designs with even and optimized tensions, and the naive 2N), "
        "each a whole trial on the simulated rig faster than real time, one bag per test; then "
        "the regressions of measured on predicted quality and volume (paper Fig. 9, 10). Tests "
        "whose bag already has a result are not run again.",
    )
    p.add_argument("--out", default="runs/campaign", help="directory of the bags")
    p.add_argument("--campaign", help="campaign YAML (default: config/campaign.yaml)")
    p.add_argument(
        "--steps",
        type=int,
        default=TrialRequest.max_steps,
        help="limit every test to this many vertex pairs (0: full plans)",
    )
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default="lockstep",
        help="lockstep (default, the campaign's own: eighteen trials as fast as the machine"
        " computes): each test in one process stepping the rig, the controller and JR3 nodes"
        " and the recorder in turn; nodes: the rig, theory and experiment nodes as processes"
        " over DDS at --real-time-factor",
    )
    p.add_argument(
        "--jobs",
        type=int,
        default=0,
        help="lockstep tests run at once (default: one per CPU core)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run the lockstep tests on the workers of this Dask scheduler (tcp://host:port)"
        " instead of --jobs local processes: each worker writes its test's bag into --out,"
        " which must then be a directory every worker can write at the same path (on one"
        " machine it is; across machines, a shared file system); a worker process runs one"
        " test at a time",
    )
    p.add_argument(
        "--scheduler-timeout",
        type=float,
        default=DASK_CONNECT_TIMEOUT_S,
        metavar="S",
        help="wait this long for the scheduler to answer and for its first worker"
        " (default %(default)g s)",
    )
    p.add_argument(
        "--real-time-factor",
        type=float,
        default=TrialRequest.real_time_factor,
        help="simulated s per wall s of the nodes engine (default %(default)s, a trial's)",
    )
    add_clock_lag_argument(p)
    p.add_argument(
        "--phases",
        type=float,
        nargs=3,
        default=(TrialRequest.ramp_up_s, TrialRequest.hold_s, TrialRequest.ramp_down_s),
        metavar=("RAMP_UP", "HOLD", "RAMP_DOWN"),
        help="phase durations (s)",
    )
    p.add_argument("--designs", nargs="+", help="only these designs")
    p.add_argument("--grasps", nargs="+", help="only these grasps")
    p.add_argument(
        "--sim-config", default=TrialRequest.sim_config, help="sim YAML (default: config/sim.yaml)"
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


#: The first item of a worker's message on the progress queue when it starts (with its pid).
WORKER_STARTED = "\0worker"


class _StepsBar:
    """A bar of the steps done across the tests (each test counts once it starts)."""

    def __init__(self, show: bool) -> None:
        from tqdm import tqdm

        self.bar = tqdm(
            total=0, unit="step", desc="campaign", disable=not show, file=sys.stderr,
            bar_format="{desc}: {n_fmt}/{total_fmt} steps |{bar}| {elapsed}<{remaining}",
        )  # fmt: skip
        self.done_steps: dict[str, tuple[int, int]] = {}
        self.lock = threading.Lock()

    def update(self, name: str, done: int, steps: int) -> None:
        with self.lock:  # never backwards: a late report of a finished test changes nothing
            self.done_steps[name] = (max(done, self.done_steps.get(name, (0, 0))[0]), steps)
            self.bar.total = sum(n for _, n in self.done_steps.values())
            self.bar.n = sum(k for k, _ in self.done_steps.values())
            self.bar.refresh()

    def finished(self, report, k: int, name: str, result: dict, seconds: float) -> None:
        """A test ended: its steps all done, and ``report`` of it printed above the bar."""
        if "steps_planned" in result:
            self.update(name, result["steps_planned"], result["steps_planned"])
        with self.bar.external_write_mode(file=sys.stderr):
            report(k, name, result, seconds)

    def close(self) -> None:
        self.bar.close()


def _run_parallel(todo, jobs: int, report, show_progress: bool) -> None:
    """Run lockstep tests on ``jobs`` worker processes, reporting each as it finishes, with
    a bar of the steps done across the tests (each test counts once it starts)."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    if jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {jobs}")
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    stopping = ctx.Event()  # set on an interrupt: the tests queued to a worker do not start
    bar = _StepsBar(show_progress)
    workers: set[int] = set()  # pids, each worker reports its own as it starts
    stop = threading.Event()

    def follow() -> None:
        import queue as q

        while not stop.is_set():
            try:
                item = queue.get(timeout=0.2)
            except (q.Empty, OSError, ValueError):
                continue
            if item[0] == WORKER_STARTED:
                workers.add(item[1])
            else:
                bar.update(*item)

    follower = threading.Thread(target=follow, name="campaign-progress", daemon=True)
    follower.start()

    try:
        with ProcessPoolExecutor(
            max_workers=jobs, mp_context=ctx, initializer=_init_worker, initargs=(queue, stopping)
        ) as pool:
            started = {pool.submit(_run_one, req, name): (k, name) for k, name, req in todo}
            pending = set(started)
            try:
                while pending:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for f in done:
                        try:
                            outcome = f.result()
                        except Exception as err:  # its worker died (BrokenProcessPool, ...)
                            outcome = ({"failed": f"{type(err).__name__}: {err}"}, 0.0)
                        bar.finished(report, *started[f], *outcome)
            except BaseException:
                stopping.set()
                for f in pending:
                    f.cancel()
                # A terminal's Ctrl-C reaches the workers too, a SIGTERM to this process
                # does not: pass it on, so each worker closes the bag of its test.
                for pid in list(workers):
                    with contextlib.suppress(ProcessLookupError):
                        os.kill(pid, signal.SIGINT)
                raise
    finally:
        stop.set()
        follower.join(timeout=1.0)
        bar.close()
        queue.close()


#: How long an interrupted campaign waits for the tests running on a Dask cluster to stop
#: at their next step and close their bags (s).
CLUSTER_STOP_WAIT_S = 60.0


def _connect(address: str, timeout_s: float):
    """A Dask client of the scheduler at ``address`` once it has a worker.

    Raises
    ------
    ValueError
        ``address`` is not a scheduler's (``tcp://host:port``), nothing answers there
        within ``timeout_s``, or no worker joined the scheduler within it: the command
        line's one-line error.
    """
    import socket

    from dask.distributed import Client
    from distributed.comm import get_address_host_port

    if not timeout_s > 0:
        raise ValueError(f"--scheduler-timeout must be > 0 s, got {timeout_s:g}")
    try:
        host, port = get_address_host_port(address)
    except ValueError as err:
        raise ValueError(f"--scheduler {address!r} is not a scheduler's address: {err}") from None
    # Reached first over TCP: a client that fails to connect leaves an error of its own
    # for the interpreter's exit.
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            socket.create_connection(
                (host, port), timeout=max(0.1, deadline - time.monotonic())
            ).close()
            break
        except OSError as err:
            if time.monotonic() >= deadline:
                raise ValueError(
                    f"no Dask scheduler answers at --scheduler {address} (waited"
                    f" {timeout_s:g} s: {err.strerror or err})"
                ) from None
            time.sleep(0.2)
    try:
        client = Client(address, timeout=timeout_s, set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as err:
        raise ValueError(f"no Dask scheduler at --scheduler {address}: {err}") from None
    try:
        client.wait_for_workers(1, timeout=timeout_s)
    except (OSError, TimeoutError):
        client.close()
        raise ValueError(
            f"the Dask scheduler at {address} has no worker (none joined within {timeout_s:g} s)"
        ) from None
    return client


def _run_on_cluster(client, todo, report, show_progress: bool) -> None:
    """Run lockstep tests on the workers of a Dask cluster, each as :func:`_run_one` runs
    it on a local worker, reporting each as it finishes, with the same bar of steps. On an
    interrupt the running tests stop at their next step (their bags closed) and the queued
    ones do not start; this waits for them (at most :data:`CLUSTER_STOP_WAIT_S`)."""
    import uuid

    from dask.distributed import Event, as_completed

    tag = f"tendon-grasp-campaign-{uuid.uuid4().hex}"
    stop = Event(f"{tag}-stop", client=client)
    bar = _StepsBar(show_progress)
    client.subscribe_topic(tag, lambda event: bar.update(*event[1]))
    # the campaign's domain, as a local worker inherits it (the lockstep trial's nodes
    # join DDS): a worker's own environment need not have it
    domain = ros_environment()["ROS_DOMAIN_ID"]
    try:
        futures = {
            client.submit(
                _run_on_worker, req, name, domain, tag, key=f"{tag}-{name}", pure=False
            ): (k, name)
            for k, name, req in todo
        }
        try:
            for f in as_completed(list(futures), loop=client.loop):
                try:
                    outcome = f.result()
                except Exception as err:  # its worker died (KilledWorker, ...)
                    outcome = ({"failed": f"{type(err).__name__}: {err}"}, 0.0)
                bar.finished(report, *futures[f], *outcome)
        except BaseException:
            with contextlib.suppress(Exception):
                stop.set()
                deadline = time.monotonic() + CLUSTER_STOP_WAIT_S
                while not all(f.done() for f in futures) and time.monotonic() < deadline:
                    time.sleep(0.2)
            raise
    finally:
        with contextlib.suppress(Exception):
            client.unsubscribe_topic(tag)
        bar.close()


class CampaignStopped(TendonGraspError):
    """The campaign a test of a Dask worker belongs to was interrupted."""


class _ClusterLink:
    """A Dask worker's line to its campaign, in place of a local worker's queue and stop
    event: each new step is an event of the campaign's topic (its bar), and once the
    campaign's stop event is set, the test stops at its next step (its bag closed, as a
    local worker's on SIGINT), and a queued one does not start."""

    def __init__(self, tag: str) -> None:
        from dask.distributed import Event, get_worker

        self.worker = get_worker()
        self.tag = tag
        self.stop = Event(f"{tag}-stop")

    def is_set(self) -> bool:
        return self.stop.is_set()

    def put_nowait(self, item: tuple) -> None:
        self.worker.log_event(self.tag, list(item))
        if self.stop.is_set():
            raise CampaignStopped("the campaign was interrupted")


#: One test at a time in a worker process: the lockstep trial's rclpy context and the
#: environment it reads (ROS_DOMAIN_ID) are the process's, whatever its threads.
_WORKER_TRIAL = threading.Lock()


def _run_on_worker(req: TrialRequest, name: str, ros_domain: str, tag: str):
    """One test on a Dask worker, :func:`_run_one` as a local worker runs it, on the
    campaign's ROS domain with the network rule (the worker's environment as it was
    afterwards); its (result, wall s)."""
    ours = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": ros_domain}
    with _WORKER_TRIAL:
        before = {k: os.environ.get(k) for k in ours}
        os.environ.update(ours)
        try:
            link = _ClusterLink(tag)
            return _run_one(req, name, link, link)
        finally:
            for k, v in before.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v


def load_campaign(path: str | None, study: Study | None = None) -> tuple[list[str], list[str]]:
    """The designs and grasps of a campaign file (default: the package's campaign.yaml).

    ``campaign: {designs: [...], grasps: [...]}``: each a non-empty list of names, each
    once, each defined in ``study`` (default: the package's study, which the trials use).

    Raises
    ------
    ConfigError
        Naming the file, the key, the value and what is expected.
    """
    file = Path(path) if path else config_dir() / "campaign.yaml"
    top = Section(load_yaml_mapping(file), str(file))
    c = top.section("campaign")
    study = study if study is not None else load_study()
    designs = c.strings("designs", choices=study.designs)
    grasps = c.strings("grasps", choices=[g.name for g in study.grasps])
    c.done()
    top.done()
    return designs, grasps


def _result_row(bag: Path) -> dict:
    """The analysis of a test's bag: its ``result.json`` when the trial finished (the same
    analysis, done when it ended), else an analysis of what the bag holds.

    A ``result.json`` that does not read as a result (not JSON, not an object, no boolean
    ``valid`` and list of ``reasons``) is an invalid row saying so: the test's record is
    damaged, and it counts as neither valid nor missing."""
    done = bag / "result.json"
    if done.exists():
        row, problem = _read_result(done)
        if problem is None:
            return _still_so(bag, done, row)
        return _invalid_row(
            bag, f"{done.name} is unreadable ({problem}): the test's record is damaged"
        )
    return analyze_run(bag).as_dict()


def _still_so(bag: Path, done: Path, row: dict) -> dict:
    """A test's result as its ``result.json`` says, unless a file of its bag changed after
    it was written (repaired in place, cut, replaced): then the bag is judged again, and
    the test is valid only if both judgements say so (the result also holds the online
    verdict, which the bag alone does not)."""
    written = done.stat().st_mtime_ns
    # (the trial's report.html, written after its result, is a view of it, not of the bag)
    newer = sorted(
        f.name
        for f in bag.iterdir()
        if f != done and f.name != REPORT_NAME and f.stat().st_mtime_ns > written
    )
    if not newer:
        return row
    again = analyze_run(bag).as_dict()
    changed = (
        f"the bag changed after its {done.name} was written ({', '.join(newer)}): judged again"
    )
    again["reasons"] = [*row["reasons"], *(r for r in again["reasons"] if r not in row["reasons"])]
    again["valid"] = bool(row["valid"] and again["valid"])
    again["notes"] = [*again.get("notes", []), changed]
    if not again["valid"]:
        again["reasons"].append(changed)
    return again


def _read_result(path: Path) -> tuple[dict, str | None]:
    """A test's ``result.json`` and None, or ``{}`` and what is wrong with it."""
    try:
        row = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as err:
        return {}, str(err)
    if not isinstance(row, dict):
        return {}, "not a JSON object"
    if not isinstance(row.get("valid"), bool) or not isinstance(row.get("reasons"), list):
        return {}, "no 'valid' true or false and no list of 'reasons'"
    if row["valid"] and row["reasons"]:
        return {}, "'valid' true beside reasons"
    return row, None


def _invalid_row(bag: Path, reason: str, design: str | None = None, grasp: str | None = None):
    """The row of a test that has no analysis to show: invalid, with ``reason``."""
    if design is None and "__" in bag.name:
        design, grasp = bag.name.split("__", 1)
    return {
        "run": str(bag),
        "valid": False,
        "reasons": [reason],
        "grasp": grasp,
        "design": design,
        "predicted_quality": None,
        "measured_quality": None,
        "quality_ratio": None,
        "predicted_volume_root": None,
        "measured_volume_root": None,
        "holds_used": 0,
    }


_progress_queue = None  # a worker's queue of (test, step, steps) for the parent's bar


_stopping = None  # a worker's view of the parent's stop event: set, queued tests do not start


def _init_worker(progress_queue, stopping) -> None:
    global _progress_queue, _stopping
    _progress_queue, _stopping = progress_queue, stopping
    progress_queue.put((WORKER_STARTED, os.getpid(), 0))


def _run_one(req: TrialRequest, name: str = "", queue=None, stopping=None) -> tuple[dict, float]:
    """One test (in a worker process for lockstep tests) and its wall time (s); TrialFailed
    as a result entry. Each new step goes to ``queue`` (default: the parent's progress
    queue, if there is one); a set ``stopping`` (default: the parent's stop event) keeps
    the test from starting."""
    queue = _progress_queue if queue is None else queue
    stopping = _stopping if stopping is None else stopping
    last = [None]

    def progress(info: dict) -> None:
        # steps under way; the idle before and after the plan reads as step -1
        if "event" in info:
            return
        if queue is not None and info["step"] >= 0 and info["step"] != last[0]:
            last[0] = info["step"]
            queue.put_nowait((name, info["step"], info["steps"]))

    t0 = time.perf_counter()
    if stopping is not None and stopping.is_set():
        return {"failed": "not run: the campaign was interrupted"}, 0.0
    try:
        result = run_trial(req, progress)
    except (TrialFailed, ValueError) as err:
        result = {"failed": str(err)}
    except Exception as err:  # one test's error is that test's failure, not the campaign's
        result = {"failed": f"{type(err).__name__}: {err}"}
    return result, time.perf_counter() - t0


def run(args: argparse.Namespace) -> int:
    designs, grasps = load_campaign(args.campaign)
    if args.scheduler is None:
        return _campaign(args, designs, grasps, None)
    if args.engine != "lockstep":
        raise ValueError("--scheduler runs lockstep tests (--engine lockstep) only")
    client = _connect(args.scheduler, args.scheduler_timeout)
    try:
        return _campaign(args, designs, grasps, client)
    finally:
        client.close()


def _campaign(args: argparse.Namespace, designs, grasps, client) -> int:
    """The campaign, its tests run on the workers of ``client``'s cluster (or locally)."""
    designs = args.designs or designs
    grasps = args.grasps or grasps
    out = Path(args.out)
    # a worker's working directory is not this one: it is given the paths from here
    where = out.absolute() if client is not None else out
    sim = args.sim_config
    if client is not None and sim:
        sim = str(Path(sim).absolute())
    tests = [(d, g) for d in designs for g in grasps]
    t0 = time.perf_counter()
    todo: list[tuple[int, str, TrialRequest]] = []
    for k, (design, grasp) in enumerate(tests):
        name = f"{design}__{grasp}"
        done = out / name / "result.json"
        if done.exists():
            recorded, problem = _read_result(done)
            if problem is None and recorded["valid"]:
                print(f"[{k + 1}/{len(tests)}] {name}: already recorded", file=sys.stderr)
                continue
            kept = _set_aside(out / name)
            why = "invalid" if problem is None else f"unreadable ({problem})"
            print(
                f"[{k + 1}/{len(tests)}] {name}: the recorded run is {why} (kept as"
                f" {kept.name}); running it again",
                file=sys.stderr,
            )
        todo.append(
            (
                k,
                name,
                TrialRequest(
                    grasp=grasp,
                    design=design,
                    max_steps=args.steps,
                    real_time_factor=args.real_time_factor,
                    clock_lag_limit_s=args.clock_lag_limit_s,
                    output_dir=str(where),
                    bag_name=name,
                    ramp_up_s=args.phases[0],
                    hold_s=args.phases[1],
                    ramp_down_s=args.phases[2],
                    sim_config=sim,
                    engine=args.engine,
                ),
            )
        )
    sim_s = 0.0
    failures: dict[str, str] = {}

    def report(k: int, name: str, result: dict, seconds: float) -> None:
        nonlocal sim_s
        if "failed" in result:
            failures[name] = str(result["failed"])
            print(f"[{k + 1}/{len(tests)}] {name}: failed: {result['failed']}", file=sys.stderr)
            return
        steps = result.get("steps_planned", 0)
        sim_s += steps * sum(args.phases)
        verdict = (
            ""
            if result.get("valid") is True
            else " INVALID: " + "; ".join(map(str, result.get("reasons") or ["no verdict"]))
        )
        print(
            f"[{k + 1}/{len(tests)}] {name}: {steps} steps in {seconds:.0f} s, quality"
            f" {result.get('measured_quality')} / {result.get('predicted_quality')}{verdict}",
            file=sys.stderr,
        )

    try:
        if client is not None and todo:
            with TerminateAsInterrupt():
                _run_on_cluster(client, todo, report, not args.no_progress)
        elif args.engine == "lockstep" and todo:
            with TerminateAsInterrupt():
                _run_parallel(todo, args.jobs or os.cpu_count() or 1, report, not args.no_progress)
        else:
            for k, name, req in todo:
                report(k, name, *_run_one(req))
    except KeyboardInterrupt:
        print("interrupted: finished tests are kept; rerun to continue", file=sys.stderr)
        return 130
    wall = time.perf_counter() - t0
    rows = [_test_row(out, d, g, failures) for d, g in tests]
    summary = summarize(rows)
    summary.update(
        tests=len(tests),
        wall_s=wall,
        simulated_plan_s=sim_s,
        real_time_factor_achieved=sim_s / wall if wall > 0 and sim_s else None,
    )
    out.mkdir(parents=True, exist_ok=True)
    plots = [
        p
        for p in (
            parity_rows_plot(rows, out / "fig9_quality_parity.png"),
            parity_rows_plot(rows, out / "fig10_volume_parity.png", volume=True),
        )
        if p
    ]
    summary["plots"] = [str(p) for p in plots]
    (out / "campaign_summary.json").write_text(
        json.dumps({"summary": summary, "runs": rows}, indent=1)
    )
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        for d in rows:
            print(
                f"{Path(d['run']).name:<36} predicted {d['predicted_quality']!s:>8.8}"
                f"  measured {d['measured_quality']!s:>8.8}"
                + ("" if d.get("valid") else "  INVALID: " + "; ".join(d.get("reasons", [])))
            )
        if "quality_slope" in summary:
            print(f"over {summary['runs_fitted']} valid tests (zero-intercept regressions):")
            for line in comparison_table(summary):
                print("  " + line)
        elif "regression" in summary:
            print(summary["regression"])
        for p in plots:
            print(f"plot: {p}")
        print(f"wall time {wall:.0f} s; bags in {out}")
    if summary["runs_invalid"]:
        print(
            f"{len(summary['runs_invalid'])} of {len(tests)} test(s) INVALID or not run, left"
            " out of the regressions (the campaign's result is partial); rerun the campaign"
            " to run them again",
            file=sys.stderr,
        )
    return 0 if summary["valid"] and summary["runs_analysed"] == len(tests) else 1


def _test_row(out: Path, design: str, grasp: str, failures: dict[str, str]) -> dict:
    """The row of one test of the campaign: its analysis, or, when it has no bag (it
    failed before recording, or was never run), an invalid row saying so: a test is never
    left out of the campaign's rows, so a partial campaign is never taken for a whole one."""
    name = f"{design}__{grasp}"
    bag = out / name
    if bag.exists():
        try:
            return _result_row(bag)
        except Exception as err:  # an analysis that fails is that test's reason
            return _invalid_row(bag, f"not analysed ({type(err).__name__}: {err})", design, grasp)
    why = failures.get(name)
    reason = f"no bag: the test failed ({why})" if why else "no bag: the test did not run"
    return _invalid_row(bag, reason, design, grasp)


def _set_aside(bag: Path) -> Path:
    """Rename an invalid test's bag to ``<name>.invalid-<k>`` (kept, never deleted)."""
    k = 1
    while (target := bag.with_name(f"{bag.name}.invalid-{k}")).exists():
        k += 1
    bag.rename(target)
    return target
