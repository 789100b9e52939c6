"""Codecs: round trips for arbitrary valid payloads, and a precise PayloadError for any bad input."""

from __future__ import annotations

import json

import pytest
from deder_msgs_py.schemas import (
    MAX_PAYLOAD_BYTES,
    SCHEMA_VERSION,
    KnowledgeGraph,
    NodeStatus,
    PayloadError,
    Plan,
    RationaleSet,
    decode,
    encode,
    text_problem,
)
from hypothesis import given, settings
from hypothesis import strategies as st

text = st.text(max_size=40)
count = st.integers(min_value=0, max_value=2**53)
seconds = st.floats(min_value=0, max_value=1e12, allow_nan=False, allow_infinity=False)
latencies = st.dictionaries(st.text(max_size=10), seconds, max_size=4)
triples = st.lists(st.tuples(text, text, text), max_size=12)

kgs = st.builds(KnowledgeGraph, episode=count, step=count, triples=triples, task=text,
                total_triples=count, stamp=seconds, latency_ms=seconds, entities=st.lists(text, max_size=6),
                avoid=st.lists(text, max_size=2), afford=st.lists(text, max_size=3))
rationale_sets = st.builds(RationaleSet, episode=count, step=count, rationales=st.lists(text, max_size=8),
                           task=text, stamp=seconds, latency_ms=seconds, latencies_ms=latencies)
plans = st.builds(Plan, episode=count, step=count, plan=text, rationales=st.lists(text, max_size=8),
                  stamp=seconds, latencies_ms=latencies)
statuses = st.builds(NodeStatus, node=text, served=count, rejected=count, dropped=count,
                     last_latency_ms=seconds, checkpoint=text, values=st.lists(st.tuples(text, text), max_size=5))
payloads = st.one_of(kgs, rationale_sets, plans, statuses)

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=10),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=20,
)


@settings(max_examples=150, deadline=None)
@given(payloads)
def test_round_trip(obj) -> None:
    text_ = encode(obj)
    assert decode(obj.KIND, text_) == obj
    assert decode(type(obj), text_.encode("utf-8")) == obj


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(["kg", "rationales", "plan", "diagnostics"]), st.one_of(st.text(max_size=200), st.binary(max_size=100)))
def test_arbitrary_text_never_escapes_payload_error(kind: str, raw) -> None:
    try:
        decode(kind, raw)
    except PayloadError as err:
        assert err.reason
    # Anything that decodes must be a valid schema object.


@settings(max_examples=300, deadline=None)
@given(payloads, st.text(min_size=1, max_size=12), json_values)
def test_mutated_fields_are_rejected_or_valid(obj, key: str, value) -> None:
    data = json.loads(encode(obj))
    data[key] = value
    try:
        out = decode(obj.KIND, json.dumps(data))
    except PayloadError as err:
        assert err.reason
    else:
        assert encode(out)  # whatever was accepted re-encodes cleanly


def _kg_json(**overrides) -> str:
    data = json.loads(encode(KnowledgeGraph(episode=1, step=3, triples=[("Apple", "On", "CounterTop")])))
    data.update(overrides)
    return json.dumps(data)


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (_kg_json(version=2), "unknown schema version 2"),
        (_kg_json(version="1"), "field 'version': expected an integer"),
        (_kg_json(step="3"), "field 'step': expected an integer, got str"),
        (_kg_json(step=True), "field 'step': expected an integer, got bool"),
        (_kg_json(step=-1), "field 'step': expected 0 <= value"),
        (_kg_json(triples=[["Apple", "On"]]), "field 'triples'[0]: expected [subject, relation, object]"),
        (_kg_json(triples=[["Apple", "On", 3]]), "field 'triples[0][2]': expected a string, got int"),
        (_kg_json(kind="plan"), "does not match expected 'kg'"),
        (_kg_json(extra=1), "unexpected field(s) ['extra']"),
        (_kg_json(latency_ms=-1.0), "expected a finite number >= 0"),
        ('{"kind":"kg","version":1,"step":1}', "missing required field 'episode'"),
        ('{"kind":"kg","version":1,"episode":1,"step":1,"stamp":Infinity}', "non-finite number Infinity"),
        ("[1, 2]", "must be a JSON object, got list"),
        ("{not json", "not valid JSON"),
        ("[" * 50_000, "not valid JSON"),
        ("x" * (MAX_PAYLOAD_BYTES + 1), "oversized"),
        (b"\xff\xfe", "not UTF-8"),
        (None, "must be a JSON string, got NoneType"),
    ],
)
def test_bad_payloads_give_precise_reasons(payload, reason: str) -> None:
    with pytest.raises(PayloadError) as info:
        decode("kg", payload)
    assert reason in info.value.reason


def test_oversized_fields_and_unknown_kind() -> None:
    with pytest.raises(PayloadError, match="exceeds the limit"):
        encode(Plan(episode=0, step=0, plan="x" * 5000))
    with pytest.raises(PayloadError, match="exceeds the limit of 1024"):
        encode(RationaleSet(episode=0, step=0, rationales=["r"] * 1025))
    with pytest.raises(PayloadError, match="unknown payload kind"):
        decode("observation", "{}")
    with pytest.raises(PayloadError, match="field 'step'"):
        encode(Plan(episode=0, step=1.5, plan="End"))  # type: ignore[arg-type]


def test_wire_form_is_compact_and_versioned() -> None:
    wire = encode(Plan(episode=2, step=5, plan="PickupObject Apple CounterTop", latencies_ms={"kg": 1.5}))
    data = json.loads(wire)
    assert data["kind"] == "plan" and data["version"] == SCHEMA_VERSION
    assert ", " not in wire and len(wire) < 200


def test_kg_payload_without_entities_still_decodes() -> None:
    """``entities`` is additive: a publisher that predates it sends none and the field reads as empty."""
    full = KnowledgeGraph(episode=1, step=2, triples=[("Apple", "On", "Desk")], entities=["Apple", "Desk", "Bed"])
    data = json.loads(encode(full))
    assert decode("kg", json.dumps(data)).entities == ["Apple", "Desk", "Bed"]
    del data["entities"]
    assert decode("kg", json.dumps(data)).entities == []
    data["entities"] = ["Apple", 3]
    with pytest.raises(PayloadError, match=r"entities\[1\]"):
        decode("kg", json.dumps(data))


def test_text_problem_reasons() -> None:
    assert text_problem("You arrive at loc 3.", 100) is None
    assert text_problem("   ", 100) == "empty text"
    assert "exceeds" in text_problem("x" * 101, 100)
    assert "NUL" in text_problem("a\x00b", 100)
    assert "expected text" in text_problem(3, 100)
