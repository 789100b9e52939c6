"""Parsing of every observation form, contradiction handling and the size cap of the embodied KG."""

from __future__ import annotations

import pytest
from deder_kg_node.actions import command_to_plan
from deder_kg_node.graph import AGENT, ROOM, EmbodiedKG, KGConfig
from deder_kg_node.names import camel_type, node_name
from deder_kg_node.parsing import Event, parse_observation
from deder_kg_node.update import set_task, update_graph
from hypothesis import given, settings
from hypothesis import strategies as st

INITIAL = (
    "-= Welcome to TextWorld, ALFRED! =-\n\nYou are in the middle of a room. Looking quickly around you, you see "
    "a countertop 1, a drawer 2, a drawer 1, a fridge 1, and a sinkbasin 1.\n\nYour task is to: put a clean apple in fridge."
)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("You arrive at loc 4. On the countertop 1, you see a apple 1, and a knife 2.",
         [Event("arrive"), Event("contents", subject="CounterTop 1", items=("Apple 1", "Knife 2"))]),
        ("You arrive at drawer 1. The drawer 1 is closed.", [Event("arrive", obj="Drawer 1"), Event("state", subject="Drawer 1", value="Closed")]),
        ("You open the fridge 1. The fridge 1 is open. In it, you see nothing.",
         [Event("state", subject="Fridge 1", value="Open")] * 2 + [Event("contents", subject="Fridge 1")]),
        ("You close the fridge 1.", [Event("state", subject="Fridge 1", value="Closed")]),
        ("You pick up the apple 1 from the countertop 1.", [Event("pickup", subject="Apple 1", obj="CounterTop 1")]),
        ("PickupObjectFromReceptacleObject: You pick up the cd 1.", [Event("pickup", subject="CD 1")]),
        ("You put the apple 1 in/on the fridge 1.", [Event("put", subject="Apple 1", obj="Fridge 1")]),
        ("You move the apple 1 to the fridge 1.", [Event("put", subject="Apple 1", obj="Fridge 1")]),
        ("You heat the egg 1 using the microwave 1.", [Event("transform", subject="Egg 1", obj="Microwave 1", value="Hot")]),
        ("You cool the egg 1 using the fridge 1.", [Event("transform", subject="Egg 1", obj="Fridge 1", value="Cool")]),
        ("You clean the ladle 1 using the sinkbasin 1.", [Event("transform", subject="Ladle 1", obj="SinkBasin 1", value="Clean")]),
        ("You sliced the apple 1 with the knife 1.", [Event("transform", subject="Apple 1", obj="Knife 1", value="Sliced")]),
        ("You slice apple 1 with the knife 1", [Event("transform", subject="Apple 1", obj="Knife 1", value="Sliced")]),
        ("You turn on the desklamp 1.", [Event("state", subject="DeskLamp 1", value="On")]),
        ("You turn off the desklamp 1.", [Event("state", subject="DeskLamp 1", value="Off")]),
        ("You are carrying: a mug 1.", [Event("carrying", items=("Mug 1",))]),
        ("You are not carrying anything.", [Event("carrying")]),
        ("You are facing the desk 1. Next to it, you see nothing.", [Event("arrive", obj="Desk 1")]),
        ("This is a hot and clean sliced apple 1.", [Event("state", subject="Apple 1", value=v) for v in ("Hot", "Clean", "Sliced")]),
        ("This is a cold egg 1.", [Event("state", subject="Egg 1", value="Cool")]),
        ("This is a normal box 1. In it, you see a cd 1.", [Event("contents", subject="Box 1", items=("CD 1",))]),
        ("This desklamp 1 is on.", [Event("state", subject="DeskLamp 1", value="On")]),
        ("There's nothing special about pen 1.", []),
        ("You don't see any switch on the pen 1.", [Event("failed")]),
        ("Nothing happens.", [Event("failed")]),
        ("You are in the middle of a room.", [Event("room")]),
    ],
)
def test_parses_every_engine_form(text: str, expected: list[Event]) -> None:
    assert parse_observation(text) == expected


def test_room_overview_task_and_open_marks() -> None:
    events = parse_observation(
        "You are in the middle of a room. Looking quickly around you, you see a cabinet 2 (it is open), and a bed 1.\n\n"
        "Your task is to: look at book under the desklamp."
    )
    assert events == [
        Event("room", items=("Cabinet 2", "Bed 1")),
        Event("state", subject="Cabinet 2", value="Open"),
        Event("task", value="look at book under the desklamp"),
    ]


