"""The simulated rig's CAN bus: python-can's virtual bus with a cheap frame copy and queue.

``VirtualBus.send`` hands every receiver a ``copy.deepcopy`` of the frame, which costs more
than encoding it; this bus builds the receiver's frame from the fields instead (data copied,
so the receiver owns it, as on the virtual bus). Its receive queue takes a lock only when a
reader has to wait. It shares the virtual bus's channels, so a plain
``can.Bus(interface="virtual", channel=...)`` on the same channel talks to it.
"""

from __future__ import annotations

import queue
import threading
import time
from collections import deque

import can
from can.interfaces.virtual import VirtualBus, channels_lock


class FrameQueue:
    """Unbounded FIFO with the ``queue.Queue`` calls the virtual bus makes.

    Appending and popping a deque are atomic; the condition is used only while a reader
    waits, so a polling reader and its writers never take a lock.
    """

    def __init__(self) -> None:
        self._items: deque = deque()
        self._ready = threading.Condition(threading.Lock())
        self._waiting = 0

    def put(self, item, block: bool = True, timeout: float | None = None) -> None:
        self._items.append(item)
        if self._waiting:
            with self._ready:
                self._ready.notify()

    def put_nowait(self, item) -> None:
        self.put(item)

    def get(self, block: bool = True, timeout: float | None = None):
        try:
            return self._items.popleft()
        except IndexError:
            if not block or (timeout is not None and timeout <= 0):
                raise queue.Empty from None
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._ready:
            self._waiting += 1
            try:
                while not self._items:
                    remaining = None if deadline is None else deadline - time.monotonic()
                    if remaining is not None and remaining <= 0:
                        raise queue.Empty
                    self._ready.wait(remaining)
                return self._items.popleft()
            finally:
                self._waiting -= 1

    def get_nowait(self):
        return self.get(False)

    def qsize(self) -> int:
        return len(self._items)

    def empty(self) -> bool:
        return not self._items


class SimBus(VirtualBus):
    """A virtual bus on ``channel`` (same arguments as ``VirtualBus``; no queue bound)."""

    def __init__(self, channel=None, **kwargs) -> None:
        super().__init__(channel=channel, **kwargs)
        with channels_lock:
            # swap the receive queue in place, keeping the channel's order of receivers
            index = next(i for i, q in enumerate(self.channel) if q is self.queue)
            self.queue = self.channel[index] = FrameQueue()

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
        return bool(self.queue._items)
