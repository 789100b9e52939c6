"""Action semantics: each action's preconditions and effects, on a small hand-built kitchen."""

from __future__ import annotations

import pytest
from sim_helpers import make_task

from deder_training.sim.env import AlfredEnv


@pytest.fixture
def env() -> AlfredEnv:
    e = AlfredEnv(make_task("pick_and_place_simple", "Potato", "Microwave"), max_steps=100)
    e.reset()
    return e


def name(env: AlfredEnv, entity_id: str) -> str:
    return env.state.entities[entity_id].name


def run(env: AlfredEnv, command: str):
    """Step with instance names written as ``{Id}`` placeholders."""
    for eid, ent in env.state.entities.items():
        command = command.replace("{" + eid + "}", ent.name)
    return env.step(command)


def test_goto_shows_contents_and_closed_receptacles(env):
    r = run(env, "go to {CounterTop_1}")
    assert r.accepted and r.observation.startswith("You arrive at loc ")
    assert f"On the {name(env, 'CounterTop_1')}, you see a {name(env, 'Apple_1')}, and a book 1." in r.observation
    r = run(env, "go to {Cabinet_1}")
    assert r.observation.endswith(f"The {name(env, 'Cabinet_1')} is closed.")
    assert "apple" not in r.observation  # closed receptacles hide their contents


def test_open_reveals_and_close_hides(env):
    assert not run(env, "open {Cabinet_1}").accepted  # not at its location yet
    run(env, "go to {Cabinet_1}")
    r = run(env, "open {Cabinet_1}")
    assert r.observation == f"You open the {name(env, 'Cabinet_1')}. The {name(env, 'Cabinet_1')} is open. In it, you see a {name(env, 'Apple_2')}."
    assert not run(env, "open {Cabinet_1}").accepted  # already open
    assert run(env, "close {Cabinet_1}").observation == f"You close the {name(env, 'Cabinet_1')}."
    r = run(env, "take {Apple_2} from {Cabinet_1}")
    assert not r.accepted and "closed" in r.reason
    assert not run(env, "open {CounterTop_1}").accepted  # countertops are not openable


def test_take_needs_empty_hand_and_presence(env):
    assert not run(env, "take {Apple_1} from {CounterTop_1}").accepted  # not there yet
    run(env, "go to {CounterTop_1}")
    r = run(env, "take {Apple_1} from {CounterTop_1}")
    assert r.accepted and r.observation == f"You pick up the {name(env, 'Apple_1')} from the {name(env, 'CounterTop_1')}."
    assert env.state.holding == "Apple_1" and "Apple_1" not in env.state.contents["CounterTop_1"]
    r = run(env, "take book 1 from {CounterTop_1}")
    assert not r.accepted and "hands are full" in r.reason
    assert run(env, "inventory").observation == f"You are carrying: a {name(env, 'Apple_1')}."


def test_put_requires_open_and_compatible(env):
    run(env, "go to {CounterTop_1}")
    run(env, "take {Apple_1} from {CounterTop_1}")
    run(env, "go to {Fridge_1}")
    assert "closed" in run(env, "put {Apple_1} in {Fridge_1}").reason
    run(env, "open {Fridge_1}")
    r = run(env, "put {Apple_1} in/on {Fridge_1}")
    assert r.observation == f"You put the {name(env, 'Apple_1')} in/on the {name(env, 'Fridge_1')}."
    assert env.state.holding is None and "Apple_1" in env.state.contents["Fridge_1"]
    # A lamp does not fit in a fridge (ALFRED's compatibility table).
    run(env, "go to {Desk_1}")
    run(env, "take desklamp 1 from {Desk_1}")
    run(env, "go to {Fridge_1}")
    assert "does not fit" in run(env, "put desklamp 1 in {Fridge_1}").reason


def test_heat_cool_clean_need_the_right_place_and_holding(env):
    run(env, "go to {CounterTop_1}")
    run(env, "take {Apple_1} from {CounterTop_1}")
    assert not run(env, "heat {Apple_1} with {Microwave_1}").accepted  # not at the microwave
    run(env, "go to {Microwave_1}")
    r = run(env, "heat {Apple_1} with {Microwave_1}")
    assert r.observation == f"You heat the {name(env, 'Apple_1')} using the microwave 1."
    apple = env.state.entities["Apple_1"]
    assert apple.hot and not apple.cool and env.state.holding == "Apple_1"  # still held; no need to open
    assert not run(env, "cool {Apple_1} with {Microwave_1}").accepted  # cooling needs a fridge
    run(env, "go to {Fridge_1}")
    assert run(env, "cool {Apple_1} with {Fridge_1}").accepted and apple.cool and not apple.hot
    assert not run(env, "clean {Apple_1} with {Fridge_1}").accepted
    run(env, "go to sinkbasin 1")
    assert run(env, "clean {Apple_1} with sinkbasin 1").accepted and apple.clean
    assert run(env, "examine {Apple_1}").observation == f"This is a cool and clean {name(env, 'Apple_1')}."


