"""The simulated rig's CAN bus: python-can's virtual bus with a cheap frame copy.

``VirtualBus.send`` hands every receiver a ``copy.deepcopy`` of the frame, which costs more
than encoding it; this bus builds the receiver's frame from the fields instead (data copied,
so the receiver owns it, as on the virtual bus). It shares the virtual bus's channels, so a
plain ``can.Bus(interface="virtual", channel=...)`` on the same channel talks to it.
"""

from __future__ import annotations

import queue
import time

import can
from can.interfaces.virtual import VirtualBus


class SimBus(VirtualBus):
    """A virtual bus on ``channel`` (same arguments as ``VirtualBus``)."""

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._check_if_open()
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        all_sent = True
        for bus_queue in self.channel:
            if bus_queue is self.queue and not self.receive_own_messages:
                continue
            frame = can.Message(
                timestamp=timestamp,
                arbitration_id=msg.arbitration_id,
                is_extended_id=msg.is_extended_id,
                is_remote_frame=msg.is_remote_frame,
                is_error_frame=msg.is_error_frame,
                channel=self.channel_id,
                dlc=msg.dlc,
                data=bytearray(msg.data),  # the receiver owns its copy
                is_fd=msg.is_fd,
                is_rx=bus_queue is not self.queue,
                bitrate_switch=msg.bitrate_switch,
                error_state_indicator=msg.error_state_indicator,
            )
            try:
                bus_queue.put(frame, block=True, timeout=timeout)
            except queue.Full:
                all_sent = False
        if not all_sent:
            raise can.CanOperationError("Could not send message to one or more recipients")

    def pending(self) -> bool:
        """True when a received frame waits (no lock taken; a hint for polling loops)."""
        return bool(self.queue.qsize())
