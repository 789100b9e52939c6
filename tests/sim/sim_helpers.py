"""Small hand-built tasks for the simulator tests (generated-style ids, real catalog facts)."""

from __future__ import annotations

from pathlib import Path

import pytest

from deder_training.sim.procgen import describe_goal
from deder_training.sim.task import Goal, ObjectSpec, Task

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"
ALFWORLD = DATA / "alfworld"


def R(object_id: str, rtype: str, **kw) -> ObjectSpec:  # noqa: N802, E743 - reads like a table row
    """A receptacle spec."""
    return ObjectSpec(object_id=object_id, object_type=rtype, is_receptacle=True, **kw)


def O(object_id: str, otype: str, parent: str | None, **kw) -> ObjectSpec:  # noqa: N802, E743
    """An object spec."""
    return ObjectSpec(object_id=object_id, object_type=otype, parent=parent, **kw)


KITCHEN = (
    R("CounterTop_1", "CounterTop"), R("CounterTop_2", "CounterTop"), R("Fridge_1", "Fridge"),
    R("Microwave_1", "Microwave"), R("SinkBasin_1", "SinkBasin"), R("Cabinet_1", "Cabinet"),
    R("Cabinet_2", "Cabinet"), R("DiningTable_1", "DiningTable"), R("Desk_1", "Desk"),
    O("Apple_1", "Apple", "CounterTop_1"), O("Apple_2", "Apple", "Cabinet_1"), O("Knife_1", "Knife", "CounterTop_2"),
    O("Bowl_1", "Bowl", "CounterTop_2"), O("Mug_1", "Mug", "Cabinet_2"), O("Mug_2", "Mug", "DiningTable_1"),
    O("Tomato_1", "Tomato", "DiningTable_1"), O("DeskLamp_1", "DeskLamp", "Desk_1"), O("Book_1", "Book", "CounterTop_1"),
    O("Potato_1", "Potato", "Fridge_1"),
)


def make_task(task_type: str, obj: str, parent: str = "", mrecep: str = "", toggle: str = "",
              sliced: bool = False, objects: tuple[ObjectSpec, ...] = KITCHEN) -> Task:
    """A task over ``objects`` (default: a small kitchen) with the given goal."""
    goal = Goal(task_type=task_type, object_target=obj, parent_target=parent, mrecep_target=mrecep,
                toggle_target=toggle, object_sliced=sliced)
    return Task(task_id=f"test-{task_type}", source="test", scene="FloorPlan1", goal=goal,
                description=describe_goal(goal) + ".", objects=objects)  # the agent executor reads it


@pytest.fixture
def kitchen_task() -> Task:
    """put a clean apple in the fridge, in the small kitchen."""
    return make_task("pick_clean_then_place_in_recep", "Apple", "Fridge")


def needs_data() -> pytest.MarkDecorator:
    """Skip a test when the shared ALFWorld data is not present."""
    return pytest.mark.skipif(not (ALFWORLD / "transcripts").is_dir(), reason=f"no ALFWorld data at {ALFWORLD}")
