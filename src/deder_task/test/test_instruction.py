"""What an instruction's words say about its goal: state, target receptacle, slice, two (plain logic)."""

import json
from pathlib import Path

import pytest
from deder_task.instruction import (
    destinations,
    said_state,
    said_target,
    says_one,
    says_slice,
    says_two,
    station_state,
)

ALFRED_VALID_SEEN = Path(__file__).resolve().parents[3].parent / "shared/data/alfred/json_2.1.0/valid_seen"
STATE_OF_TASK_TYPE = {"pick_heat_then_place_in_recep": "hot", "pick_cool_then_place_in_recep": "cool",
                      "pick_clean_then_place_in_recep": "clean"}


@pytest.mark.parametrize(("task", "state"), [
    ("Put a heated apple on the table.", "hot"),
    ("Place a chilled head of lettuce on a counter.", "cool"),
    ("Put a cold egg in the microwave.", "cool"),  # the microwave is where, not what
    ("Place a rinsed knife inside a drawer.", "clean"),
    ("Heat and chill a potato.", None),  # two states named: no answer
    ("Fill a mug with water and put it in the coffee machine.", "clean"),
    ("Put the sponge on top of the toilet's water tank.", None),  # water names the tank, not a state
    ("Put two water bottles on the toilet tank.", None),
    ("Move a bowl from a dining table to a coffee table.", None),
])
def test_the_state_is_read_only_when_one_is_named(task: str, state: str | None) -> None:
    assert said_state(task) == state


@pytest.mark.parametrize(("task", "target"), [
    ("Move a tomato from the table to the fridge", ("Fridge",)),
    ("Take the blue cell phone from the dresser, put it on the bed", ("Bed",)),
    ("Move two CDs to the bottom drawer of the desk.", ("Drawer",)),  # "of the desk" says where the drawer is
    ("Put the plate in the cabinet under the sink.", ("Cabinet",)),
    ("Put an apple on the plate", ("Plate",)),  # a carried receptacle may be the target
    ("Put a spatula on the table.", ("DiningTable", "SideTable", "CoffeeTable", "Desk")),  # ambiguous: all
    ("Pick up the watch", None),
])
def test_the_target_is_the_last_receptacle_the_object_is_put_to(task: str, target: tuple | None) -> None:
    assert said_target(task) == target


def test_the_state_station_and_the_carried_type_are_passed_over() -> None:
    task = "Heat the mug in the microwave, then put it in the cabinet by the fridge"
    assert said_target(task, "hot") == ("Cabinet",)
    assert said_target("Warm a mug in the microwave", "hot", "mug") == ("Microwave",)  # the only one: kept
    assert destinations("Put the mug with a pen in it on the desk", "mug") == [("Desk",)]
    assert destinations("Put the mug with a pen in it on the desk") == [("Mug",), ("Desk",)]
    assert destinations("Move a towel into the sink counter cabinet") == [("Cabinet",)]  # a compound: its last word
    assert destinations("Move a towel from the sink counter to the toilet") == [("Toilet",)]
    assert said_target("Grab a pen off of the dresser and place it on the bedside table", None, "pen") == ("SideTable",)
    assert said_target("Rinse a lettuce and throw it away", "clean", "lettuce") == ("GarbageCan",)
    assert said_target("Throw the apple into the fridge", None, "apple") == ("Fridge",)  # a named place wins
    assert said_target("Wash a fork and place it in front of the sink", "clean", "fork") == ("CounterTop",)
    assert said_target("Store two soap dispensers under the sink", None, "soapbottle") == ("Cabinet",)
    assert said_target("Put the soap in the sink", None, "soapbar") == ("SinkBasin", "Sink")
    assert said_target("place a heated mug in the cabinet in between the microwave and sink", "hot", "mug") == (
        "Cabinet",)


