"""Typed messages (deder_interfaces) <-> schemas: the same content both ways, through real CDR bytes."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("deder_interfaces", reason="deder_interfaces is built by `make setup`")

from deder_msgs_py.schemas import KnowledgeGraph, PayloadError, Plan, RationaleSet, decode, encode  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from deder_msgs_py import typed  # noqa: E402

text = st.text(st.characters(blacklist_characters="\x00", blacklist_categories=("Cs",)), max_size=40)
count = st.integers(min_value=0, max_value=2**53)
seconds = st.floats(min_value=0, max_value=1e12, allow_nan=False, allow_infinity=False)
# Wall-clock stamps as time.time() gives them (2017..2033) and the 0.0 of "not stamped".
stamps = st.one_of(st.just(0.0), st.floats(min_value=1.5e9, max_value=2.0e9))
latencies = st.dictionaries(st.text(max_size=10).filter(lambda s: "\x00" not in s), seconds, max_size=4)

kgs = st.builds(KnowledgeGraph, episode=count, step=count, triples=st.lists(st.tuples(text, text, text), max_size=12),
                task=text, total_triples=count, stamp=stamps, latency_ms=seconds,
                entities=st.lists(text, max_size=6), avoid=st.lists(text, max_size=2),
                afford=st.lists(text, max_size=3))
rationale_sets = st.builds(RationaleSet, episode=count, step=count, rationales=st.lists(text, max_size=8), task=text,
                           stamp=stamps, latency_ms=seconds, latencies_ms=latencies, queries=st.lists(text, max_size=8))
plans = st.builds(Plan, episode=count, step=count, plan=text, rationales=st.lists(text, max_size=8),
                  stamp=stamps, latencies_ms=latencies)


def through_cdr(msg):
    """What a subscriber in another process receives: the message serialised by its C type support."""
    return deserialize_message(serialize_message(msg), type(msg))


@settings(max_examples=150, deadline=None)
@given(st.one_of(kgs, rationale_sets, plans))
def test_typed_messages_carry_exactly_what_the_json_payloads_carry(obj) -> None:
    msg = through_cdr(typed.to_msg(obj))
    assert typed.MSG_TYPES[obj.KIND].endswith(type(msg).__name__)
    back = typed.from_msg(msg, obj.KIND)
    assert back == obj
    assert back == decode(obj.KIND, encode(obj))  # the typed and the JSON form agree field by field


def test_fields_land_where_ros_tools_read_them() -> None:
    kg = KnowledgeGraph(episode=3, step=4, triples=[("Apple", "On", "CounterTop")], task="put a apple in fridge.",
                        total_triples=9, stamp=1_765_000_000.25, latency_ms=1.5, entities=["Apple"], avoid=["End"])
    msg = typed.to_msg(kg)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_765_000_000, 250_000_000)
    assert (msg.triples[0].subject, msg.triples[0].relation, msg.triples[0].object) == ("Apple", "On", "CounterTop")
    plan = typed.to_msg(Plan(episode=1, step=2, plan="End", latencies_ms={"kg": 1.0, "planner": 2.5}))
    assert [(s.stage, s.ms) for s in plan.latencies] == [("kg", 1.0), ("planner", 2.5)]


def test_what_the_schemas_refuse_the_typed_path_refuses() -> None:
    from deder_interfaces.msg import KnowledgeGraph as KGMsg
    from deder_interfaces.msg import PlanInfo, StageLatency

    bad = [KGMsg(episode=2**60, step=0), KGMsg(task="t" * 5000), KGMsg(latency_ms=math.nan),
           PlanInfo(latencies=[StageLatency(stage="kg", ms=1.0)] * 2), PlanInfo(latencies=[StageLatency(ms=-1.0)])]
    for msg in bad:
        with pytest.raises(PayloadError):
            typed.from_msg(msg)
    with pytest.raises(PayloadError, match="does not match"):
        typed.from_msg(PlanInfo(), "kg")
    with pytest.raises(PayloadError, match="NUL"):
        typed.to_msg(Plan(episode=0, step=0, plan="Go\x00to"))
    with pytest.raises(PayloadError, match="does not fit"):
        typed.to_msg(Plan(episode=0, step=0, plan="End", stamp=1e12))
    with pytest.raises(PayloadError, match="not a DeDer typed message"):
        typed.from_msg(object())
