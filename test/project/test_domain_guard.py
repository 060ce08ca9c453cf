"""The test run's ROS domain guard (test/conftest.py): its rules on what it sees, and the
guard process itself finding a node on a domain it watches."""

from __future__ import annotations

import os
import subprocess
import sys
from types import SimpleNamespace

import conftest
import pytest
from domain_guard import DomainGuard, DomainWatch, candidate_domains, rig_modules
from waits import wait_for

rclpy = pytest.importorskip("rclpy")


class CannedGuard:
    """Answers each check with the next of ``answers``."""

    def __init__(self, answers: list[dict]) -> None:
        self.answers = list(answers)

    def check(self) -> dict:
        return self.answers.pop(0)


def watch_with(answers: list[dict]) -> DomainWatch:
    w = DomainWatch.__new__(DomainWatch)  # no probe process: the rules alone
    w.guard = CannedGuard(answers)
    w.known = {"sim_rig", "experiment_node"}
    w.check_times = {}
    w.reported = set()
    return w


def graph(nodes: list[str], since: float) -> dict:
    return {"nodes": nodes, "since": {n: since for n in nodes}, "seen": nodes}


def test_an_unknown_node_is_reported_with_its_domain_once():
    w = watch_with(
        [
            {"now": 10.0, "domains": {"17": graph(["/sim_rig", "/intruder"], 9.0)}},
            {"now": 20.0, "domains": {"17": graph(["/intruder"], 9.0)}},
        ]
    )
    found = w.foreign()
    assert len(found) == 1 and "/intruder on domain 17" in found[0], found
    assert w.foreign() == []  # told once


def test_two_nodes_of_one_name_at_a_module_end_are_reported():
    w = watch_with([{"now": 5.0, "domains": {"3": graph(["/sim_rig", "/sim_rig"], 4.0)}}])
    (found,) = w.foreign()
    assert "/sim_rig on domain 3" in found and "2 nodes of this name" in found


def test_a_node_of_ours_left_running_across_module_ends_is_reported_on_its_domain():
    # there since t=1 on domain 8, still there at checks 100 s apart (> LINGER_S); a node on
    # another domain that came and went is not
    w = watch_with(
        [
            {"now": 2.0, "domains": {"8": graph(["/sim_rig"], 1.0), "9": graph([], 0)}},
            {"now": 3.0, "domains": {"8": graph(["/sim_rig"], 1.0), "9": graph([], 0)}},
            {"now": 100.0, "domains": {"8": graph(["/sim_rig"], 1.0), "9": graph([], 0)}},
        ]
    )
    assert w.foreign() == [] and w.foreign() == []
    (found,) = w.foreign()
    assert "/sim_rig on domain 8" in found and "across module ends" in found


def test_another_runs_guard_probing_passes_and_one_that_stays_is_reported():
    """Another run's guard seen while it probes (it then picks other domains) is no
    intruder; one still there across module ends more than LINGER_S apart is a run that
    keeps this domain too."""
    other = "/_test_guard_99999"
    w = watch_with(
        [
            {"now": 10.0, "domains": {"4": {**graph([], 0), "seen": [other]}}},
            {"now": 20.0, "domains": {"4": graph([other], 15.0)}},
            {"now": 30.0, "domains": {"4": graph([other], 15.0)}},
            {"now": 90.0, "domains": {"4": graph([other], 15.0)}},
        ]
    )
    assert w.foreign() == [] and w.foreign() == [] and w.foreign() == []
    (found,) = w.foreign()
    assert f"{other} on domain 4" in found and "across module ends" in found


def fast_dds_gid(pid: int) -> str:
    """A /rosout endpoint gid as Fast DDS makes it for a participant of process ``pid``."""
    return "010f" + "78fd" + (pid & 0xFFFF).to_bytes(2, "little").hex() + "e9f4" + "00" * 8