def test_slices_and_counts() -> None:
    assert says_slice("Put a slice of apple in the fridge") and says_slice("cut the bread, chill a piece")
    assert not says_slice("Put an apple in the fridge")
    assert says_two("Put two pens on the desk") and says_two("Place both knives in a drawer")
    assert not says_two("Put the pens on the desk")  # no object to count: a count word only
    assert says_two("Put the pens on the desk", "Pen") and says_two("move remote's to the chair", "remotecontrol")
    assert not says_two("Put the pens on the desk", "Desk")  # the plural names another type
    assert not says_two("Heat one of the apples, put it on the table", "Apple")
    assert not says_two("Put the keys on the couch", "KeyChain")  # a word that names one thing
    assert not says_two("Put a glass in the sink", "Cup")
    assert says_one("Put an alarm clock on the large desk", "AlarmClock") and says_one("move the book", "Book")
    assert not says_one("Put two books on the desk", "Book") and not says_one("Put the keys on the desk", "KeyChain")
    assert not says_one("Put an alarm clock on the desk", "Book")  # the object is not named


def test_a_station_on_the_way_implies_its_state() -> None:
    assert station_state("Put the plate inside the refrigerator, then store it in the cabinet", "plate") == "cool"
    assert station_state("Microwave the mug: put it in the microwave, then on the coffee maker", "mug") == "hot"
    assert station_state("Put a tomato in the microwave", "tomato") is None  # the only place: a plain put
    assert station_state("Move a vase from the fridge to the cupboard", "vase") is None  # a source


@pytest.mark.skipif(not ALFRED_VALID_SEEN.is_dir(), reason="needs ../shared/data (ALFRED valid_seen)")
def test_over_alfred_valid_seen_the_readers_are_right_when_they_speak() -> None:
    """Over ALFRED's valid_seen human annotations (the goal from each trial's task_type and pddl_params):
    the state is read for most state goals and is rarely wrong; hardly any other goal gets one; the target
    is mostly the goal's receptacle; a slice and a count of two are rarely read where there is none, and two is read for most two-object goals."""
    n = {"state": 0, "state_right": 0, "state_wrong": 0, "other": 0, "other_state": 0, "target": 0,
         "target_right": 0, "plain": 0, "false_slice": 0, "false_two": 0, "two": 0, "two_right": 0,
         "plain_one": 0, "two_one": 0}
    for path in sorted(ALFRED_VALID_SEEN.glob("*/*/traj_data.json")):
        trial = json.loads(path.read_text())
        params, state = trial["pddl_params"], STATE_OF_TASK_TYPE.get(trial["task_type"])
        for ann in trial["turk_annotations"]["anns"]:
            text = ann["task_desc"]
            read = said_state(text)
            if state:
                n["state"] += 1
                n["state_right"] += read == state
                n["state_wrong"] += read not in (None, state)
            else:
                n["other"] += 1
                n["other_state"] += read is not None
            if params.get("parent_target"):
                found = said_target(text, read, params["object_target"])
                n["target"] += 1
                n["target_right"] += found is not None and params["parent_target"] in found
            if not params.get("object_sliced") and trial["task_type"] != "pick_two_obj_and_place":
                n["plain"] += 1
                n["false_slice"] += says_slice(text)
                n["false_two"] += says_two(text, params["object_target"])
                n["plain_one"] += says_one(text, params["object_target"])
            elif trial["task_type"] == "pick_two_obj_and_place":
                n["two"] += 1
                n["two_right"] += says_two(text, params["object_target"])
                n["two_one"] += says_one(text, params["object_target"])
    assert n["state"] > 200 and n["target"] > 500
    assert n["state_right"] / n["state"] >= 0.75 and n["state_wrong"] / n["state"] <= 0.05
    assert n["other_state"] / n["other"] <= 0.06
    assert n["target_right"] / n["target"] >= 0.7
    assert n["false_slice"] / n["plain"] <= 0.02 and n["false_two"] / n["plain"] <= 0.02
    assert n["two"] > 50 and n["two_right"] / n["two"] >= 0.85
    assert n["two_one"] / n["two"] <= 0.03 and n["plain_one"] / n["plain"] >= 0.6
