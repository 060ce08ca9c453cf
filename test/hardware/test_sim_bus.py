"""The simulated rig's CAN bus: python-can's virtual bus with a cheap frame copy and queue."""

import can
import pytest

from tendon_grasp_ros.hardware.sim.bus import SimBus


def test_sim_bus_talks_to_the_virtual_bus_and_hands_out_copies():
    with (
        SimBus(channel="lockstep_bus_test") as a,
        can.Bus(interface="virtual", channel="lockstep_bus_test") as b,
    ):
        frame = can.Message(arbitration_id=0x123, data=[1, 2, 3], is_extended_id=False)
        assert not a.pending()
        a.send(frame)
        frame.data[0] = 99  # the receiver owns its copy
        got = b.recv(1.0)
        assert got.arbitration_id == 0x123 and bytes(got.data) == b"\x01\x02\x03"
        assert got.is_rx and not got.is_extended_id and got.channel == "lockstep_bus_test"
        b.send(can.Message(arbitration_id=0x7, data=[4]))
        assert a.pending()
        assert bytes(a.recv(0.0).data) == b"\x04"
        assert a.recv(0.0) is None and not a.pending()


def test_frame_queue_blocks_only_while_empty():
    import queue
    import threading

    from tendon_grasp_ros.hardware.sim.bus import FrameQueue

    q = FrameQueue()
    with pytest.raises(queue.Empty):
        q.get(timeout=0.02)
    with pytest.raises(queue.Empty):
        q.get_nowait()
    got = []
    reader = threading.Thread(target=lambda: got.append(q.get(timeout=5.0)))
    reader.start()
    q.put("frame")  # wakes the waiting reader
    reader.join(5.0)
    assert got == ["frame"] and q.empty()
    for k in range(3):
        q.put(k)
    assert q.qsize() == 3 and [q.get(), q.get(), q.get()] == [0, 1, 2]
