"""The (episode, step) gate and the latest-input slot (plain logic)."""

from deder_ros_common.slots import LatestSlot, StepGate


def test_step_gate_classifies_stale_and_out_of_order() -> None:
    gate = StepGate()
    assert gate.check(0, 0) is None
    assert gate.check(0, 1) is None
    assert gate.check(0, 1) == "out_of_order"  # duplicate
    assert gate.check(0, 0) == "out_of_order"  # late
    assert gate.check(1, 0) is None  # a new episode restarts the steps
    assert gate.check(0, 5) == "stale"


def test_latest_slot_supersedes_unserved_input() -> None:
    slot = LatestSlot()
    assert slot.offer(0, 0, "a") is None
    assert slot.offer(0, 1, "b") == "stale"  # "a" was never taken
    assert slot.take() == "b"
    assert slot.take() is None
    assert slot.offer(0, 1, "again") == "out_of_order"
    assert slot.offer(0, 2, "c") is None
    assert slot.take() == "c"
