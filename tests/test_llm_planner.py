"""LLM-Planner over the embodied KG: an expert-scripted LM (it writes the expert's whole remaining plan)
wins every procedural task with one plan per episode, a failed step makes it re-plan from the current
observation and a step cut off by the token limit is dropped (SmolLM2 plays the row in
test_compare_language_planners.py)."""

from __future__ import annotations

from test_zsp import bank, expert_plans

from deder_training.compare import llm_planner
from deder_training.compare.incontext import N_EXAMPLES
from deder_training.data.expert_dataset import solvable_tasks
from deder_training.evaluation.harness import evaluate


def _current(prompt: str) -> str:
    """The prompt's part for the task being played (after the examples)."""
    return prompt.rsplit("\n\n", 1)[1]


class ExpertPlanLM:
    """Writes the expert's plans after the ones the prompt lists as completed, comma separated; the first
    plan it writes may be ``first`` (a step that fails) instead."""

    def __init__(self, plans: list[str], first: str | None = None) -> None:
        self.plans, self.first, self.prompts = plans, first, []

    def generate(self, prompt: str, max_new_tokens: int, num_beams: int, stop) -> list[str]:
        assert max_new_tokens == 40 and num_beams == 3 and stop == ("\n",)
        assert prompt.startswith(llm_planner.INSTRUCTION) and prompt.count("Task description:") == N_EXAMPLES + 1
        now = _current(prompt)
        assert now.startswith("Task description:") and now.endswith("Next plans:") and "Observation: " in now
        self.prompts.append(prompt)
        done = now.split("Completed plans:")[1].split("\n")[0].strip()
        rest = self.plans[len(done.split(", ")) if done else 0 :]
        if self.first is not None and len(self.prompts) == 1:
            rest = [self.first, *rest]
        return [" " + ", ".join(rest), " End"]

    def score(self, prompt, continuations):
        raise AssertionError("LLM-Planner never scores")


def test_the_expert_scripted_lm_solves_procedural_tasks_with_one_plan_each() -> None:
    tasks, _ = solvable_tasks(8, seed=5)
    policies = {}

    def factory(task, seed):
        policies[task.task_id] = llm_planner.LLMPlannerPolicy(ExpertPlanLM(expert_plans(task)), bank())
        return policies[task.task_id]

    result = evaluate(factory, tasks, seeds=[0], max_steps=50)
    assert result.sr_mean == 100.0 and sum(e.policy_errors for e in result.episodes) == 0
    assert all(p.replans == 1 and p.failures == 0 for p in policies.values())
    assert [e.plans for e in result.episodes] == [expert_plans(t)[:-1] for t in tasks]


def test_a_failed_step_makes_it_replan_from_the_current_observation() -> None:
    task = solvable_tasks(1, seed=5)[0][0]
    # Picking a receptacle up from another, from the middle of the room: the simulator's "Nothing happens."
    lm = ExpertPlanLM(expert_plans(task), first="PickupObject Fridge CounterTop")
    policy = llm_planner.LLMPlannerPolicy(lm, bank())
    result = evaluate(lambda t, s: policy, [task], seeds=[0], max_steps=50)
    assert result.episodes[0].plans[0] == "PickupObject Fridge CounterTop"
    assert result.episodes[0].won and policy.failures == 1 and policy.replans == 2
    second = _current(lm.prompts[1])
    assert "Completed plans: \n" in second and "Observation: Nothing happens." in second


def test_a_step_cut_off_by_the_token_limit_is_dropped() -> None:
    plans = ["GotoLocation Fridge", "OpenObject Fridge", "End"]
    assert llm_planner.split_plan(" GotoLocation Fridge, OpenObject Fr", plans, complete=False) == [
        "GotoLocation Fridge"
    ]
    assert llm_planner.split_plan(" GotoLocation Fridge, open the fridge, End", plans, complete=True) == [
        "GotoLocation Fridge",
        "open the fridge",
        "End",
    ]
