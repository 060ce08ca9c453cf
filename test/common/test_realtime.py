"""Real-time scheduling of a whole process (``process_priority``): every thread moved, the
ones already real-time kept, later threads inheriting it; refused cleanly where not allowed.

The scheduling runs in a child process, so the test process stays on normal scheduling."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import textwrap

import pytest

from tendon_grasp_ros.common import realtime

LOG = logging.getLogger("test_realtime")

CHILD = textwrap.dedent(
    """
    import json, logging, os, threading
    from tendon_grasp_ros.common.realtime import raise_process_priority, raise_thread_priority

    log = logging.getLogger("child")
    go, done = threading.Event(), threading.Event()
    ids = {}

    def waiter(name, prio=0):
        if prio:
            ids[name + "_allowed"] = raise_thread_priority(prio, name, log)
        ids[name] = threading.get_native_id()
        go.wait()
        done.wait()

    before = [threading.Thread(target=waiter, args=("normal",)),
              threading.Thread(target=waiter, args=("loop", 50))]
    for t in before:
        t.start()
    while len([k for k in ids if not k.endswith("_allowed")]) < 2:
        pass
    moved = raise_process_priority(10, "child", log)
    after = threading.Thread(target=waiter, args=("later",))
    after.start()
    while "later" not in ids:
        pass
    def policy(tid):
        return [os.sched_getscheduler(tid) == os.SCHED_FIFO, os.sched_getparam(tid).sched_priority]
    out = {name: policy(ids[name]) for name in ("normal", "loop", "later")}
    out["main"] = policy(0)
    out["moved"] = moved
    out["loop_allowed"] = ids["loop_allowed"]
    go.set(); done.set()
    print(json.dumps(out))
    """
)


def _child() -> dict:
    proc = subprocess.run(
        [sys.executable, "-c", CHILD], capture_output=True, text=True, timeout=60,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)},
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_every_normal_thread_moves_the_real_time_ones_stay_and_later_ones_inherit() -> None:
    out = _child()
    if not out["loop_allowed"]:  # no rtprio allowance here: nothing may have moved
        assert out["moved"] == 0
        assert not any(out[n][0] for n in ("normal", "loop", "later", "main"))
        pytest.skip("this system refuses SCHED_FIFO (no rtprio limit)")
    assert out["normal"] == [True, 10] and out["main"] == [True, 10]
    assert out["loop"] == [True, 50]  # already real-time: not lowered
    assert out["later"] == [True, 10]  # made afterwards: inherited
    assert out["moved"] >= 2  # at least the main thread and the normal one


def test_zero_moves_nothing(monkeypatch) -> None:
    def never(*args):
        raise AssertionError("priority 0 must not touch the scheduler")

    monkeypatch.setattr(os, "sched_setscheduler", never)
    assert realtime.raise_process_priority(0, "test", LOG) == 0


def test_a_refused_process_priority_is_warned_once_and_moves_nothing(monkeypatch, caplog):
    def refuse(*args):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_getscheduler", lambda tid: os.SCHED_OTHER)
    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    with caplog.at_level(logging.WARNING):
        assert realtime.raise_process_priority(10, "tension_controller", LOG) == 0
    warned = [r.getMessage() for r in caplog.records if "refused" in r.getMessage()]
    assert len(warned) == 1
    assert "real-time priority 10 refused" in warned[0] and "process_priority" in warned[0]


@pytest.mark.parametrize("bad", [-1, 100, 2.5, True])
def test_a_process_priority_outside_0_to_99_is_refused(bad) -> None:
    with pytest.raises(ValueError, match=r"0\.\.99"):
        realtime.raise_process_priority(bad, "test", LOG)
