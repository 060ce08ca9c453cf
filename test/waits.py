"""The one way tests wait: on a condition, with a deadline checked even when nothing
happens, never on a fixed sleep alone."""

from __future__ import annotations

import time
from collections.abc import Callable


def wait_for(predicate: Callable[[], object], timeout_s: float, poll_s: float = 0.02) -> bool:
    """Poll ``predicate`` every ``poll_s`` until it is true or ``timeout_s`` has passed;
    returns its last value as a bool (so a caller asserts on it)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll_s)
    return bool(predicate())


def require(
    predicate: Callable[[], object], what: str, timeout_s: float = 20.0, poll_s: float = 0.02
) -> None:
    """:func:`wait_for`, failing the test with ``what`` when the time runs out."""
    assert wait_for(predicate, timeout_s, poll_s), (
        f"timed out after {timeout_s} s waiting for {what}"
    )
