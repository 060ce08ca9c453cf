"""CAN error frames as SocketCAN reports them (``linux/can/error.h``), read for the driver.

The host's CAN controller reports its own trouble as error frames: the error class in the
identifier bits, details in the data bytes. python-can's SocketCAN bus receives them (it
sets ``CAN_RAW_ERR_FILTER`` to every class) with ``is_error_frame`` set. The classes that
mean the drivers cannot be reached or commanded trip the motor array; the others (lost
arbitration, protocol violations, warning levels) are counted and reported.
"""

from __future__ import annotations

from typing import NamedTuple

import can

#: Error classes (identifier bits of an error frame).
TX_TIMEOUT = 0x001
LOST_ARBITRATION = 0x002
CONTROLLER = 0x004
PROTOCOL = 0x008
TRANSCEIVER = 0x010
NO_ACK = 0x020
BUS_OFF = 0x040
BUS_ERROR = 0x080
RESTARTED = 0x100
#: Controller problems (data byte 1 of a ``CONTROLLER`` error frame).
RX_OVERFLOW = 0x01
TX_OVERFLOW = 0x02
RX_WARNING = 0x04
TX_WARNING = 0x08
RX_PASSIVE = 0x10
TX_PASSIVE = 0x20

_CLASSES = (
    (TX_TIMEOUT, "transmit timeout", True),
    (NO_ACK, "no acknowledgement (no driver on the bus heard the host)", True),
    (BUS_OFF, "host controller bus-off", True),
    (TRANSCEIVER, "transceiver fault", True),
    (LOST_ARBITRATION, "lost arbitration", False),
    (PROTOCOL, "protocol violation", False),
    (BUS_ERROR, "bus error", False),
    (RESTARTED, "controller restarted", False),
)
_CONTROLLER = (
    (RX_OVERFLOW, "receive buffer overflow (telemetry lost)", True),
    (TX_OVERFLOW, "transmit buffer overflow", True),
    (RX_PASSIVE, "error-passive (receive)", True),
    (TX_PASSIVE, "error-passive (transmit)", True),
    (RX_WARNING, "error warning (receive)", False),
    (TX_WARNING, "error warning (transmit)", False),
)


class CanErrorReport(NamedTuple):
    """What an error frame says: whether the driver must trip, and in words."""

    fatal: bool
    text: str


def read_error_frame(frame: can.Message) -> CanErrorReport:
    """The report of one error frame (``frame.is_error_frame`` must be set)."""
    cls = frame.arbitration_id
    parts = [(text, fatal) for bit, text, fatal in _CLASSES if cls & bit]
    if cls & CONTROLLER:
        detail = frame.data[1] if len(frame.data) > 1 else 0
        found = [(text, fatal) for bit, text, fatal in _CONTROLLER if detail & bit]
        parts += found or [("controller problem", False)]
    if not parts:
        parts = [(f"error class 0x{cls:x}", False)]
    return CanErrorReport(
        fatal=any(fatal for _, fatal in parts),
        text="CAN error frame: " + ", ".join(text for text, _ in parts),
    )


def error_frame(classes: int, controller: int = 0, timestamp: float = 0.0) -> can.Message:
    """An error frame of ``classes`` (and ``controller`` detail), as SocketCAN delivers it."""
    return can.Message(
        timestamp=timestamp,
        arbitration_id=classes,
        is_extended_id=False,
        is_error_frame=True,
        dlc=8,
        data=bytes([0, controller, 0, 0, 0, 0, 0, 0]),
    )
