"""PlannerNode's use of the KG facts (entities, avoided and afforded plans, the sub-goals the triples show
done), driven by calling its callbacks directly."""

from __future__ import annotations

import time
from pathlib import Path

import rclpy
from deder_msgs_py.schemas import KnowledgeGraph
from deder_msgs_py.typed import to_msg


def test_planner_reads_kg_facts_and_never_stalls_without_a_kg_publisher(tiny_checkpoint: Path) -> None:
    """With the guard on and no KG ever received (rationales fed directly), a step takes the facts at
    once instead of waiting KG_WAIT_S; once KGs arrive, each step gets its own entities and avoided plan."""
    from deder_planner_node.node_parameters import KG_WAIT_S
    from deder_planner_node.plan_decision import step_facts
    from deder_planner_node.planner_node import PlannerNode
    from deder_ros_common.lifecycle import lifecycle_state

    rclpy.init(args=["--ros-args", "-p", f"checkpoint:={tiny_checkpoint / 'planner'}"])
    node = PlannerNode()
    try:
        assert lifecycle_state(node) == "active"  # autostart (the default): configured and activated at once
        assert node.params["guard"] is True and node.params["constrained"] is True  # the policy's serving.json
        node.params["constrained"] = False
        started = time.monotonic()
        assert step_facts(node, 0, 0) == (None, [], None, None)
        assert time.monotonic() - started < KG_WAIT_S / 2
        kg = KnowledgeGraph(episode=0, step=1, triples=[("Pen", "On", "Desk")], task="put a pen on desk.",
                            entities=["Desk", "Pen", "Shelf"], avoid=["GotoLocation Desk"],
                            afford=["GotoLocation Shelf", "PickupObject Pen Desk", "End"])
        node.on_kg(to_msg(kg))
        assert step_facts(node, 0, 1) == (None, ["GotoLocation Desk"], None, None)  # unconstrained: no entity set
        node.params["constrained"] = True
        assert step_facts(node, 0, 1) == ({"Desk", "Pen", "Shelf"}, ["GotoLocation Desk"],
                                          ["GotoLocation Shelf", "PickupObject Pen Desk", "End"], {"put pen in desk"})
        started = time.monotonic()
        assert step_facts(node, 0, 2) == (None, [], None, None)  # its KG never came: waited once, then counted
        assert time.monotonic() - started >= KG_WAIT_S * 0.9
        assert node.health.status().dropped == 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def test_planner_publishes_no_end_until_the_kg_shows_the_goal(tiny_checkpoint: Path) -> None:
    """The goal's affordance in the node itself: with the KG affording End and another plan, a published
    plan is the other one while the triples do not show the goal (a pen on the shelf), and End once the KG
    affords only End and shows the goal done; the templated task decides what is picked up even when Φ_R
    misreads it."""
    from deder_msgs_py.schemas import RationaleSet
    from deder_planner_node.planner_node import PlannerNode

    rclpy.init(args=["--ros-args", "-p", f"checkpoint:={tiny_checkpoint / 'planner'}",
                     "-p", "constrained:=true"])
    node = PlannerNode()
    published: list[str] = []
    node.outputs.publish = lambda plan, info: published.append(plan) or True  # the plan the node would send
    offered: list[list[str]] = []  # the afforded plans Φ_P chooses among (the real policy still decodes)
    generate = node.policy.generate
    node.policy.generate = lambda *args, **kw: offered.append(sorted(kw["afford"])) or generate(*args, **kw)
    rationales = ["put a pen in shelf", "Agent At Desk", "none", "put pen in shelf", "none", "Pen Shelf", "End"]
    misread = ["put a cd in shelf", *rationales[1:]]  # the templated task, not Φ_R's goal, says what to take
    try:
        for step, triples, afford, rset in (
            (1, [("Pen", "On", "Desk"), ("Cd", "On", "Desk"), ("Agent", "At", "Desk")],
             ["PickupObject Cd Desk", "PickupObject Pen Desk", "End"], misread),
            (2, [("Pen", "On", "Desk"), ("Agent", "At", "Desk")], ["GotoLocation Shelf", "End"], rationales),
            (3, [("Pen", "On", "Shelf"), ("Agent", "At", "Shelf")], ["End"], rationales),
        ):
            node.on_kg(to_msg(KnowledgeGraph(episode=0, step=step, triples=triples, task="put a pen in shelf.",
                                             entities=["Cd", "Desk", "Pen", "Shelf"], afford=afford)))
            node.slot.offer(0, step, RationaleSet(episode=0, step=step, rationales=rset, task="put a pen in shelf."))
            node.infer()
        assert offered == [["PickupObject Pen Desk"], ["GotoLocation Shelf"], ["End"]]
        assert published == ["PickupObject Pen Desk", "GotoLocation Shelf", "End"]
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
