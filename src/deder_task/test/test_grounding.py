"""Task grounding: the KG types a task's words name (templated and human phrasings, ambiguity, the prompt)."""

import json
from pathlib import Path

import pytest
from deder_task.grounding import ground_task, grounded_task, iterative_reasoner_input, named_objects, reasoner_input

from deder_msgs_py import prompts

ALFRED_VALID_SEEN = Path(__file__).resolve().parents[3].parent / "shared/data/alfred/json_2.1.0/valid_seen"


@pytest.mark.parametrize(("task", "types"), [
    ("put some alarmclock on desk", ["AlarmClock", "Desk"]),  # ALFWorld's templated goal
    ("Put the keys on the couch.", ["KeyChain", "Sofa"]),  # ALFRED annotators' words
    ("Throw the soap bar in the trash can", ["SoapBar", "GarbageCan"]),
    ("look at the watch under the floor lamp", ["Watch", "FloorLamp"]),  # two words before one
    ("Put two pencils in the drawer", ["Pencil", "Drawer"]),  # plurals
    ("put a clean spoon in the sink", ["Spoon", "SinkBasin", "Sink"]),  # the everyday word's type first
    ("Examine the keys by the table lamp", ["KeyChain", "DeskLamp"]),  # not a table's
    ("walk forward", []),
])
def test_ground_task_names_the_types_a_task_means(task: str, types: list[str]) -> None:
    assert ground_task(task) == types


def test_the_subgraph_resolves_an_ambiguous_word() -> None:
    assert ground_task("Place a chilled apple slice on the table") == [
        "Apple", "DiningTable", "SideTable", "CoffeeTable", "Desk"]
    assert ground_task("Place a chilled apple slice on the table", ["CoffeeTable 1", "Fridge"]) == [
        "Apple", "CoffeeTable"]
    assert ground_task("examine the cd by the lamp", ["FloorLamp"]) == ["CD", "FloorLamp"]


def test_a_type_only_the_subgraph_knows_is_grounded() -> None:
    assert ground_task("put the zorbulator on the shelf") == ["Shelf"]
    assert ground_task("put the zorbulator on the shelf", ["Zorbulator 2"]) == ["Zorbulator", "Shelf"]


def test_reasoner_input_grounds_only_when_asked() -> None:
    g = prompts.format_subgraph([("KeyChain", "On", "Sofa"), ("agent", "At", "Sofa")])
    assert prompts.reasoner_input("put the keys on the couch", g) == f"task: put the keys on the couch graph: {g}"
    assert reasoner_input("put the keys on the couch", g) == prompts.reasoner_input("put the keys on the couch", g)
    assert reasoner_input("put the keys on the couch", g, ground=True) == (
        f"task: put the keys on the couch objects: KeyChain Sofa graph: {g}")
    assert grounded_task("walk forward") == "walk forward objects:"
    it = iterative_reasoner_input("put the keys on the couch", g, prompts.QUERIES[0], [], ground=True)
    assert it.startswith("task: put the keys on the couch objects: KeyChain Sofa graph: ")


@pytest.mark.skipif(not ALFRED_VALID_SEEN.is_dir(), reason="needs ../shared/data (ALFRED valid_seen)")
def test_human_annotations_of_alfred_valid_seen_are_mostly_grounded() -> None:
    """Over ALFRED's valid_seen human task descriptions (the goal's types from each trial's pddl_params),
    without any KG: most goal types are found (measured 0.875; the floor leaves room for a changed alias)."""
    found = wanted = 0
    for path in sorted(ALFRED_VALID_SEEN.glob("*/*/traj_data.json")):
        trial = json.loads(path.read_text())
        params = trial["pddl_params"]
        goal = [params[k].replace("Sliced", "") for k in ("object_target", "parent_target", "toggle_target",
                                                          "mrecep_target") if params.get(k)]
        for ann in trial["turk_annotations"]["anns"]:
            named = ground_task(ann["task_desc"])
            found += sum(t in named for t in goal)
            wanted += len(goal)
    assert wanted > 500
    assert found / wanted >= 0.85


@pytest.mark.parametrize(("task", "objects"), [
    ("Move a tomato from the table to the fridge", ["Tomato"]),
    ("Put a mug with a pen in it on the desk", ["Mug", "Pen"]),  # a movable receptacle is carriable
    ("Turn on the desk lamp while holding a yellow disc", ["CD"]),  # the lamp is not
    ("Open the fridge and close the microwave", []),
])
def test_named_objects_leave_out_static_receptacles_and_lamps(task: str, objects: list[str]) -> None:
    assert named_objects(task) == objects


def test_the_embedded_static_receptacles_are_the_wheels() -> None:
    constants = pytest.importorskip("alfworld.gen.constants")
    from deder_task import grounding

    assert set(grounding._STATIC_RECEPTACLES) == set(constants.STATIC_RECEPTACLES)
    assert grounding.static_receptacles() == frozenset(constants.STATIC_RECEPTACLES)
    assert set(grounding.MOVABLE_RECEPTACLES) == set(constants.MOVABLE_RECEPTACLES)
