"""Goal (SR) and sub-goal (GC) checks for all 7 ALFRED task types, following ALFRED's env/tasks.py."""

from __future__ import annotations

from sim_helpers import KITCHEN, O, R, make_task

from deder_training.sim.env import AlfredEnv


def play(task, commands: list[str]) -> list[tuple[tuple[int, int], bool]]:
    """Run instance commands (``{Id}`` placeholders) and return (goal_conditions, won) after each."""
    env = AlfredEnv(task, max_steps=100)
    env.reset()
    out = []
    for command in commands:
        for eid, ent in env.state.entities.items():
            command = command.replace("{" + eid + "}", ent.name)
        r = env.step(command)
        assert r.accepted, (command, r.reason)
        out.append((r.goal_conditions, r.won))
    return out


FETCH_APPLE = ["go to {CounterTop_1}", "take {Apple_1} from {CounterTop_1}"]


def test_pick_and_place_simple():
    trace = play(make_task("pick_and_place_simple", "Apple", "DiningTable"),
                 FETCH_APPLE + ["go to {DiningTable_1}", "put {Apple_1} in/on {DiningTable_1}"])
    assert [t[0] for t in trace] == [(0, 1), (0, 1), (0, 1), (1, 1)] and trace[-1][1]


def test_pick_two_needs_two_distinct_instances_in_one_receptacle():
    task = make_task("pick_two_obj_and_place", "Mug", "CounterTop")
    trace = play(task, ["go to {DiningTable_1}", "take {Mug_2} from {DiningTable_1}", "go to {CounterTop_1}",
                        "put {Mug_2} in/on {CounterTop_1}", "go to {Cabinet_2}", "open {Cabinet_2}",
                        "take {Mug_1} from {Cabinet_2}", "go to {CounterTop_2}", "put {Mug_1} in/on {CounterTop_2}"])
    assert trace[3] == ((1, 2), False)
    assert trace[-1] == ((1, 2), False)  # one mug on each countertop is not "two in one receptacle"
    trace = play(task, ["go to {DiningTable_1}", "take {Mug_2} from {DiningTable_1}", "go to {CounterTop_1}",
                        "put {Mug_2} in/on {CounterTop_1}", "go to {Cabinet_2}", "open {Cabinet_2}",
                        "take {Mug_1} from {Cabinet_2}", "go to {CounterTop_1}", "put {Mug_1} in/on {CounterTop_1}"])
    assert trace[-1] == ((2, 2), True)


def test_look_at_obj_in_light_needs_object_held_and_lamp_on_here():
    task = make_task("look_at_obj_in_light", "Book", toggle="DeskLamp")
    trace = play(task, ["go to {Desk_1}", "use {DeskLamp_1}", "go to {CounterTop_1}", "take {Book_1} from {CounterTop_1}",
                        "go to {Desk_1}"])
    assert trace[1] == ((1, 2), False)  # lamp on, book not held
    assert trace[3] == ((1, 2), False)  # book held, but the lit lamp is elsewhere
    assert trace[4] == ((2, 2), True)


def test_clean_heat_cool_need_state_and_placement():
    for task_type, station, verb in (("pick_clean_then_place_in_recep", "SinkBasin_1", "clean"),
                                     ("pick_heat_then_place_in_recep", "Microwave_1", "heat"),
                                     ("pick_cool_then_place_in_recep", "Fridge_1", "cool")):
        task = make_task(task_type, "Apple", "DiningTable")
        placed_first = play(task, FETCH_APPLE + ["go to {DiningTable_1}", "put {Apple_1} in/on {DiningTable_1}"])
        assert placed_first[-1] == ((1, 3), False), task_type  # placed but not changed
        trace = play(task, FETCH_APPLE + [f"go to {{{station}}}", f"{verb} {{Apple_1}} with {{{station}}}",
                                          "go to {DiningTable_1}", "put {Apple_1} in/on {DiningTable_1}"])
        assert trace[3] == ((1, 3), False) and trace[-1] == ((3, 3), True), task_type


def test_movable_recep_needs_object_in_movable_and_movable_in_parent():
    task = make_task("pick_and_place_with_movable_recep", "Apple", "DiningTable", mrecep="Bowl")
    trace = play(task, FETCH_APPLE + ["go to {CounterTop_2}", "put {Apple_1} in/on {Bowl_1}",
                                      "take {Bowl_1} from {CounterTop_2}", "go to {DiningTable_1}",
                                      "put {Bowl_1} in/on {DiningTable_1}"])
    assert trace[3] == ((1, 3), False)  # apple in bowl
    assert trace[-1] == ((3, 3), True)


def test_sliced_goal_adds_a_condition_and_needs_the_sliced_instance():
    objects = (*KITCHEN, O("Apple_3", "Apple", "DiningTable_1"))
    task = make_task("pick_and_place_simple", "Apple", "DiningTable", sliced=True, objects=objects)
    trace = play(task, ["go to {CounterTop_2}", "take {Knife_1} from {CounterTop_2}", "go to {CounterTop_1}",
                        "slice {Apple_1} with {Knife_1}"])
    # Apple_3 already lies on the table, but it is not sliced: only the slicing condition is met.
    assert trace[-1] == ((1, 2), False)
    trace = play(task, ["go to {CounterTop_2}", "take {Knife_1} from {CounterTop_2}", "go to {DiningTable_1}",
                        "slice {Apple_3} with {Knife_1}"])
    assert trace[-1] == ((2, 2), True)


def test_goal_already_true_at_start_counts_as_met():
    objects = (R("Fridge_1", "Fridge"), O("Egg_1", "Egg", "Fridge_1"), R("CounterTop_1", "CounterTop"))
    env = AlfredEnv(make_task("pick_and_place_simple", "Egg", "Fridge", objects=objects))
    env.reset()
    assert env.goal_conditions() == (1, 1)


def test_pick_two_sliced_needs_both_instances_sliced():
    objects = (*KITCHEN, O("Apple_3", "Apple", "CounterTop_1"))
    task = make_task("pick_two_obj_and_place", "Apple", "DiningTable", sliced=True, objects=objects)
    trace = play(task, ["go to {CounterTop_2}", "take {Knife_1} from {CounterTop_2}", "go to {CounterTop_1}",
                        "slice {Apple_1} with {Knife_1}", "put {Knife_1} in/on {CounterTop_1}",
                        "take {Apple_1} from {CounterTop_1}", "go to {DiningTable_1}", "put {Apple_1} in/on {DiningTable_1}",
                        "go to {CounterTop_1}", "take {Apple_3} from {CounterTop_1}", "go to {DiningTable_1}",
                        "put {Apple_3} in/on {DiningTable_1}"])
    assert trace[3][0] == (1, 4)  # one of two sliced
    assert trace[-1] == ((2, 4), False)  # two apples placed, only one sliced: one sliced counts as placed
