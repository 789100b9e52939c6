"""The guard's search memory (deder_kg_node.search_memory): no going back to receptacles already looked
into for nothing the task names."""

from __future__ import annotations

import pytest
from deder_kg_node.episode import EpisodeKG
from deder_kg_node.graph import KGConfig
from deder_kg_node.search_memory import needless_revisits, task_types

ROOM = ("You are in the middle of a room. Looking quickly around you, you see a desk 1, a drawer 2, a drawer 1, "
        "a garbagecan 1, a microwave 1, and a shelf 1.")


def _episode(task: str, *steps: tuple[str, str], search_memory: bool = True) -> EpisodeKG:
    kg = EpisodeKG(KGConfig(encoder="lexical"), search_memory=search_memory)
    kg.reset(task)
    kg.observe(f"{ROOM}\n\nYour task is to: {task}", None)
    for plan, observation in steps:
        kg.observe(observation, plan)
    return kg


def test_the_task_names_what_is_worth_going_back_for() -> None:
    assert {"Pen", "Desk"} <= task_types("put some pen on desk.")
    assert {"Knife", "ButterKnife", "Apple"} <= task_types("put a slice of apple in fridge.")
    assert not {"Knife", "ButterKnife"} & task_types("put a clean apple in fridge.")


def test_a_search_does_not_go_back_to_drawers_it_found_empty() -> None:
    """Both drawers opened and empty: a third GotoLocation Drawer can only reopen one of them. A drawer
    seen closed and left unopened was not looked into, so it stays worth a visit."""
    task = "put some pen on desk."
    closed_one = _episode(task, ("GotoLocation Drawer", "You arrive at loc 3. The drawer 1 is closed."),
                          ("GotoLocation Drawer", "You arrive at loc 4. The drawer 2 is closed."))
    assert "GotoLocation Drawer" not in closed_one.futile  # drawer 1 was never opened
    searched = (("GotoLocation Drawer", "You arrive at loc 3. The drawer 1 is closed."),
                ("OpenObject Drawer", "You open the drawer 1. The drawer 1 is open. In it, you see nothing."),
                ("GotoLocation Drawer", "You arrive at loc 4. The drawer 2 is closed."),
                ("OpenObject Drawer", "You open the drawer 2. The drawer 2 is open. In it, you see nothing."))
    kg = _episode(task, *searched)
    assert "GotoLocation Drawer" in kg.futile
    off = _episode(task, *searched, search_memory=False)
    assert "GotoLocation Drawer" not in off.futile and "GotoLocation Drawer" in off.needless_revisits()
    assert not {"GotoLocation Desk", "GotoLocation GarbageCan", "GotoLocation Shelf"} & kg.futile
    kg.observe("You arrive at loc 6. On the shelf 1, you see a cd 1.", "GotoLocation Shelf")
    assert "GotoLocation Shelf" not in kg.futile  # the only shelf is where the agent stands: nothing to go back to
    kg.observe("You arrive at loc 3. On the garbagecan 1, you see a pen 2.", "GotoLocation GarbageCan")
    kg.observe("You arrive at loc 7. On the microwave 1, you see nothing.", "GotoLocation Microwave")
    # the garbage can holds a pen, which the task names; the desk was never visited
    assert kg.needless_revisits() == {"GotoLocation Drawer", "GotoLocation Shelf"}


def test_what_the_agent_holds_decides_the_exceptions() -> None:
    """The task's receptacle and a station stay reachable while holding (not with empty hands); a slicer
    may go back anywhere; a task that names no receptacle of the room leaves the carried object's place
    open."""
    triples = [("Room", "Has", r) for r in ("Shelf 1", "Microwave 1", "Desk 1", "Drawer 1")]
    explored = {"Shelf 1", "Microwave 1", "Desk 1", "Drawer 1"}
    holding = [*triples, ("Agent", "At", "Drawer 1"), ("Agent", "Holding", "Pen 1")]
    assert needless_revisits(holding, explored, {"Pen", "Desk"}) == {"GotoLocation Shelf"}
    assert needless_revisits(holding, explored, {"Pen"}) == set()  # "throw it away": no place named
    knife = [*triples, ("Agent", "At", "Drawer 1"), ("Agent", "Holding", "Knife 1")]
    assert needless_revisits(knife, explored, {"Apple", "Desk", "Knife"}) == set()
    empty = [*triples, ("Agent", "At", "Drawer 1")]
    # empty-handed, only what lies there counts: the desk the pen goes to is no reason to go back
    assert needless_revisits(empty, explored, {"Pen", "Desk"}) == {"GotoLocation Shelf", "GotoLocation Microwave",
                                                                   "GotoLocation Desk"}
    assert needless_revisits([*empty, ("Pen 2", "On", "Desk 1")], explored - {"Shelf 1"}, {"Pen", "Desk"}) == {
        "GotoLocation Microwave"}


@pytest.mark.parametrize("seed", [11, 12])
def test_no_plan_of_the_expert_is_a_needless_revisit(seed: int) -> None:
    """Replayed through the KG, the expert never goes back where the rule says it need not, and the rule
    is exercised: some step has a needless revisit among its futile plans."""
    from deder_training.data.expert_dataset import run_expert_episode, solvable_tasks

    tasks, _ = solvable_tasks(60, seed=seed)
    ruled_out = 0
    for task in tasks:
        kg = EpisodeKG(KGConfig(encoder="lexical"))
        kg.reset(task.description)
        for row in run_expert_episode(task).rows:
            kg.observe(row["observation"], row["prev_plan"] or None)
            revisits = kg.needless_revisits()
            assert revisits <= kg.futile
            assert row["plan"] not in kg.futile, (task.task_id, row["step"], row["plan"], sorted(kg.futile))
            ruled_out += bool(revisits)
    assert ruled_out >= 1


@pytest.mark.parametrize("search_memory", [True, False])
def test_the_switch_reaches_the_in_process_kg_stage(search_memory: bool) -> None:
    """``deder eval/games --search-memory off`` builds its policies' KG stage with the memory off: the same
    searched drawers, and only with it on does the step's avoid set name the way back."""
    from deder_training.evaluation.deder_policy import deder_kg_factory

    task = "put some pen on desk."
    kg_fn = deder_kg_factory(KGConfig(encoder="lexical"), search_memory=search_memory)()
    kg_fn(task, None, f"{ROOM}\n\nYour task is to: {task}")
    for plan, observation in (("GotoLocation Drawer", "You arrive at loc 3. The drawer 1 is closed."),
                              ("OpenObject Drawer", "You open the drawer 1. The drawer 1 is open. In it, you see nothing."),
                              ("GotoLocation Drawer", "You arrive at loc 4. The drawer 2 is closed."),
                              ("OpenObject Drawer", "You open the drawer 2. The drawer 2 is open. In it, you see nothing.")):
        step = kg_fn(task, plan, observation)
    assert ("GotoLocation Drawer" in step.avoid) is search_memory
