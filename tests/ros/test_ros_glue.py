"""The pure parts of the node glue: the (episode, step) gate, the latest-input slot, payload checks."""

from deder_msgs_py.ros_glue import LatestSlot, StepGate, device_name, positive_float, positive_int, text_problem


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


def test_text_problem_reasons() -> None:
    assert text_problem("You arrive at loc 3.", 100) is None
    assert text_problem("   ", 100) == "empty text"
    assert "exceeds" in text_problem("x" * 101, 100)
    assert "NUL" in text_problem("a\x00b", 100)
    assert "expected text" in text_problem(3, 100)


def test_validators() -> None:
    assert positive_int(3) is None and positive_int(0) and positive_int(True) and positive_int(2.0)
    assert positive_float(0.5) is None and positive_float(0) and positive_float("1")
    assert device_name("cpu") is None and device_name("cuda:1") is None and device_name("gpu")