def test_a_lingering_node_whose_process_has_ended_is_a_ghost_not_an_intruder():
    """The graph can show a node minutes after its process ended (its leave announcement
    lost on a loaded machine): with no process of that pid on this host it is not reported;
    with the pid of a running process (this one's) it is."""
    import os
    import time

    from domain_guard import ghost, process_start_s

    alive = {int(p) & 0xFFFF for p in os.listdir("/proc") if p.isdigit()}
    dead = next(k for k in range(1, 0xFFFF) if k not in alive)
    assert ghost(f"/sim_rig#{fast_dds_gid(dead)}")
    assert not ghost(f"/sim_rig#{fast_dds_gid(os.getpid())}")
    assert not ghost("/sim_rig#") and not ghost("/sim_rig#" + "01aa" + "00" * 14)  # not told
    # A pid reused: the node was seen before the process of that pid (this one) started.
    boot_offset = time.clock_gettime(time.CLOCK_BOOTTIME) - time.monotonic()
    started = process_start_s(os.getpid()) - boot_offset
    now = time.monotonic()
    assert ghost(f"/sim_rig#{fast_dds_gid(os.getpid())}", started - 60.0)
    assert not ghost(f"/sim_rig#{fast_dds_gid(os.getpid())}", now)
    for pid, since, reported in (
        (dead, now, False),
        (os.getpid(), now, True),
        (os.getpid(), started - 60.0, False),
    ):
        key = f"/sim_rig#{fast_dds_gid(pid)}"
        at = {"nodes": ["/sim_rig"], "since": {"/sim_rig": since}, "oldest": {"/sim_rig": key}}
        w = watch_with(
            [
                {"now": since + t, "domains": {"8": {**at, "seen": ["/sim_rig"]}}}
                for t in (1.0, 99.0)
            ]
        )
        assert w.foreign() == []
        found = w.foreign()
        assert bool(found) is reported, (pid, since)
        if found:  # the process holding the pid is named, to look at
            assert f"pid {os.getpid()}, started" in found[0] and "python" in found[0], found


class FakeItem:
    def __init__(self, module: str, rig: bool) -> None:
        self.module = SimpleNamespace(__name__=module)
        self.rig = rig

    def get_closest_marker(self, name: str):
        return object() if self.rig and name == "rig" else None


def test_a_module_with_a_rig_test_gets_a_domain_and_a_unit_module_none():
    items = [FakeItem("a", False), FakeItem("b", True), FakeItem("a", False), FakeItem("c", False)]
    items += [FakeItem("c", True), FakeItem("b", True)]
    assert rig_modules(items) == ["b", "c"]


@pytest.mark.rig
def test_this_module_runs_on_a_domain_of_its_own():
    WATCH = conftest.WATCH
    own = WATCH.domain_of(__name__)
    if own is None:  # fewer free domains than ROS modules, or one forced for the run
        assert WATCH.forced is not None or __name__ in WATCH.shared
        return
    assert os.environ["ROS_DOMAIN_ID"] == str(own) != str(WATCH.domain)
    assert len(set(WATCH.module_domains.values())) == len(WATCH.module_domains)


@pytest.mark.rig
def test_the_guard_process_sees_a_node_on_a_domain_it_keeps():
    WATCH = conftest.WATCH
    taken = {WATCH.domain, *WATCH.module_domains.values()}
    candidates = [d for d in candidate_domains(os.getpid() + 11, 12) if d not in taken][:4]
    guard = DomainGuard(candidates)
    try:
        free = guard.answer(30.0)["free"]
        if not free:
            pytest.fail(f"no free domain among {candidates} for the guard test")
        domain = free[0]
        guard.keep([domain])
        assert guard.check()["domains"][str(domain)]["nodes"] == []
        from rclpy.context import Context
        from rclpy.node import Node

        ctx = Context()
        rclpy.init(context=ctx, domain_id=domain)
        name = "guard_" + "visitor"  # (not a literal the guard's known-name scan reads)
        node = Node(name, context=ctx)
        try:

            def seen() -> list[str]:
                return guard.check()["domains"][str(domain)]["nodes"]

            # discovery on this host: up to 3.3 s measured (see conftest)
            assert wait_for(lambda: f"/{name}" in seen(), 15.0), seen()
        finally:
            node.destroy_node()
            rclpy.try_shutdown(context=ctx)
    finally:
        guard.close()


def test_a_unit_test_can_start_no_rclpy_here_nor_in_a_process_it_starts():
    from rclpy.context import Context

    assert os.environ["ROS_DOMAIN_ID"] == conftest.NO_DOMAIN
    ctx = Context()
    with pytest.raises(Exception, match="ROS_DOMAIN_ID is not an integral number"):
        rclpy.init(context=ctx)
    child = subprocess.run(
        [sys.executable, "-c", "import rclpy; rclpy.init()"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert child.returncode != 0 and "ROS_DOMAIN_ID is not an integral number" in child.stderr


@pytest.mark.rig
def test_a_rig_test_runs_on_a_domain_of_the_run():
    domain = os.environ["ROS_DOMAIN_ID"]
    assert domain.isdigit() and int(domain) in {
        conftest.WATCH.domain,
        *conftest.WATCH.module_domains.values(),
    }
