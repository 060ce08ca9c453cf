"""The environment of a ROS process of this package, with the network rule applied."""

from __future__ import annotations

import os
import sys


def ros_environment() -> dict[str, str]:
    """This process's environment with the network rule applied."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("ROS_DOMAIN_ID", "42")
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    env["PYTHONUNBUFFERED"] = "1"
    return env


#: A probe of one domain, run in its own process before any rclpy of the caller starts:
#: prints ``free`` if no other node shows up within the window, else ``busy``.
_PROBE = """
import sys, time
import rclpy
rclpy.init()
node = rclpy.create_node("domain_probe")
end, busy = time.monotonic() + float(sys.argv[1]), False
while time.monotonic() < end and not busy:
    rclpy.spin_once(node, timeout_sec=0.1)
    busy = any(n != "domain_probe" for n in node.get_node_names())
print("busy" if busy else "free", flush=True)
node.destroy_node()
rclpy.shutdown()
"""
#: The ROS default and the domains the package's scripts use by default (env.sh, the CI):
#: a benchmark's probe and the test suite's both skip them.
DEFAULT_DOMAINS = (0, 42, 57)
#: ``1``: the ``ROS_DOMAIN_ID`` given was found free by whoever set it, who watches it
#: (the test suite runs the benchmarks on a domain of its own, where its guard's node is):
#: :func:`use_free_domain` keeps it without a probe.
DOMAIN_CHECKED_ENV = "TENDON_GRASP_DOMAIN_CHECKED"


def _domain_free(domain: int, probe_s: float) -> bool:
    import subprocess

    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    out = subprocess.run(
        [sys.executable, "-c", _PROBE, str(probe_s)],
        env=env, capture_output=True, text=True, timeout=probe_s + 30,
    )  # fmt: skip
    return out.stdout.strip() == "free"


def use_free_domain(start: int, probe_s: float = 2.5, tries: int = 12) -> int:
    """Set ``ROS_DOMAIN_ID`` for this process and its children to a domain on which no node
    of this host is seen (a benchmark's graph must not meet another's), starting at
    ``start``. A ``ROS_DOMAIN_ID`` already set is the caller's choice: it is kept if it is
    free, and refused if not. The network rule (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``)
    is applied first. Call it before any rclpy of this process starts. With
    :data:`DOMAIN_CHECKED_ENV` set to ``1`` a given ``ROS_DOMAIN_ID`` is kept unprobed.

    Raises
    ------
    RuntimeError
        If the given domain, or ``tries`` candidate domains, have nodes on them.
    """
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    given = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if given:
        if os.environ.get(DOMAIN_CHECKED_ENV) == "1":
            return int(given)
        if not _domain_free(int(given), probe_s):
            raise RuntimeError(
                f"ROS_DOMAIN_ID={given} has other nodes on it: run elsewhere (unset"
                " ROS_DOMAIN_ID to let this pick a free domain, or set a free one)"
            )
        return int(given)
    tried: list[int] = []
    domain = start
    while len(tried) < tries:
        domain = 1 + (domain - 1) % 101
        if domain not in DEFAULT_DOMAINS and domain not in tried:
            tried.append(domain)
            if _domain_free(domain, probe_s):
                os.environ["ROS_DOMAIN_ID"] = str(domain)
                return domain
        domain += 1
    raise RuntimeError(
        f"no free ROS domain among {tried}: every one has nodes on it; set ROS_DOMAIN_ID"
    )
