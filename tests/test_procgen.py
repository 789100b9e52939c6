"""Procedural tasks: seeded, all 7 types, feasible goals that do not start satisfied, ALFWorld templates."""

import pytest

from deder_training.sim.procgen import TEMPLATES, describe_goal, generate_tasks
from deder_training.sim.scenes import default_catalog
from deder_training.sim.task import TASK_TYPES, Goal


def test_seeded_and_deterministic():
    a, b, c = generate_tasks(14, seed=3), generate_tasks(14, seed=3), generate_tasks(14, seed=4)
    assert a == b
    assert [t.objects for t in a] != [t.objects for t in c]
    assert generate_tasks(20, seed=3)[:14] == a  # a task depends on (seed, index) only


def test_all_types_and_feasible_goals():
    cat = default_catalog()
    tasks = generate_tasks(70, seed=0)
    assert {t.task_type for t in tasks} == set(TASK_TYPES)
    for t in tasks:
        g = t.goal
        receps = {o.object_id: o.object_type for o in t.objects if o.is_receptacle}
        objs = [o for o in t.objects if not o.is_receptacle]
        assert all(o.parent in receps for o in objs), t.task_id
        targets = [o for o in objs if o.object_type == g.object_target]
        assert len(targets) >= (2 if g.task_type == "pick_two_obj_and_place" else 1), t.task_id
        if g.parent_target:
            assert g.parent_target in receps.values()
            assert all(receps[o.parent] != g.parent_target for o in targets), "goal satisfied at the start"
        if g.toggle_target:
            assert any(o.object_type == g.toggle_target for o in objs)
        if g.mrecep_target:
            assert cat.can_contain(g.mrecep_target, g.object_target)
        assert t.description.endswith(".") and g.object_target.lower() in t.description


def test_templates_follow_alfworld():
    assert describe_goal(Goal("pick_clean_then_place_in_recep", "Apple", "Fridge")) == "put a clean apple in fridge."
    assert describe_goal(Goal("look_at_obj_in_light", "AlarmClock", toggle_target="DeskLamp")) == \
        "look at alarmclock under the desklamp."
    assert describe_goal(Goal("pick_two_obj_and_place", "Pencil", "Drawer")) == "put two pencil in drawer."
    assert describe_goal(Goal("pick_and_place_simple", "Mug", "CoffeeMachine"), 1) == "put some mug on coffeemachine."
    assert describe_goal(Goal("pick_heat_then_place_in_recep", "Egg", "GarbageCan"), 1) == \
        "heat some egg and put it in garbagecan."
    assert set(TEMPLATES) == set(TASK_TYPES)


def test_scene_and_type_filters_and_errors():
    tasks = generate_tasks(6, seed=1, scenes=["FloorPlan301"], task_types=["look_at_obj_in_light"])
    assert {t.scene for t in tasks} == {"FloorPlan301"} and {t.task_type for t in tasks} == {"look_at_obj_in_light"}
    with pytest.raises(ValueError, match="unknown task types"):
        generate_tasks(1, seed=0, task_types=["pick_three"])
    with pytest.raises(ValueError, match="unknown scenes"):
        generate_tasks(1, seed=0, scenes=["FloorPlan999"])
    with pytest.raises(ValueError, match="n must be"):
        generate_tasks(-1, seed=0)