@pytest.mark.parametrize("junk", ["", "   ", "Hello there. You dance.", "On the , you see", "\x00\uffff" * 20, 42, None])
def test_junk_is_counted_never_raised(junk) -> None:
    kg = EmbodiedKG()
    update_graph(kg, "dance wildly", junk)  # type: ignore[arg-type]
    assert len(kg) == 0  # nothing recognisable: no facts, and an unknown command is no experience
    if isinstance(junk, str) and junk.strip():
        assert kg.stats["unparsed"] >= 1


def test_names_and_plans() -> None:
    assert node_name("alarmclock 2") == "AlarmClock 2" and node_name("sinkbasin 1") == "SinkBasin 1"
    assert camel_type("tvstand") == "TVStand" and camel_type("floppydisk") == "Floppydisk"
    assert command_to_plan("take alarmclock 2 from desk 1") == "PickupObject AlarmClock Desk"
    assert command_to_plan("put book 2 in/on sidetable 1") == "PutObject Book SideTable"
    assert command_to_plan("use desklamp 1") == "ToggleObject DeskLamp"
    assert command_to_plan("slice apple 1 with knife 1") == "SliceObject Apple"
    assert command_to_plan("heatobject egg 1 microwave 1") == "HeatObject Egg Microwave"
    assert command_to_plan("PutObject Apple Fridge") == "PutObject Apple Fridge"
    assert command_to_plan("look") is None and command_to_plan("inventory") is None and command_to_plan(None) is None


def _episode() -> EmbodiedKG:
    kg = EmbodiedKG()
    update_graph(kg, None, INITIAL)
    update_graph(kg, "go to countertop 1", "You arrive at loc 4. On the countertop 1, you see a apple 1, and a knife 2.")
    return kg


def test_initial_observation_builds_room_and_task() -> None:
    kg = _episode()
    assert (AGENT, "Task", "put a clean apple in fridge") in kg
    assert (ROOM, "Has", "Drawer 2") in kg and (ROOM, "Has", "SinkBasin 1") in kg
    assert kg.objects(AGENT, "At") == ["CounterTop 1"] and ("Apple 1", "On", "CounterTop 1") in kg
    assert (AGENT, "Did", "GotoLocation CounterTop") in kg
    # A new initial observation is a new episode: nothing of the old one survives.
    update_graph(kg, "go to fridge 1", INITIAL.replace("apple", "egg"))
    assert ("Apple 1", "On", "CounterTop 1") not in kg and kg.objects(AGENT, "Task") == ["put a clean egg in fridge"]
    assert not kg.objects(AGENT, "Did") and kg.step == 0


def test_moved_object_is_removed_from_old_place() -> None:
    kg = _episode()
    update_graph(kg, "go to fridge 1", "You arrive at loc 1. The fridge 1 is closed.")
    update_graph(kg, "open fridge 1", "You open the fridge 1. The fridge 1 is open. In it, you see a apple 1.")
    assert kg.objects("Apple 1", "In") == ["Fridge 1"] and not kg.objects("Apple 1", "On")
    update_graph(kg, "go to countertop 1", "You arrive at loc 4. On the countertop 1, you see a knife 2.")
    assert kg.subjects("On", "CounterTop 1") == ["Knife 2"]
    update_graph(kg, "go to countertop 1", "You arrive at loc 4. On the countertop 1, you see nothing.")
    assert not kg.subjects("On", "CounterTop 1") and ("CounterTop 1", "Is", "Empty") in kg
    assert kg.stats["contradicted"] >= 2


