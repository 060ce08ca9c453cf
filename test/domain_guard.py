"""The test run's ROS domains: found free by a probe, one per rig-tier module, and watched.

``conftest.py`` starts the probe (:class:`DomainWatch`) before any test module imports
rclpy, so every ROS process a test of the rig tier starts (in this process or as a child,
which inherits the environment) follows the network rule:
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and the domain chosen here in
``ROS_DOMAIN_ID``. A run with no test of the rig tier (``-m "not rig"``) starts no guard.

Choosing the domains
    A guard process (this file run as a script) joins ``PROBE_WIDTH`` candidate domains at
    once (from a pid-derived start in 1..101, never 0 nor the scripts' and benchmarks'
    defaults) and lists the nodes it sees on each for ``DISCOVERY_WINDOW_S``. The free
    candidates (without a node) are the run's: the first is the run's home domain, and
    each test module with tests of the rig tier (marked ``rig``: :func:`rig_modules`) gets
    one of the others to itself, set in ``ROS_DOMAIN_ID`` while its tests and fixtures
    run, so no module's nodes (a rig it started, one still leaving the graph) meet
    another's. When fewer are free than there are such modules, the rest share the home
    domain (a line says so).
    When none is free, another round tries other domains; after ``PROBE_ROUNDS`` rounds the
    session stops, naming the nodes found. ``TENDON_GRASP_TEST_DOMAIN_ID`` forces one
    domain for every module, which is still checked: the session stops, naming the nodes,
    if any is there. The window: Fast DDS participants on this host mostly discover each
    other within 0.2 s, but about a third of the time the first announcements are missed
    and discovery waits for the periodic one (every 3 s), up to 3.3 s measured; hence 4 s.
    The probe runs while pytest collects the tests.

Watching the domains
    The guard then stays on the run's domains (its hidden node ``_test_guard_<pid>`` shows
    them taken to the probes of other runs) and follows their graphs. After each test
    module it is asked what it saw, and the module's last test errors, naming the node and
    its domain, if a node is foreign (not started by this run, or left running by it),
    that is when:

    * its name is none of ours, in the root namespace: the package's nodes
      (``PACKAGE_NODES`` and the names the nodes in ``tendon_grasp_ros/nodes`` give
      themselves) and the node names the test files create (``Node("...")``,
      ``create_node("...")``, ``probe_node("...")`` or the rig watchers' ``RigWatcher("...")``
      and ``Probe("...")``, read from them), and those of the benchmarks in ``bench/``
      (which ``test_benches_quick.py`` runs); another run's guard (``_test_guard_<pid>``)
      probing the domains for free ones of its own sees this run's guard and leaves: it is
      let pass, unless it stays (below);
    * at the end of the module two nodes on its domain have one name: a module stops what
      it started;
    * it was there at the end of a module more than ``LINGER_S`` ago and has been ever
      since, and its process still runs (:func:`ghost`): a process of ours is stopped at the
      end of its module, and one that was killed
      leaves the graph within the 20 s DDS lease (``LINGER_S`` allows for a lease checked late).

    Each foreign node is reported once. A query costs a pipe round trip (0.3 s more when a
    node other than the guard is there).
"""

from __future__ import annotations

import json
import os
import queue
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

import pytest

from tendon_grasp_ros.common.ros_env import DEFAULT_DOMAINS

DISCOVERY_WINDOW_S = 4.0  # see the module docstring
PROBE_WIDTH = 40  # domains probed at once: the home domain and one per ROS module (30)
PROBE_ROUNDS = 2
RESERVED_DOMAINS = set(DEFAULT_DOMAINS)  # the ROS default and the scripts' defaults
DOMAIN_STRIDE = 37  # coprime with 101: the candidates go through 1..101
POLL_S = 0.25  # the guard's graph poll
SETTLE_S = 0.3  # before a second look when nodes are there (a stopped one leaving)
LINGER_S = 45.0  # > the 20 s participant lease of Fast DDS: a destroyed node of a test was
# seen 31 s after its module ended on a machine loaded beyond its two cores (its leave
# announcement lost, the lease then checked late)
GUARD_PREFIX = "_test_guard_"
GUARD_NAME = f"{GUARD_PREFIX}{os.getpid()}"
FORCE_ENV = "TENDON_GRASP_TEST_DOMAIN_ID"
PACKAGE_NODES = (
    "tension_controller",
    "jr3_node",
    "sim_rig",
    "experiment_node",
    "theory_node",
    "replay_node",
    # the package's probe of a domain for a free one (common/ros_env.py): a visitor that
    # leaves within its window (one that stays is caught by the rules above)
    "domain_probe",
)
HERE = Path(__file__).resolve().parent


