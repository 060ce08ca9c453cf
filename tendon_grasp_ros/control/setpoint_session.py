"""Set-point sessions: which sender the tension controller follows (no ROS here).

The controller's ``~/enable`` opens a session and answers with its token; every set-point
of the sender carries the token as its ``header.frame_id``. A set-point without it (a
replayed bag, a tool, a second experiment on the graph) is refused. The experiment
sequencer reads the token from the enable answer with :func:`session_of`. A set-point
refused is a :class:`~tendon_grasp_ros.common.errors.SetpointRefused`.
"""

from __future__ import annotations

import re
import secrets

from tendon_grasp_ros.common.errors import SetpointRefused

__all__ = [
    "SESSION_PREFIX",
    "SESSION_START_GRACE_S",
    "SESSION_TIMEOUT_S",
    "SetpointRefused",
    "new_session_token",
    "session_of",
]

#: What a session token looks like: the enable answer carries it, set-points carry it as
#: their ``header.frame_id``.
SESSION_PREFIX = "session-"
_SESSION_RE = re.compile(rf"\b{SESSION_PREFIX}[0-9a-f]{{16}}\b")
#: Default of ``session_timeout_s``: a session with no set-point for this long (s) ends.
SESSION_TIMEOUT_S = 1.0
#: How long (s) a new session waits for its first set-point before it ends: its sender
#: may be a person starting ``ros2 topic pub`` with the token (no one else has it).
SESSION_START_GRACE_S = 30.0


def new_session_token() -> str:
    """A fresh, unguessable session token (``session-`` and 16 hex digits)."""
    return SESSION_PREFIX + secrets.token_hex(8)


def session_of(message: str) -> str | None:
    """The session token an enable answer carries, or None."""
    m = _SESSION_RE.search(message or "")
    return m.group(0) if m else None
