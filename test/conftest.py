"""Test-wide setup: the two tiers, the network rule, the ROS domains of this run alone.

Tiers
    A test that starts ROS processes or joins DDS (in this process or in a child) is marked
    ``rig`` (``pytestmark = pytest.mark.rig`` for a whole module); every other test is of
    the unit tier, which ``scripts/test.sh -m "not rig"`` runs alone, without a domain
    guard. A unit test runs with ``ROS_DOMAIN_ID`` set to :data:`NO_DOMAIN`, which is not a
    number, so rclpy refuses to start in it and in any process it starts: a test that joins
    DDS without its mark fails, and the failure says to mark it.

The network rule
    ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` is set here, before any test module imports
    rclpy, so every ROS process a test starts follows it; the domains are the guard's
    (``domain_guard.py``): a home domain for the run, and one of its own for each module
    with rig tests.

Rules CI enforces (``.ci/run``)
    A skip fails the run unless its reason is one of :data:`ALLOWED_SKIPS`
    (``TENDON_GRASP_NO_SKIPS=1``); an exception raised in a thread a test started fails
    that test (``filterwarnings`` in ``setup.cfg``); every test ends within the timeout of
    ``setup.cfg``.
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Iterator
from typing import TYPE_CHECKING

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# ROS 2 wheels in a venv: ament_index looks for packages under the venv prefix.
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)

from domain_guard import DomainWatch, rig_modules

if TYPE_CHECKING:  # rclpy only inside the fixtures: some tests run without it
    from rclpy.context import Context

#: ``ROS_DOMAIN_ID`` during a unit test: not a number, so rclpy.init fails (in the test's
#: process and in any process it starts) with "ROS_DOMAIN_ID is not an integral number".
NO_DOMAIN = "none-unit-tier"

#: The run's domains (``domain_guard.DomainWatch``); None while no guard runs (a run of the
#: unit tier alone never starts one).
WATCH: DomainWatch | None = None
#: The modules with rig tests: while one runs, ROS_DOMAIN_ID is its domain (or the home one).
RIG_MODULES: set[str] = set()
os.environ["ROS_DOMAIN_ID"] = NO_DOMAIN  # until a rig module runs: fixtures of others too


def _excludes_rig(markexpr: str) -> bool:
    """Whether a ``-m`` expression certainly leaves every rig test out (then the probe is
    not started while pytest collects; it starts after collection if a rig test is left)."""
    return " ".join(markexpr.split()) in ("not rig", "(not rig)")


def pytest_configure(config: pytest.Config) -> None:
    global WATCH
    config.addinivalue_line(
        "markers", "rig: the test starts ROS processes or joins DDS (the rig tier)"
    )
    if (
        WATCH is None
        and not config.option.collectonly
        and not _excludes_rig(config.option.markexpr or "")
        and not hasattr(config, "workerinput")
    ):
        WATCH = DomainWatch()  # the probe starts now, while pytest collects


#: Fixtures that start rclpy: a test using one is of the rig tier without a mark of its own.
RIG_FIXTURES = ("ctx",)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if any(f in getattr(item, "fixturenames", ()) for f in RIG_FIXTURES):
            item.add_marker(pytest.mark.rig)


def pytest_collection_finish(session: pytest.Session) -> None:
    global WATCH
    ros_modules = rig_modules(session.items)
    if session.config.option.collectonly or not ros_modules:
        if WATCH is not None:
            WATCH.close()
            WATCH = None
        return
    if WATCH is None:
        WATCH = DomainWatch()
    domain = WATCH.resolve(ros_modules)
    os.environ["ROS_DOMAIN_ID"] = NO_DOMAIN  # the rig modules' fixture sets theirs
    RIG_MODULES.update(ros_modules)
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    if reporter is not None:
        how = "given" if WATCH.forced is not None else "free"
        own = len(WATCH.module_domains)
        line = (
            f"ROS domain {domain} ({how}: no node on it; probed in {WATCH.waited_s:.1f} s);"
            f" {own} of {len(ros_modules)} modules with rig tests on a free domain of their own"
        )
        if WATCH.shared:
            line += f", {len(WATCH.shared)} on {domain} (too few free domains)"
        reporter.write_line(line)


@pytest.fixture(scope="module", autouse=True)
def _module_ros_domain(request):
    """A rig module's domain (its own, or the home one when too few were free) in
    ``ROS_DOMAIN_ID`` while its fixtures and tests run (the processes and rclpy contexts it
    starts inherit it); any other module runs with :data:`NO_DOMAIN` there."""
    name = getattr(request.module, "__name__", "")
    if WATCH is None or name not in RIG_MODULES:
        yield
        return
    domain = WATCH.domain_of(name) or WATCH.domain
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    try:
        yield
    finally:
        os.environ["ROS_DOMAIN_ID"] = NO_DOMAIN


@pytest.fixture(autouse=True)
def _unit_tier_joins_no_domain(request):
    """A unit test (not marked ``rig``) runs with no usable ROS domain."""
    if request.node.get_closest_marker("rig") is not None:
        yield
        return
    before = os.environ.get("ROS_DOMAIN_ID")
    os.environ["ROS_DOMAIN_ID"] = NO_DOMAIN
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("ROS_DOMAIN_ID", None)
        else:
            os.environ["ROS_DOMAIN_ID"] = before


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call):
    report = yield
    if (
        report.failed
        and item.get_closest_marker("rig") is None
        and "ROS_DOMAIN_ID is not an integral number" in str(report.longrepr)
    ):
        report.sections.append(
            (
                "tier",
                "this test starts rclpy (here or in a process it started) but is not marked "
                "rig: mark it @pytest.mark.rig (or its module pytestmark = pytest.mark.rig)",
            )
        )
    return report


@pytest.hookimpl(wrapper=True)
def pytest_runtest_teardown(item: pytest.Item, nextitem: pytest.Item | None):
    result = yield
    module = getattr(item, "module", None)
    last_of_module = nextitem is None or getattr(nextitem, "module", None) is not module
    if WATCH is not None and last_of_module:
        foreign = WATCH.foreign()
        if foreign:
            where = getattr(module, "__name__", item.nodeid)
            raise RuntimeError(
                f"foreign nodes on this run's ROS domains after {where}: "
                f"{'; '.join(foreign)}. Another graph shares the domain (or a test left a "
                "node running); results that rely on DDS are suspect. If a name is a node "
                "of ours, add it to PACKAGE_NODES in test/domain_guard.py."
            )
    return result


#: With TENDON_GRASP_NO_SKIPS=1 (.ci/run sets it) a skipped test fails the run unless its
#: reason contains one of these: CI must run every test. Each with why it may skip there.
ALLOWED_SKIPS = {
    # PyPI has no ROS launch packages: a venv of PyPI wheels runs the launch files' own
    # tests only on a ROS install; their arguments are checked without them
    # (test_hazard_launch_params).
    "could not import 'launch_ros'": "the ROS launch packages are not on PyPI",
}
NO_SKIPS = os.environ.get("TENDON_GRASP_NO_SKIPS") == "1"
_disallowed: list[str] = []


def _note_skip(report) -> None:
    if NO_SKIPS and report.skipped and not hasattr(report, "wasxfail"):
        text = str(report.longrepr)
        if not any(reason in text for reason in ALLOWED_SKIPS):
            _disallowed.append(f"{report.nodeid}: {text}")


def pytest_collectreport(report) -> None:
    _note_skip(report)


def pytest_runtest_logreport(report) -> None:
    _note_skip(report)


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    if _disallowed:
        reporter = session.config.pluginmanager.get_plugin("terminalreporter")
        if reporter is not None:
            reporter.write_line(
                f"{len(_disallowed)} test(s) skipped for a reason outside ALLOWED_SKIPS of "
                "test/conftest.py (TENDON_GRASP_NO_SKIPS=1: a failure):"
            )
            for line in _disallowed:
                reporter.write_line("  " + line)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def pytest_unconfigure(config: pytest.Config) -> None:
    if WATCH is not None:
        WATCH.close()


def pytest_terminal_summary(terminalreporter, exitstatus, config) -> None:
    """The test order's seed, even with -q: a failure that depends on the order is then
    repeated with ``--random-order-seed=N``."""
    try:
        from random_order.config import Config as RandomOrder
    except ImportError:
        return
    order = RandomOrder(config)
    if order.is_enabled:
        terminalreporter.write_line(
            f"test order: --random-order-bucket={order.bucket_type}"
            f" --random-order-seed={order.seed}"
        )


@pytest.fixture(scope="module")
def intact(tmp_path_factory):
    """Intact bags of many small chunks, with the mcap library's account of their layout
    (``damaged_bags.intact_bags``), for the tests that damage copies of them."""
    from damaged_bags import intact_bags

    return intact_bags(tmp_path_factory.mktemp("intact"))


CTX_LOG = logging.getLogger("test_ctx")


@pytest.fixture
def ctx(tmp_path) -> Iterator[Context]:
    """A context with both params files, and a simulated rig on a channel of this test,
    named in a rig.yaml of this test that the nodes get through their rig_config parameter."""
    import rclpy
    from rclpy.context import Context
    from trial_config import rig_yaml_of_own_channel

    from tendon_grasp_ros.hardware import load_rig_config
    from tendon_grasp_ros.hardware.sim import SimRig, load_sim_config, registry
    from tendon_grasp_ros.hardware.sim.demo_fingers import demo_fingers
    from tendon_grasp_ros.nodes import ros_common as rc

    rig_yaml = rig_yaml_of_own_channel(tmp_path, "test_np")
    rig = SimRig(load_sim_config(), load_rig_config(rig_yaml), demo_fingers(), CTX_LOG)
    rig.start(real_time_factor=1.0)
    context = Context()
    rclpy.init(
        context=context,
        args=[
            "test",
            "--ros-args",
            *rc.rig_params_files(),
            "-p",
            f"rig_config:={rig_yaml}",
        ],
    )
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)
        rig.close()
        assert registry._rigs.get(rig.bus_channel) is None