def candidate_domains(start: int, count: int) -> list[int]:
    """``count`` domains in 1..101 from a ``start``-derived one, none of ``RESERVED_DOMAINS``."""
    out: list[int] = []
    k = 0
    while len(out) < count and k < 101:
        d = 1 + (start + k * DOMAIN_STRIDE) % 101
        if d not in RESERVED_DOMAINS and d not in out:
            out.append(d)
        k += 1
    return out


def known_node_names() -> set[str]:
    """The package's node names and the node names the test files and the benchmarks (run
    by test_benches_quick.py) create."""
    names = set(PACKAGE_NODES)
    benches = sorted((HERE.parent / "bench").glob("*.py"))
    for path in [*(HERE.parent / "tendon_grasp_ros" / "nodes").glob("*.py"), *benches]:
        names.update(re.findall(r"super\(\)\.__init__\(\s*[\"'](\w+)[\"']", path.read_text()))
    for path in [*HERE.rglob("*.py"), *benches]:
        names.update(
            re.findall(
                r"(?:\bNode|create_node|probe_node|RigWatcher|Probe)\(\s*[\"'](\w+)[\"']",
                path.read_text(),
            )
        )
    return names


# -- the guard process ----------------------------------------------------------------------
def _emit(doc: dict) -> None:
    print(json.dumps(doc), flush=True)


def guard_main(argv: list[str]) -> None:
    """``domain_guard.py WINDOW_S NAME DOMAIN...``: probe the domains; then, told on stdin which
    free ones to keep (``keep D...``), watch those, answering ``check`` lines with what it
    saw on each (JSON lines on stdout)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    window, name, domains = float(argv[0]), argv[1], [int(d) for d in argv[2:]]
    joined: dict[int, tuple[Context, Node]] = {}
    for d in domains:
        ctx = Context()
        rclpy.init(context=ctx, domain_id=d)
        node = Node(name, context=ctx, enable_rosout=False, start_parameter_services=False)
        joined[d] = (ctx, node)

    def others(node: Node) -> list[str]:
        return sorted(
            f"{ns.rstrip('/')}/{n}" for n, ns in node.get_node_names_and_namespaces() if n != name
        )

    def leave(d: int) -> None:
        ctx, node = joined.pop(d)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)

    seen: dict[int, set[str]] = {d: set() for d in domains}
    deadline = time.monotonic() + window
    while time.monotonic() < deadline and not all(seen.values()):
        for d, (_, node) in joined.items():
            seen[d].update(others(node))
        time.sleep(0.05)
    free = [d for d in domains if not seen[d]]
    for d in set(domains) - set(free):
        leave(d)
    _emit({"probe": {str(d): sorted(seen[d]) for d in domains}, "free": free})
    if not free:
        return
    commands: queue.Queue[str] = queue.Queue()

    def read_stdin() -> None:
        for line in sys.stdin:
            commands.put(line.strip())
        commands.put("quit")  # the test run is gone

    threading.Thread(target=read_stdin, daemon=True).start()
    first = commands.get()
    if not first.startswith("keep "):
        for d in list(joined):
            leave(d)
        return
    kept = [int(d) for d in first.split()[1:]]
    for d in set(joined) - set(kept):
        leave(d)
    watches = {d: GraphWatch(joined[d][1], others) for d in kept}

    while True:
        try:
            cmd = commands.get(timeout=POLL_S)
        except queue.Empty:
            for w in watches.values():
                w.poll()
            continue
        if cmd != "check":
            break
        polled = {d: w.poll() for d, w in watches.items()}
        if any(polled.values()):
            time.sleep(SETTLE_S)
            polled = {d: w.poll() for d, w in watches.items()}
        _emit(
            {
                "now": time.monotonic(),
                "domains": {str(d): w.report(polled[d]) for d, w in watches.items()},
            }
        )
    for d in list(joined):
        leave(d)


class GraphWatch:
    """The guard's view of one domain: the nodes there and since when each has been."""

    def __init__(self, node, others) -> None:
        self.node, self.others = node, others
        # One node instance is told from the next of the same name by the endpoint of its
        # /rosout publisher (every rclpy node has one), so back-to-back trials, each with
        # its own experiment_node, do not read as one node that lingers.
        self.present: dict[str, float] = {}  # instance -> continuously present since
        self.since: dict[str, float] = {}  # name -> since of its oldest instance now present
        self.seen_now: set[str] = set()

    def instances(self, names: list[str]) -> list[str]:
        gids: dict[str, set[str]] = {}
        try:
            for info in self.node.get_publishers_info_by_topic("/rosout"):
                n = f"{info.node_namespace.rstrip('/')}/{info.node_name}"
                gids.setdefault(n, set()).add(bytes(info.endpoint_gid).hex())
        except Exception:  # a graph query failing as a node leaves: names alone, this poll
            gids = {}
        return [f"{n}#{g}" for n in names for g in sorted(gids.get(n) or {""})]

    def poll(self) -> list[str]:
        now, names = time.monotonic(), self.others(self.node)
        keys = self.instances(names)
        for k in set(self.present) - set(keys):
            del self.present[k]
        for k in keys:
            self.present.setdefault(k, now)
        self.since.clear()
        self.oldest: dict[str, str] = {}  # name -> its oldest instance now present
        for k, t in self.present.items():
            n = k.split("#", 1)[0]
            if t < self.since.get(n, float("inf")):
                self.since[n], self.oldest[n] = t, k
        self.seen_now.update(names)
        return names

    def report(self, names: list[str]) -> dict:
        out = {
            "nodes": names,
            "since": dict(self.since),
            "oldest": dict(getattr(self, "oldest", {})),
            "seen": sorted(self.seen_now),
        }
        self.seen_now.clear()
        return out


