"""U on every step of the real TextWorld-ALFRED engine transcripts: the graph must agree with the text."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from deder_kg_node.actions import command_to_plan
from deder_kg_node.graph import AGENT, ROOM, EmbodiedKG
from deder_kg_node.names import location_relation, node_name
from deder_kg_node.parsing import Event, parse_observation
from deder_kg_node.update import LOCATION_RELATIONS, update_graph

TRANSCRIPTS = Path(__file__).resolve().parents[3] / ".." / "shared" / "data" / "alfworld" / "transcripts"
RIVALS = {"Open": "Closed", "Closed": "Open", "On": "Off", "Off": "On", "Hot": "Cool", "Cool": "Hot"}


def _games() -> list[dict]:
    files = sorted(TRANSCRIPTS.glob("*.jsonl"))
    if not files:
        pytest.skip(f"no transcripts under {TRANSCRIPTS}")
    return [json.loads(line) for f in files for line in f.read_text().splitlines() if line.strip()]


def _locations(kg: EmbodiedKG, obj: str) -> list[str]:
    return [r for rel in LOCATION_RELATIONS for r in kg.objects(obj, rel)]


def _check_event(kg: EmbodiedKG, e: Event, where: str) -> None:
    """Assert that the KG says what one parsed sentence says."""
    if e.kind == "contents":
        stored = {o for rel in LOCATION_RELATIONS for o in kg.subjects(rel, e.subject)}
        assert stored == set(e.items), where
        assert not set(kg.objects(AGENT, "Holding")) & stored, where
        assert ((e.subject, "Is", "Empty") in kg) == (not e.items), where
    elif e.kind in ("state", "transform"):
        assert (e.subject, "Is", e.value) in kg, where
        assert (e.subject, "Is", RIVALS.get(e.value, "-")) not in kg, where
    elif e.kind == "pickup":
        assert kg.objects(AGENT, "Holding") == [e.subject] and not _locations(kg, e.subject), where
    elif e.kind == "put":
        assert _locations(kg, e.subject) == [e.obj], where
        assert (e.subject, location_relation(e.obj), e.obj) in kg, where
        assert e.subject not in kg.objects(AGENT, "Holding"), where
    elif e.kind == "task":
        assert kg.objects(AGENT, "Task") == [e.value], where
    elif e.kind == "room":
        assert all((ROOM, "Has", r) in kg for r in e.items) and not kg.objects(AGENT, "At"), where


def _check_invariants(kg: EmbodiedKG, where: str) -> None:
    assert len(kg.objects(AGENT, "At")) <= 1 and len(kg.objects(AGENT, "Holding")) <= 1, where
    for node in list(kg.graph.nodes):
        assert len(_locations(kg, node)) <= 1, f"{where}: {node} in two places"


def test_every_transcript_step_agrees_with_the_graph() -> None:
    games = _games()
    steps = 0
    kg = EmbodiedKG(max_triples=1024)
    for game in games:
        update_graph(kg, None, game["initial_observation"])
        assert kg.step == 0 and kg.objects(AGENT, "Task"), game["game"]
        for i, step in enumerate(game["steps"]):
            where = f"{game['game']} step {i}: {step['command']!r} -> {step['observation']!r}"
            update_graph(kg, step["command"], step["observation"])
            events = parse_observation(step["observation"])
            for event in events:
                _check_event(kg, event, where)
            _check_invariants(kg, where)
            failed = any(e.kind == "failed" for e in events)
            assert (AGENT, "Failed" if failed else "Did", command_to_plan(step["command"])) in kg, where
            if step["command"].startswith("go to "):
                assert kg.objects(AGENT, "At") == [node_name(step["command"][6:])], where
            steps += 1
    assert kg.stats["unparsed"] == 0
    assert steps == 2006 and len(games) == 340


def test_arrival_names_the_receptacle_in_the_text() -> None:
    kg = EmbodiedKG()
    update_graph(kg, "go to fridge 1", "You arrive at loc 3. The fridge 1 is closed.")
    assert kg.objects(AGENT, "At") == ["Fridge 1"] and ("Fridge 1", "Is", "Closed") in kg
    update_graph(kg, "go to sinkbasin 1", "You arrive at loc 9. On the sinkbasin 1, you see nothing.")
    assert kg.objects(AGENT, "At") == ["SinkBasin 1"] and ("SinkBasin 1", "Is", "Empty") in kg
