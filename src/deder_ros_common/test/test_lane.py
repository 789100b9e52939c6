"""InferenceLane: inline when idle, left to the executor when busy, never two inferences at once."""

import threading

from deder_ros_common.lane import InferenceLane
from deder_ros_common.slots import LatestSlot


class Recorder:
    """An inference callback that takes the slot's item, records what it served on which thread, holds on a
    ``slow`` item until released, and fails if two inferences ever overlap."""

    def __init__(self) -> None:
        self.slot, self.served, self.threads = LatestSlot(), [], []
        self.busy, self.release, self._running = threading.Event(), threading.Event(), threading.Lock()

    def __call__(self) -> None:
        assert self._running.acquire(blocking=False), "two inferences at once"
        try:
            item = self.slot.take()
            if item is None:
                return
            self.threads.append(threading.current_thread().name)
            if item == "slow":
                self.busy.set()
                assert self.release.wait(5.0)
            self.served.append(item)
        finally:
            self._running.release()


def test_inference_lane_runs_inline_when_idle_and_defers_when_busy(node_and_executor, spin_until) -> None:
    """kick() runs the inference on the calling thread when the lane's group is free; a kick while it
    runs leaves the newest input to the executor, which serves it once the group frees; never two at once."""
    node, executor = node_and_executor
    infer = Recorder()
    slot, served, threads, busy, release = infer.slot, infer.served, infer.threads, infer.busy, infer.release

    lane = InferenceLane(node, infer, slot.pending)
    slot.offer(0, 0, "first")
    lane.kick()  # idle: served before kick() returns, on this thread
    assert served == ["first"] and threads == [threading.current_thread().name] and lane.inline == 1

    slot.offer(0, 1, "slow")
    worker = threading.Thread(target=lane.kick, name="receipt")
    worker.start()
    assert busy.wait(5.0)
    slot.offer(0, 2, "newer")
    lane.kick()  # busy: handed to the executor
    assert lane.dispatched == 1 and served == ["first"]
    release.set()
    worker.join(5.0)
    spin_until(executor, lambda: served == ["first", "slow", "newer"])
    assert threads[-1] != threading.current_thread().name and threads[-1] != "receipt"  # an executor worker
    assert dict(lane.counts()) == {"lane_inline": "2", "lane_dispatched": "1", "lane_handed": "0"}


def test_a_handed_over_input_runs_on_the_lanes_own_thread(node_and_executor, spin_until) -> None:
    """kick(handed=True) (an input another node's callback gave this node in one process) returns at once
    and the lane's thread serves it; while that inference runs, a second handed input waits its turn and
    is served after, never two at once."""
    node, executor = node_and_executor
    infer = Recorder()
    slot, served, threads, busy, release = infer.slot, infer.served, infer.threads, infer.busy, infer.release

    lane = InferenceLane(node, infer, slot.pending)
    slot.offer(0, 0, "slow")
    lane.kick(handed=True)
    assert busy.wait(5.0) and served == []  # kick returned while the lane's thread runs it
    slot.offer(0, 1, "newer")
    lane.kick(handed=True)
    release.set()
    spin_until(executor, lambda: served == ["slow", "newer"])
    assert threads[0] == "deder-lane" and threading.current_thread().name not in threads
    assert int(dict(lane.counts())["lane_handed"]) >= 1 and lane.inline == 0
