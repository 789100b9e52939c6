"""End's affordance (deder_msgs_py.subgoals): End only while the KG shows Φ_R's sub-goal done; never
against an End the expert wrote; the same rule in process (DederPolicy) and in planner_node's facts."""

from __future__ import annotations

import collections

from deder_msgs_py.subgoals import SUBGOAL, achieved_subgoals, afford_end, shows_done

TRIPLES = [("Agent", "At", "CounterTop"), ("Egg", "In", "Fridge"), ("Apple", "On", "CounterTop x2"),
           ("FloorLamp", "Is", "On"), ("Fridge", "Is", "Open"), ("Agent", "Did", "PutObject Egg Fridge")]


def _rationales(subgoal: str) -> list[str]:
    return ["put a cool egg in countertop", "Agent At CounterTop", "none", subgoal, "none", "none", "End"]


def test_the_triples_name_the_sub_goals_they_show_done() -> None:
    done = achieved_subgoals(TRIPLES)
    assert done == {"put egg in fridge", "put apple in countertop", "turn on floorlamp"}
    assert shows_done("put Egg in  Fridge", done) and not shows_done("put egg in countertop", done)
    assert not shows_done("turn on desklamp", done) and shows_done("turn on floorlamp", done)
    for unchecked in ("heat egg", "pick up egg", "", "put down knife", "free text of a teacher"):
        assert shows_done(unchecked, done)


def test_end_leaves_the_afforded_plans_while_the_sub_goal_is_not_shown() -> None:
    afford = ["GotoLocation CounterTop", "PickupObject Egg Fridge", "End"]
    done = achieved_subgoals(TRIPLES)
    assert afford_end(afford, _rationales("put egg in countertop"), done) == afford[:2]
    assert afford_end(afford, _rationales("put egg in fridge"), done) == afford
    assert afford_end(afford, _rationales("cool egg"), done) == afford  # a form the KG cannot check
    assert afford_end(afford, _rationales("put egg in countertop"), None) == afford  # no facts: no check
    assert afford_end(None, _rationales("put egg in countertop"), done) is None  # no restriction at all
    assert afford_end(afford, ["only", "three", "slots"], done) == afford  # no sub-goal slot
    assert SUBGOAL == 3


def test_every_end_of_the_expert_has_its_sub_goal_shown_in_the_subgraph() -> None:
    """Replayed through the KG stage (EpisodeKG, the default retrieval), the expert's End rows of
    procedural tasks of every type pass the check, and other steps with the same sub-goal do not."""
    from deder_kg_node.episode import EpisodeKG
    from deder_kg_node.graph import KGConfig

    from deder_training.data.expert_dataset import run_expert_episode, solvable_tasks
    from deder_training.teachers.oracle_teacher import oracle_rationales

    tasks, _ = solvable_tasks(14, seed=4)
    ends, blocked = collections.Counter(), 0
    for task in tasks:
        kg = EpisodeKG(KGConfig())
        kg.reset(task.description)
        for row in run_expert_episode(task).rows:
            done = achieved_subgoals(kg.observe(row["observation"], row["prev_plan"] or None))
            subgoal = oracle_rationales(row)[SUBGOAL]
            if row["plan"] == "End":
                assert shows_done(subgoal, done), (task.task_id, subgoal, sorted(done))
                ends[task.task_type] += 1
            elif row["step"] > 0 and not shows_done(subgoal, done):
                blocked += 1
    assert sum(ends.values()) == len(tasks) and len(ends) >= 5, ends
    assert blocked > len(tasks)  # the check is no tautology: mid-task, End would be refused


def test_the_in_process_policy_checks_end_on_its_subgraph() -> None:
    """deder_kg_factory reports the sub-goals V's triples show done; planning_stage drops End with them."""
    from deder_training.evaluation.deder_policy import deder_kg_factory, planning_stage

    kg_fn = deder_kg_factory()()
    task = "put some pen on desk."
    kg_fn(task, None, "You are in the middle of a room. Looking quickly around you, you see a desk 1, a garbagecan 1."
          "\n\nYour task is to: put some pen on desk.")
    kg_fn(task, "GotoLocation GarbageCan", "You arrive at loc 6. On the garbagecan 1, you see a pen 2.")
    held = kg_fn(task, "PickupObject Pen GarbageCan", "You pick up the pen 2 from the garbagecan 1.")
    assert "put pen in desk" not in held.achieved and "End" in held.afford
    kg_fn(task, "GotoLocation Desk", "You arrive at loc 2. On the desk 1, you see a cd 1.")
    placed = kg_fn(task, "PutObject Pen Desk", "You put the pen 2 in/on the desk 1.")
    assert "put pen in desk" in placed.achieved

    class Planner:  # records the afforded plans Φ_P is asked to choose among
        def generate(self, rationales, entities, avoid, afford=None):
            self.afford = afford
            return "End"

    planner = Planner()
    planning_stage(planner, _rationales("put pen in desk"), {"Pen", "Desk"}, (), held.afford, held.achieved)
    assert "End" not in planner.afford and set(planner.afford) == set(held.afford) - {"End"}
    planning_stage(planner, _rationales("put pen in desk"), {"Pen", "Desk"}, (), placed.afford, placed.achieved)
    assert "End" in planner.afford
