"""Running simulated rigs by virtual-bus channel, so the ``sim`` driver factories find them."""

from __future__ import annotations

import threading
from typing import Any

from tendon_grasp_ros.common.errors import DriverError

_rigs: dict[str, Any] = {}
_lock = threading.Lock()


def register_rig(channel: str, rig: Any) -> None:
    """Register ``rig`` as the simulated rig on virtual channel ``channel``."""
    with _lock:
        if channel in _rigs:
            raise DriverError(
                f"a simulated rig already runs on virtual channel '{channel}'; close it or "
                "choose another sim bus channel"
            )
        _rigs[channel] = rig


def unregister_rig(channel: str, rig: Any) -> None:
    """Forget ``rig`` (no-op if another rig holds the channel)."""
    with _lock:
        if _rigs.get(channel) is rig:
            del _rigs[channel]


def running_rig(channel: str) -> Any:
    """The simulated rig on ``channel``; DriverError if none runs in this process."""
    with _lock:
        rig = _rigs.get(channel)
    if rig is None:
        raise DriverError(
            f"no simulated rig on virtual channel '{channel}' in this process; construct a "
            "SimRig (same sim bus channel) before the sim drivers"
        )
    return rig