def test_hand_open_close_and_exclusive_states() -> None:
    kg = _episode()
    update_graph(kg, "take apple 1 from countertop 1", "You pick up the apple 1 from the countertop 1.")
    assert kg.objects(AGENT, "Holding") == ["Apple 1"] and not kg.objects("Apple 1", "On")
    update_graph(kg, "heat apple 1 with microwave 1", "You heat the apple 1 using the microwave 1.")
    update_graph(kg, "cool apple 1 with fridge 1", "You cool the apple 1 using the fridge 1.")
    assert ("Apple 1", "Is", "Cool") in kg and ("Apple 1", "Is", "Hot") not in kg
    update_graph(kg, "go to fridge 1", "You arrive at loc 1. The fridge 1 is closed.")
    update_graph(kg, "open fridge 1", "You open the fridge 1. The fridge 1 is open. In it, you see nothing.")
    update_graph(kg, "put apple 1 in/on fridge 1", "You put the apple 1 in/on the fridge 1.")
    assert ("Apple 1", "In", "Fridge 1") in kg and not kg.objects(AGENT, "Holding")
    assert ("Fridge 1", "Is", "Empty") not in kg
    update_graph(kg, "close fridge 1", "You close the fridge 1.")
    # Closing hides the contents; it does not move them.
    assert ("Fridge 1", "Is", "Closed") in kg and ("Fridge 1", "Is", "Open") not in kg
    assert ("Apple 1", "In", "Fridge 1") in kg
    update_graph(kg, "inventory", "You are carrying: a knife 2.")
    assert kg.objects(AGENT, "Holding") == ["Knife 2"]
    update_graph(kg, "inventory", "You are not carrying anything.")
    assert not kg.objects(AGENT, "Holding")


def test_failed_actions_are_experience_and_repeats_count() -> None:
    kg = _episode()
    update_graph(kg, "open countertop 1", "Nothing happens.")
    update_graph(kg, "open countertop 1", "Nothing happens.")
    assert (AGENT, "Failed", "OpenObject CounterTop") in kg
    assert kg.graph.edges[AGENT, "OpenObject CounterTop", "Failed"]["count"] == 2
    update_graph(kg, "PickupObject Apple CounterTop", "You pick up the apple 1 from the countertop 1.")
    assert (AGENT, "Did", "PickupObject Apple CounterTop") in kg


def test_size_cap_evicts_oldest_confirmed_and_keeps_agent_state() -> None:
    kg = EmbodiedKG(max_triples=10)
    set_task(kg, "put a mug in the cabinet")
    update_graph(kg, "go to shelf 1", "You arrive at loc 2. On the shelf 1, you see a mug 1.")
    update_graph(kg, "take mug 1 from shelf 1", "You pick up the mug 1 from the shelf 1.")
    for i in range(1, 9):
        update_graph(kg, f"go to drawer {i}", f"You arrive at loc {i}. The drawer {i} is closed.")
    assert len(kg) == 10 and kg.stats["evicted"] > 0
    assert (AGENT, "Task", "put a mug in the cabinet") in kg and kg.objects(AGENT, "Holding") == ["Mug 1"]
    assert kg.objects(AGENT, "At") == ["Drawer 8"]
    assert ("Drawer 8", "Is", "Closed") in kg and ("Drawer 1", "Is", "Closed") not in kg  # oldest went first
    # A re-confirmed fact counts as fresh: drawer 8 seen again survives the next wave.
    update_graph(kg, "go to drawer 8", "You arrive at loc 8. The drawer 8 is closed.")
    for i in range(10, 13):
        update_graph(kg, f"go to cabinet {i}", f"You arrive at loc {i}. The cabinet {i} is closed.")
    assert ("Drawer 8", "Is", "Closed") in kg


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="max_triples"):
        KGConfig(max_triples=2)
    with pytest.raises(ValueError, match="delta"):
        KGConfig(delta=2.0)
    with pytest.raises(ValueError, match="encoder"):
        KGConfig(encoder="bm25")


SENTENCES = [
    "You arrive at loc 4. On the countertop 1, you see a apple 1, and a knife 2.", "You close the fridge 1.",
    "You pick up the apple 1 from the countertop 1.", "You put the apple 1 in/on the fridge 1.", "Nothing happens.",
    "You open the fridge 1. The fridge 1 is open. In it, you see a egg 1.", "You are carrying: a mug 1.",
]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.one_of(st.sampled_from(SENTENCES), st.text(max_size=60)), max_size=6),
       st.one_of(st.none(), st.text(max_size=30), st.sampled_from(["take apple 1 from countertop 1", "End"])))
def test_arbitrary_text_never_raises_and_invariants_hold(parts: list[str], action: str | None) -> None:
    kg = EmbodiedKG(max_triples=16)
    for _ in range(2):
        update_graph(kg, action, " ".join(parts))
    assert len(kg) <= 16 and len(kg.objects(AGENT, "Holding")) <= 1 and len(kg.objects(AGENT, "At")) <= 1
    for node in list(kg.graph.nodes):
        assert len(kg.objects(node, "In") + kg.objects(node, "On")) <= 1