def test_slice_needs_a_knife_in_hand(env):
    run(env, "go to {DiningTable_1}")
    assert "knife" in run(env, "slice tomato 1 with knife 1").reason
    run(env, "go to {CounterTop_2}")
    run(env, "take knife 1 from {CounterTop_2}")
    assert not run(env, "slice tomato 1 with knife 1").accepted  # the tomato is elsewhere
    run(env, "go to {DiningTable_1}")
    r = run(env, "slice tomato 1 with knife 1")
    assert r.observation == "You sliced the tomato 1 with the knife 1." and env.state.entities["Tomato_1"].sliced
    assert "cannot be sliced" in run(env, "slice {Mug_2} with knife 1").reason


def test_toggle_lamp_at_its_location(env):
    assert not run(env, "use desklamp 1").accepted
    run(env, "go to {Desk_1}")
    assert run(env, "use desklamp 1").observation == "You turn on the desklamp 1."
    lamp = env.state.entities["DeskLamp_1"]
    assert lamp.toggled and lamp.is_on
    # ALFWorld's grammar keys on isToggled, which stays set: a second use still says "turn on".
    assert run(env, "use desklamp 1").observation == "You turn on the desklamp 1." and not lamp.is_on
    assert "no switch" in run(env, "use book 1").reason


def test_movable_receptacle_carries_its_contents(env):
    run(env, "go to {CounterTop_1}")
    run(env, "take {Apple_1} from {CounterTop_1}")
    run(env, "go to {CounterTop_2}")
    r = run(env, "put {Apple_1} in/on bowl 1")
    assert r.accepted and env.state.entities["Apple_1"].container == "Bowl_1"
    assert "Apple_1" in env.state.contents["CounterTop_2"]  # in the bowl, so on the countertop too
    run(env, "take bowl 1 from {CounterTop_2}")
    assert "Apple_1" not in env.state.contents["CounterTop_2"]
    run(env, "go to {Microwave_1}")
    run(env, "open {Microwave_1}")
    assert run(env, "put bowl 1 in {Microwave_1}").accepted
    assert env.state.contents["Microwave_1"] == sorted(["Apple_1", "Bowl_1"], key=str.lower)
    assert run(env, "examine bowl 1").observation == f"This is a normal bowl 1. In it, you see a {name(env, 'Apple_1')}."


def test_admissible_commands_follow_preconditions(env):
    cmds = env.admissible_commands()
    assert "inventory" in cmds and "look" in cmds and all(c.startswith("go to") for c in cmds if c not in ("inventory", "look"))
    run(env, "go to {CounterTop_1}")
    cmds = env.admissible_commands()
    assert f"take {name(env, 'Apple_1')} from {name(env, 'CounterTop_1')}" in cmds
    run(env, "take {Apple_1} from {CounterTop_1}")
    run(env, "go to {Microwave_1}")
    cmds = env.admissible_commands()
    assert f"heat {name(env, 'Apple_1')} with microwave 1" in cmds and "open microwave 1" in cmds
    assert not any(c.startswith("put") for c in cmds)  # closed microwave
    assert cmds == sorted(cmds)


def test_malformed_tasks_fail_with_a_clear_error():
    from sim_helpers import O, R
    with pytest.raises(ValueError, match="not in task.objects"):
        AlfredEnv(make_task("pick_and_place_simple", "Apple", "Fridge",
                            objects=(R("Fridge_1", "Fridge"), O("Apple_1", "Apple", "Table_9"))))
    with pytest.raises(ValueError, match="appears twice"):
        AlfredEnv(make_task("pick_and_place_simple", "Apple", "Fridge",
                            objects=(R("Fridge_1", "Fridge"), R("Fridge_1", "Fridge"))))


def test_look_lists_objects_here_outside_the_faced_receptacle():
    from sim_helpers import O, R
    objects = (R("Desk_1", "Desk", location="loc_bar_1"), R("Bed_1", "Bed", location="loc_bar_2"),
               O("Book_1", "Book", "Desk_1"), O("BasketBall_1", "BasketBall", None, location="loc_bar_1"))
    env = AlfredEnv(make_task("pick_and_place_simple", "Book", "Bed", objects=objects))
    assert env.reset().startswith("You are in the middle of a room.")
    assert env.step("look").observation.startswith("You are in the middle of a room. Looking quickly around")
    env.step("go to desk 1")
    assert env.step("look").observation == "You are facing the desk 1. Next to it, you see a basketball 1."
    env.step("take book 1 from desk 1")
    env.step("go to bed 1")
    assert env.step("look").observation == "You are facing the bed 1. Next to it, you see nothing."
