"""The agent executor (deder_training.sim.agent_executor.AgentExecutor) grounds type-level plans from what the
agent observed and the goal the agent holds, never from the environment's goal: two environments that
differ only in their goal, given the same plans, run the same commands; the oracle's commands differ."""

from __future__ import annotations

import dataclasses

import pytest

from deder_training.evaluation.harness import evaluate, make_policy_factory
from deder_training.sim.agent_executor import AgentExecutor, goal_from_text
from deder_training.sim.env import AlfredEnv
from deder_training.sim.lockstep import run_lockstep
from deder_training.sim.procgen import generate_tasks
from deder_training.sim.scenes import default_catalog
from deder_training.sim.task import Goal


def _other_goal(goal: Goal) -> Goal:
    """The same kind of goal over another object and receptacle (types the room may not even have)."""
    return dataclasses.replace(goal, object_target="Pencil" if goal.object_target != "Pencil" else "Pen",
                               parent_target="Sofa" if goal.parent_target != "Sofa" else "Bed")


def _expert_plans(task, executor: str) -> list[str]:
    plans: list[str] = []
    policy = make_policy_factory("expert")(task, 0)
    run_lockstep([(policy, task)], 40, on_step=lambda _i, _o, plan, _r: plans.append(plan), executor=executor)
    return plans


def _commands(task, plans: list[str], executor: str) -> list[tuple[str, str]]:
    """(command, observation) per plan, the plans replayed with no held goal but the task description's."""
    env = AlfredEnv(task, max_steps=len(plans) + 1, executor=executor)
    env.reset()
    return [(r.command, r.observation) for r in (env.step(p) for p in plans)]


TASKS = generate_tasks(28, seed=7)


def test_the_agent_executor_never_reads_the_environments_goal() -> None:
    differs = 0
    for task in TASKS:
        other = dataclasses.replace(task, goal=_other_goal(task.goal))  # same world, same description
        plans = _expert_plans(task, "agent")
        assert _commands(task, plans, "agent") == _commands(other, plans, "agent"), task.task_id
        differs += _commands(task, plans, "oracle") != _commands(other, plans, "oracle")
    assert differs > 0  # the oracle does read it: the check above could fail


def test_the_goal_the_agent_holds_steers_its_grounding() -> None:
    """Holding another goal (what a policy that read the instruction otherwise would hold) changes what a
    type-level GotoLocation picks, for some task: the executor does use the agent's goal."""
    changed = 0
    for task in TASKS:
        plans = _expert_plans(task, "agent")
        mine = _commands(task, plans, "agent")
        env = AlfredEnv(task, max_steps=len(plans) + 1)
        env.reset()
        env.hold_goal(_other_goal(task.goal))
        changed += [(r.command, r.observation) for r in (env.step(p) for p in plans)] != mine
    assert changed > 0


def test_goto_an_unseen_object_type_is_refused_by_the_agent_only() -> None:
    task = next(t for t in TASKS if t.task_type == "look_at_obj_in_light")
    lamp = task.goal.toggle_target
    agent, oracle = AlfredEnv(task, executor="agent"), AlfredEnv(task, executor="oracle")
    agent.reset(), oracle.reset()
    refused = agent.step(f"GotoLocation {lamp}")
    assert not refused.accepted and "seen" in refused.reason
    assert oracle.step(f"GotoLocation {lamp}").accepted  # the oracle goes "where one is"


def test_goal_from_text_reads_each_template_kind() -> None:
    catalog = default_catalog()
    assert goal_from_text("put a hot egg in countertop.", catalog) == Goal(
        "pick_heat_then_place_in_recep", "Egg", "CounterTop")
    assert goal_from_text("look at alarmclock under the desklamp", catalog) == Goal(
        "look_at_obj_in_light", "AlarmClock", toggle_target="DeskLamp")
    assert goal_from_text("put two sliced apple in fridge", catalog) == Goal(
        "pick_two_obj_and_place", "Apple", "Fridge", object_sliced=True)
    assert goal_from_text("put pencil in a mug and then put them in desk", catalog) == Goal(
        "pick_and_place_with_movable_recep", "Pencil", "Desk", mrecep_target="Mug")
    assert goal_from_text("bring me something warm to eat", catalog) is None
    assert goal_from_text("put a gizmo in sofa", catalog) is None  # not a type


def test_an_agent_executor_without_a_goal_still_grounds_by_memory() -> None:
    task = TASKS[0]
    env = AlfredEnv(task)
    env.reset()
    executor = AgentExecutor(env.state, default_catalog(), "free words that are no goal template")
    assert executor.goal is None
    first = executor.ground(f"GotoLocation {env.state.entities[env.state.receptacles[0]].type}")
    assert first.startswith("go to ")


@pytest.mark.parametrize("executor", ["agent", "oracle"])
def test_results_record_the_executor(tmp_path, executor: str) -> None:
    from deder_training.evaluation.harness import evaluate_categories

    report = evaluate_categories(make_policy_factory("expert"), {"seen": TASKS[:3]}, tmp_path, seeds=[0],
                                 max_steps=30, executor=executor)
    assert report["config"]["executor"] == executor
    assert report["results"]["seen"]["sr_mean"] == 100.0


def test_an_unknown_executor_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="executor"):
        AlfredEnv(TASKS[0], executor="psychic")
    with pytest.raises(ValueError, match="executor"):
        evaluate(make_policy_factory("expert"), TASKS[:1], seeds=[0], executor="psychic")
