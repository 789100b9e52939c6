"""The rule-based executor: Table A.6 plans -> instance commands, and bad plans/unknown names."""

from __future__ import annotations

import pytest
from sim_helpers import KITCHEN, O, R, make_task

from deder_training.sim.env import AlfredEnv


def new_env(task_type="pick_and_place_simple", obj="Apple", parent="DiningTable", **kw) -> AlfredEnv:
    env = AlfredEnv(make_task(task_type, obj, parent, **kw), max_steps=60)
    env.reset()
    return env


def name(env, entity_id):
    return env.state.entities[entity_id].name


def test_table_a6_plans_solve_clean_then_place():
    env = new_env("pick_clean_then_place_in_recep", "Apple", "Fridge")
    # countertop 1 (the lowest number) is CounterTop_2; the apple lies on countertop 2, found next.
    plans = ["GotoLocation CounterTop", "GotoLocation CounterTop", "PickupObject Apple CounterTop",
             "GotoLocation SinkBasin", "CleanObject Apple SinkBasin", "GotoLocation Fridge", "OpenObject Fridge",
             "PutObject Apple Fridge"]
    results = [env.step(p) for p in plans]
    assert all(r.accepted for r in results), [r.reason for r in results]
    assert [r.command for r in results[:2]] == ["go to countertop 1", "go to countertop 2"]
    assert name(env, "CounterTop_1") == "countertop 2"  # ascending ids get descending numbers
    assert results[2].command == f"take {name(env, 'Apple_1')} from countertop 2"
    assert results[4].command == f"clean {name(env, 'Apple_1')} with sinkbasin 1"
    assert results[-1].won and results[-1].goal_conditions == (3, 3)


def test_goto_searches_unvisited_instances_then_returns_to_where_the_target_was_seen():
    env = new_env("pick_and_place_simple", "Mug", "CounterTop")
    first = env.step("GotoLocation Cabinet")
    second = env.step("GotoLocation Cabinet")
    assert {first.command, second.command} == {"go to cabinet 1", "go to cabinet 2"}
    assert first.command == "go to cabinet 1"  # lowest number first
    env.step("OpenObject Cabinet")  # cabinet 2 = Cabinet_1 holds an apple, no mug
    env.step("GotoLocation DiningTable")  # a mug is seen here
    again = env.step("GotoLocation Cabinet")
    assert again.command == "go to cabinet 1"  # all visited: the lowest-numbered one not where we stand
    back = env.step("GotoLocation DiningTable")
    assert back.command == "go to diningtable 1"


def test_goto_prefers_receptacle_where_the_target_was_last_seen():
    objects = (R("Shelf_1", "Shelf"), R("Shelf_2", "Shelf"), R("Shelf_3", "Shelf"), R("Bed_1", "Bed"),
               O("Book_1", "Book", "Shelf_1"), O("Pen_1", "Pen", "Shelf_2"))
    env = AlfredEnv(make_task("pick_and_place_simple", "Book", "Bed", objects=objects))
    env.reset()
    seen = [env.step("GotoLocation Shelf").command for _ in range(3)]
    assert seen == ["go to shelf 1", "go to shelf 2", "go to shelf 3"]
    assert env.state.last_seen["Book_1"] == "Shelf_1" and name(env, "Shelf_1") == "shelf 3"
    env.step("GotoLocation Bed")
    assert env.step("GotoLocation Shelf").command == "go to shelf 3"  # where the book was seen


def test_a_state_goals_object_on_its_target_is_still_to_fetch():
    """For ``put a clean butterknife in countertop`` a dirty butter knife on a countertop is not in place:
    GotoLocation goes back to the countertop where one was seen, not to the lowest-numbered one."""
    objects = (R("CounterTop_1", "CounterTop"), R("CounterTop_2", "CounterTop"), R("SinkBasin_1", "SinkBasin"),
               O("ButterKnife_1", "ButterKnife", "CounterTop_1"))
    env = AlfredEnv(make_task("pick_clean_then_place_in_recep", "ButterKnife", "CounterTop", objects=objects))
    env.reset()
    assert name(env, "CounterTop_1") == "countertop 2"
    assert [env.step("GotoLocation CounterTop").command for _ in range(2)] == ["go to countertop 1", "go to countertop 2"]
    env.step("GotoLocation SinkBasin")
    assert env.step("GotoLocation CounterTop").command == "go to countertop 2"  # where the knife lies
    env.step("PickupObject ButterKnife CounterTop")
    env.step("GotoLocation SinkBasin")
    assert env.step("CleanObject ButterKnife SinkBasin").accepted
    assert env.step("GotoLocation CounterTop").accepted and env.step("PutObject ButterKnife CounterTop").won


def test_pick_two_puts_the_second_object_where_the_first_is():
    env = new_env("pick_two_obj_and_place", "Mug", "CounterTop")
    for plan in ("GotoLocation DiningTable", "PickupObject Mug DiningTable", "GotoLocation CounterTop",
                 "PutObject Mug CounterTop", "GotoLocation Cabinet", "OpenObject Cabinet"):
        assert env.step(plan).accepted, plan
    # cabinet 1 (Cabinet_2) holds mug 2.
    assert env.step("PickupObject Mug Cabinet").accepted
    goto = env.step("GotoLocation CounterTop")
    assert goto.command == f"go to {name(env, 'CounterTop_2')}"  # where the first mug already is
    assert env.step("PutObject Mug CounterTop").won


