"""KgNode's ordering rules, driven by calling its callbacks directly (no DDS, no other processes)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
import rclpy
from deder_msgs_py.schemas import Plan
from deder_msgs_py.typed import from_msg, to_msg
from std_msgs.msg import String

from deder_interfaces.msg import PlanInfo

TASK = "put a apple in fridge."
OBS0 = "You are in the middle of a room. Looking quickly around you, you see a fridge 1, and a countertop 1.\n\n" \
       f"Your task is to: {TASK}"
OBS1 = "You arrive at loc 3. On the countertop 1, you see a apple 1."
OBS2 = "You pick up the apple 1 from the countertop 1."


@pytest.fixture
def node(tmp_path: Path):
    from deder_kg_node.kg_node import KgNode

    (tmp_path / "kg_config.json").write_text(json.dumps({"encoder": "lexical"}))
    rclpy.init(args=["--ros-args", "-p", f"checkpoint:={tmp_path}", "-p", "plan_timeout_s:=0.2"])
    kg = KgNode()
    kg.sent = []
    kg.pub.publish = lambda msg: kg.sent.append(from_msg(msg, "kg"))  # capture instead of DDS
    try:
        yield kg
    finally:
        kg.destroy_node()
        rclpy.try_shutdown()


def plan(node, episode: int, step: int, text: str, rationales: list[str] | None = None) -> None:
    node.on_plan_info(to_msg(Plan(episode=episode, step=step, plan=text, rationales=rationales or [])))


def test_observation_before_the_task_waits_for_it(node) -> None:
    node.on_observation(String(data=OBS0))
    assert node.sent == []
    node.on_task(String(data=TASK))
    assert [(k.episode, k.step, k.task) for k in node.sent] == [(0, 0, TASK)]


def test_step_waits_for_the_previous_plan_then_sees_it(node) -> None:
    node.on_task(String(data=TASK))
    node.on_observation(String(data=OBS0))
    node.on_observation(String(data=OBS1))
    assert [k.step for k in node.sent] == [0]  # o_1 waits for a_0
    plan(node, 0, 0, "GotoLocation CounterTop")
    assert [k.step for k in node.sent] == [0, 1]
    assert ("Agent", "At", "CounterTop") in node.sent[1].triples  # U used a_0 and o_1


def test_backlog_is_folded_and_counted_as_folded(node) -> None:
    node.on_task(String(data=TASK))
    node.on_observation(String(data=OBS0))
    for text in (OBS1, OBS2, OBS1):
        node.on_observation(String(data=text))
    plan(node, 0, 0, "GotoLocation CounterTop")
    assert [k.step for k in node.sent] == [0, 3]
    assert node.health.dropped["folded"] == 2 and node.received == 4


def test_a_missing_plan_times_out_and_the_episode_goes_on(node) -> None:
    node.on_task(String(data=TASK))
    node.on_observation(String(data=OBS0))
    node.on_observation(String(data=OBS1))
    time.sleep(0.25)  # past plan_timeout_s = 0.2; the timer callback is called by hand below
    node.check_timeout()
    assert [k.step for k in node.sent] == [0, 1]
    assert node.health.dropped["plan_timeout"] == 1


def test_plans_of_an_old_episode_and_bad_payloads_are_counted(node) -> None:
    node.on_task(String(data=TASK))
    node.on_task(String(data=TASK))  # same text: still a new episode
    plan(node, 0, 0, "End")
    node.on_plan_info(PlanInfo(episode=0, step=0, plan="x" * 5000))  # over the text limit
    node.on_observation(String(data=""))
    assert node.episode == 1
    assert node.health.dropped["stale_plan"] == 1
    assert node.health.rejected["/deder/plan_info"] == 1 and node.health.rejected["/deder/observation"] == 1


def test_kg_payload_names_the_whole_graph_and_the_plan_that_changed_nothing(node) -> None:
    """``entities`` holds every object of the KG seen so far, retrieved this step or not;
    ``avoid`` holds a_{t-1} exactly when it changed nothing (the same observation came back)."""
    node.on_task(String(data=TASK))
    node.on_observation(String(data=OBS0))
    node.on_observation(String(data=OBS1))
    plan(node, 0, 0, "GotoLocation CounterTop")
    node.on_observation(String(data=OBS1))
    plan(node, 0, 1, "GotoLocation CounterTop")
    steps = {k.step: k for k in node.sent}
    assert set(steps) == {0, 1, 2}
    assert {"Fridge", "CounterTop"} <= set(steps[0].entities) and "Apple" in steps[1].entities
    assert steps[0].avoid == [] and steps[1].avoid == []
    assert steps[2].avoid == ["GotoLocation CounterTop"]


HUMAN = "Put a cold apple in the fridge."
# Φ_R's rationale set for the first step (goal, state, plan history, sub-goal, return-to-go, target, next action):
# its goal says hot where the instruction says cold.
FIRST = ["put a hot apple in fridge", "Agent At Room", "none", "find apple", "none", "apple", "GotoLocation CounterTop"]
GOAL = "put a cool apple in fridge"


def test_the_first_plan_reads_a_human_instruction_as_its_goal(node) -> None:
    """translate_goal (on by default): from the step after the first plan, the payloads carry the goal
    template the instruction reads as, the graph built so far is kept, and later plans change nothing."""
    from rclpy.parameter import Parameter

    node.on_task(String(data=HUMAN))
    node.on_observation(String(data=OBS0.replace(TASK, HUMAN)))
    node.on_observation(String(data=OBS1))
    plan(node, 0, 0, "GotoLocation CounterTop", FIRST)
    node.on_observation(String(data=OBS2))
    plan(node, 0, 1, "PickupObject Apple CounterTop", ["put a apple in countertop", *FIRST[1:]])
    assert [(k.step, k.task) for k in node.sent] == [(0, HUMAN), (1, GOAL), (2, GOAL)]
    assert ("Agent", "Task", GOAL) in node.sent[1].triples and "Fridge" in node.sent[2].entities
    assert node.health.extra["goal"] == GOAL
    node.on_task(String(data=TASK))  # a templated task is its own goal
    node.on_observation(String(data=OBS0))
    plan(node, 1, 0, "GotoLocation CounterTop", FIRST)
    node.on_observation(String(data=OBS1))
    assert node.sent[-1].task == TASK and "goal" not in node.health.extra
    node.set_parameters([Parameter("translate_goal", value=False)])
    node.on_task(String(data=HUMAN))
    node.on_observation(String(data=OBS0.replace(TASK, HUMAN)))
    plan(node, 2, 0, "GotoLocation CounterTop", FIRST)
    node.on_observation(String(data=OBS1))
    assert [k.task for k in node.sent[-2:]] == [HUMAN, HUMAN]  # off: the instruction throughout


LAMP_HUMAN = "Look at the clock under the lamp."
LAMP_FIRST = ["look at alarmclock under the floorlamp", "Agent At Room", "none", "find alarmclock", "none",
              "alarmclock", "GotoLocation Desk"]


def test_a_lamp_the_instruction_leaves_open_is_the_one_the_room_has(node) -> None:
    """The first plan reads "the lamp" as Φ_R's FloorLamp; once the graph has seen a DeskLamp (and no
    FloorLamp), the payloads carry the goal with the DeskLamp (EpisodeKG.observe), as the in-process
    policy does."""
    room = "You are in the middle of a room. Looking quickly around you, you see a desk 1, and a bed 1.\n\n"
    node.on_task(String(data=LAMP_HUMAN))
    node.on_observation(String(data=f"{room}Your task is to: {LAMP_HUMAN}"))
    plan(node, 0, 0, "GotoLocation Desk", LAMP_FIRST)
    node.on_observation(String(data="You arrive at loc 14. On the desk 1, you see a alarmclock 2, and a desklamp 1."))
    plan(node, 0, 1, "PickupObject AlarmClock Desk", LAMP_FIRST)
    node.on_observation(String(data="You pick up the alarmclock 2 from the desk 1."))
    assert [k.task for k in node.sent] == [LAMP_HUMAN, *["look at alarmclock under the desklamp"] * 2]
    assert "ToggleObject DeskLamp" in node.sent[-1].afford
    assert node.health.extra["goal"] == "look at alarmclock under the desklamp"  # on /diagnostics