# -- the test run's side --------------------------------------------------------------------
class DomainGuard:
    """The guard process of a probe round, read by a thread."""

    def __init__(self, domains: list[int]) -> None:
        self.domains = domains
        # a file, not a pipe nobody reads, which could fill up; closed by close()
        self.stderr = tempfile.TemporaryFile("w+")  # noqa: SIM115
        self.proc = subprocess.Popen(
            [sys.executable, __file__, str(DISCOVERY_WINDOW_S), GUARD_NAME, *map(str, domains)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self.stderr,
            text=True,
            env=dict(os.environ, PYTHONUNBUFFERED="1"),
            start_new_session=True,  # Ctrl-C stops the run, which then stops its guard
        )
        self.lines: queue.Queue[str] = queue.Queue()
        self.logged: list[str] = []  # its stdout lines that are not answers
        self.answered = False
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            if line.startswith("{"):
                self.lines.put(line)
            else:  # the middleware logs to stdout too (a stale shared-memory port, say)
                self.logged.append(line)

    def answer(self, timeout_s: float) -> dict:
        """The next JSON line of the guard; RuntimeError if none comes within ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                doc = json.loads(self.lines.get(timeout=0.1))
                self.answered = True
                return doc
            except queue.Empty:
                if self.proc.poll() is not None and self.lines.empty():
                    break
        raise RuntimeError(f"the ROS domain guard did not answer in {timeout_s} s{self._why()}")

    def _why(self) -> str:
        if self.proc.poll() is None:
            return " (still running)"
        self.stderr.seek(0)
        out = "".join(self.logged)[-1000:]
        return f"; it exited with {self.proc.returncode}: {out}{self.stderr.read()[-2000:]}"

    def _send(self, line: str) -> None:
        try:
            self.proc.stdin.write(line + "\n")
            self.proc.stdin.flush()
        except OSError as err:
            raise RuntimeError(f"the ROS domain guard is gone ({err}){self._why()}") from err

    def keep(self, domains: list[int]) -> None:
        """Watch these (free) domains from now on and leave the others."""
        self._send("keep " + " ".join(map(str, domains)))

    def check(self) -> dict:
        self._send("check")
        return self.answer(10.0)

    def close(self) -> None:
        """Stop the guard: at once while it probes (SIGINT: rclpy leaves the graph), or
        when it has read ``quit``."""
        if self.proc.poll() is None:
            try:
                if self.answered:
                    self.proc.stdin.write("quit\n")
                    self.proc.stdin.close()
                else:
                    self.proc.send_signal(signal.SIGINT)
                self.proc.wait(5.0)
            except (OSError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait(5.0)
        self.stderr.close()


def fast_dds_pid16(instance: str) -> int | None:
    """The low 16 bits of the pid in a node instance's gid (``name#gid``; Fast DDS, vendor
    01.0f, writes them into bytes 4-5 of every GUID); None for another vendor or no gid."""
    gid = instance.split("#", 1)[1] if "#" in instance else ""
    if len(gid) < 12 or not gid.startswith("010f"):
        return None
    return int.from_bytes(bytes.fromhex(gid[8:12]), "little")


def ghost(instance: str, seen_since_s: float | None = None) -> bool:
    """Whether a node instance (``name#gid``, its /rosout publisher's endpoint gid) is what
    the graph still shows of a process that has ended: its leave announcement lost, its lease
    checked late (seen for minutes on a machine loaded beyond its two cores). Fast DDS
    (vendor 01.0f) writes the low 16 bits of the participant's pid into bytes 4-5 of every
    GUID; no process of this host with those bits means none of ours runs it. With
    ``seen_since_s`` (``time.monotonic()`` when the instance was first seen), a process with
    those bits that started after that cannot have made it either: a pid reused (this host
    wraps its pids at 32768, and a suite starts hundreds of processes). Other vendors, or a
    pid that may be alive: not a ghost."""
    pid16 = fast_dds_pid16(instance)
    if pid16 is None:
        return False
    try:
        alive = [int(p) for p in os.listdir("/proc") if p.isdigit() and int(p) & 0xFFFF == pid16]
    except OSError:
        return False
    if seen_since_s is None:
        return not alive
    boot_offset = time.clock_gettime(time.CLOCK_BOOTTIME) - time.monotonic()
    return not any(
        (start := process_start_s(pid)) is None or start - boot_offset <= seen_since_s + 0.5
        for pid in alive
    )


def owners(instance: str) -> str:
    """The live processes whose pid matches a Fast DDS node instance's (see :func:`ghost`),
    each with its age and command line: what to look at when a node stays."""
    pid16 = fast_dds_pid16(instance)
    if pid16 is None:
        return "not a Fast DDS participant"
    boot_now = time.clock_gettime(time.CLOCK_BOOTTIME)
    out = []
    for p in os.listdir("/proc"):
        if not (p.isdigit() and int(p) & 0xFFFF == pid16):
            continue
        try:
            cmd = Path(f"/proc/{p}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        start = process_start_s(int(p))
        age = "" if start is None else f", started {boot_now - start:.0f} s ago"
        out.append(f"pid {p}{age}: {cmd.strip()[:160]}")
    return "; ".join(out) or f"no process of pid {pid16}"


def process_start_s(pid: int) -> float | None:
    """When process ``pid`` started (s since boot; None: it is gone or unreadable)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    ticks = int(stat[stat.rindex(")") + 2 :].split()[19])  # field 22, starttime
    return ticks / os.sysconf("SC_CLK_TCK")


def rig_modules(items) -> list[str]:
    """The modules (by name, in order) of the collected ``items`` that have a test of the
    rig tier (marked ``rig``): each gets a domain of its own."""
    out: list[str] = []
    for item in items:
        name = getattr(getattr(item, "module", None), "__name__", None)
        if name and name not in out and item.get_closest_marker("rig") is not None:
            out.append(name)
    return out


class DomainWatch:
    """The run's domains: chosen by probing, then watched after every test module."""

    def __init__(self) -> None:
        forced = os.environ.get(FORCE_ENV)
        if forced is not None and not (forced.isdigit() and 0 <= int(forced) <= 232):
            raise pytest.UsageError(f"{FORCE_ENV}={forced!r}: give a ROS domain id, 0..232")
        self.forced = int(forced) if forced is not None else None
        all_domains = candidate_domains(os.getpid(), PROBE_ROUNDS * PROBE_WIDTH)
        self.rounds = (
            [[self.forced]]
            if self.forced is not None
            else [
                all_domains[i : i + PROBE_WIDTH]
                for i in range(0, PROBE_ROUNDS * PROBE_WIDTH, PROBE_WIDTH)
            ]
        )
        self.guard: DomainGuard | None = DomainGuard(self.rounds[0])  # meanwhile pytest collects
        self.domain: int | None = None  # the home domain
        self.module_domains: dict[str, int] = {}  # ROS module -> its own domain
        self.shared: list[str] = []  # ROS modules on the home domain (too few were free)
        self.waited_s = 0.0
        self.known = known_node_names() | {GUARD_NAME}
        self.check_times: dict[str, list[float]] = {}  # per domain
        self.reported: set[str] = set()

    def resolve(self, ros_modules: list[str]) -> int:
        """The home domain, and one domain of its own for each of ``ros_modules`` while
        free ones last (probing more rounds if none is free); ``pytest.exit`` if none is."""
        t0 = time.monotonic()
        busy: dict[str, list[str]] = {}
        free: list[int] = []
        for i, domains in enumerate(self.rounds):
            if i:
                self.guard = DomainGuard(domains)
            try:
                result = self.guard.answer(DISCOVERY_WINDOW_S + 30.0)
            except RuntimeError as err:
                self.close()
                pytest.exit(str(err), returncode=pytest.ExitCode.USAGE_ERROR)
            busy.update({d: names for d, names in result["probe"].items() if names})
            free = result["free"]
            if free:
                break
            self.guard.close()
        self.waited_s = time.monotonic() - t0
        if not free:
            self.guard = None
            found = "; ".join(f"domain {d}: {', '.join(n)}" for d, n in busy.items())
            if self.forced is not None:
                msg = (
                    f"{FORCE_ENV}={self.forced}: ROS domain {self.forced} is in use by nodes "
                    f"this test run did not start ({found}). Stop them, or choose another "
                    f"domain (or unset {FORCE_ENV} to let the run find a free one)."
                )
            else:
                msg = (
                    f"no free ROS domain for the tests after {PROBE_ROUNDS} rounds of "
                    f"{PROBE_WIDTH}: {found}. Stop those graphs or set {FORCE_ENV} to a free "
                    "domain."
                )
            pytest.exit(msg, returncode=pytest.ExitCode.USAGE_ERROR)
        self.domain, spare = free[0], list(free[1:])
        for module in ros_modules:
            if spare:
                self.module_domains[module] = spare.pop(0)
            else:
                self.shared.append(module)
        try:
            self.guard.keep([self.domain, *self.module_domains.values()])
        except RuntimeError as err:
            self.close()
            pytest.exit(str(err), returncode=pytest.ExitCode.USAGE_ERROR)
        os.environ["ROS_DOMAIN_ID"] = str(self.domain)
        return self.domain

    def domain_of(self, module: str) -> int | None:
        """A ROS module's own domain (None: it runs on the home domain)."""
        return self.module_domains.get(module)

    def foreign(self) -> list[str]:
        """Nodes on the run's domains that this run did not start (or left running), not
        yet reported, each with its domain and the reason (the module docstring's rules)."""
        if self.guard is None:
            return []
        a = self.guard.check()
        now = a["now"]
        found: dict[str, str] = {}
        for d, g in a["domains"].items():
            counts = Counter(g["nodes"])
            times = self.check_times.setdefault(d, [])
            for n in sorted(set(g["seen"]) | set(counts)):
                if n.startswith(f"/{GUARD_PREFIX}"):
                    continue  # another run's guard probing: it leaves (or lingers, below)
                if n.removeprefix("/") not in self.known:  # ours are all in the root namespace
                    found[f"{n} on domain {d}"] = "a node name none of ours uses"
            for n, c in counts.items():
                key = f"{n} on domain {d}"
                if c > 1:
                    found.setdefault(key, f"{c} nodes of this name left at the end of the module")
                first = g["since"][n]  # continuously present since (the guard's clock)
                stayed = any(first < t < now - LINGER_S for t in times)
                oldest = g.get("oldest", {}).get(n, "")
                if stayed and not ghost(oldest, first):
                    found.setdefault(
                        key,
                        f"there for {now - first:.0f} s, across module ends; {owners(oldest)}",
                    )
            times.append(now)
        out = [f"{n} ({why})" for n, why in found.items() if n not in self.reported]
        self.reported.update(found)
        return out

    def close(self) -> None:
        if self.guard is not None:
            self.guard.close()
            self.guard = None


if __name__ == "__main__":
    guard_main(sys.argv[1:])