def test_pickup_prefers_objects_not_already_in_place():
    # Cup_1 is on the shelf (in place for the goal) and on the countertop at once (ALFWorld allows both).
    objects = (R("CounterTop_1", "CounterTop", location="loc_bar_1"), R("Shelf_1", "Shelf", location="loc_bar_1"),
               O("Cup_1", "Cup", "Shelf_1", also_in=("CounterTop_1",)), O("Cup_2", "Cup", "CounterTop_1"),
               O("Cup_3", "Cup", "CounterTop_1"))
    env = AlfredEnv(make_task("pick_two_obj_and_place", "Cup", "Shelf", objects=objects))
    env.reset()
    assert [name(env, c) for c in ("Cup_1", "Cup_2", "Cup_3")] == ["cup 3", "cup 2", "cup 1"]
    env.step("GotoLocation CounterTop")
    assert env.step("PickupObject Cup").command == "take cup 1 from countertop 1"
    env.reset()
    env.step("GotoLocation Shelf")
    assert env.step("PickupObject Cup Shelf").command == "take cup 3 from shelf 1"  # the only one there


def test_toggle_slice_heat_cool_plans():
    env = new_env("look_at_obj_in_light", "Book", "", toggle="DeskLamp")
    for plan in ("GotoLocation CounterTop", "GotoLocation CounterTop", "PickupObject Book CounterTop",
                 "GotoLocation Desk"):
        assert env.step(plan).accepted, plan
    r = env.step("ToggleObject DeskLamp")
    assert r.command == "use desklamp 1" and r.won
    env = new_env("pick_heat_then_place_in_recep", "Tomato", "CounterTop", sliced=True)
    assert "Knife" in env.step("SliceObject Tomato").reason
    for plan in ("GotoLocation CounterTop", "PickupObject Knife CounterTop", "GotoLocation DiningTable"):
        assert env.step(plan).accepted, plan
    r = env.step("SliceObject Tomato")
    assert r.accepted and r.command == "slice tomato 1 with knife 1"
    env = new_env("pick_cool_then_place_in_recep", "Apple", "DiningTable")
    env.step("GotoLocation CounterTop")
    env.step("GotoLocation CounterTop")
    assert env.step("PickupObject Apple").accepted  # the receptacle argument may be omitted
    env.step("GotoLocation Fridge")
    assert env.step("CoolObject Apple Fridge").command == f"cool {name(env, 'Apple_1')} with fridge 1"
    assert env.step("HeatObject Apple").reason.startswith("no Microwave at the agent's location")


@pytest.mark.parametrize("plan, fragment", [
    ("FlyTo Moon", "not a Table A.6 plan"),
    ("GotoLocation", "takes 1 argument"),
    ("GotoLocation Desk Fridge", "takes 1 argument"),
    ("GotoLocation Spaceship", "unknown type 'Spaceship'"),
    ("GotoLocation Toilet", "no Toilet in this room"),
    ("PickupObject Apple Fridge", "no Fridge at the agent's location"),
    ("PutObject Apple CounterTop", "not holding anything"),
    ("End now", "End takes no arguments"),
    ("", "empty"),
    ("take unicorn 1 from countertop 1", "no 'unicorn 1' in this room"),
    ("dance wildly", "or an ALFWorld command"),
])
def test_bad_plans_are_rejected_with_a_reason(plan, fragment):
    env = new_env()
    r = env.step(plan)
    assert not r.accepted and r.observation == "Nothing happens." and fragment in r.reason
    assert not r.done and env.steps == 1


def test_type_names_are_case_insensitive_and_sink_means_sinkbasin():
    env = new_env()
    assert env.step("gotolocation sink").command == "go to sinkbasin 1"
    assert env.step("GOTOLOCATION SinkBasin").command == "go to sinkbasin 1"
    assert env.step("GotoLocation countertop").accepted


def test_step_limit_and_end():
    env = AlfredEnv(make_task("pick_and_place_simple", "Apple", "DiningTable"), max_steps=3)
    env.reset()
    assert not env.step("look").done and not env.step("bogus").done
    last = env.step("look")
    assert last.done and not last.won
    after = env.step("look")
    assert not after.accepted and "over" in after.reason
    env.reset()
    end = env.step("End")
    assert end.done and end.accepted and not end.won
    with pytest.raises(ValueError, match="max_steps"):
        AlfredEnv(make_task("pick_and_place_simple", "Apple", "DiningTable"), max_steps=0)


def test_admissible_plans_ground_to_admissible_commands():
    env = new_env()
    env.step("GotoLocation CounterTop")
    plans = env.admissible_plans()
    assert "PickupObject Knife CounterTop" in plans and "PickupObject Bowl CounterTop" in plans
    assert "PickupObject Apple CounterTop" not in plans and plans[-1] == "End"
    for plan in plans[:-1]:
        probe = AlfredEnv(env.task)
        probe.reset()
        probe.step("GotoLocation CounterTop")
        assert probe.step(plan).accepted, plan


def test_kitchen_objects_are_unchanged_by_tests():
    assert KITCHEN[0].object_id == "CounterTop_1"  # fixtures are immutable specs
