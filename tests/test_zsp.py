"""ZSP over the embodied KG: an expert-scripted LM (its beam is the expert's next plan, its scores prefer
it) wins every procedural task through the translation to admissible plans, a best score under the cutoff
ends the episode and free text is translated by MiniLM (SmolLM2 plays the row in
test_compare_language_planners.py)."""

from __future__ import annotations

import functools

import pytest

from deder_training.compare import zsp
from deder_training.compare.incontext import ExampleBank, episodes_of, kg_plans, translate
from deder_training.data.expert_dataset import run_expert_episode, solvable_tasks
from deder_training.evaluation.harness import evaluate
from deder_training.sim.env import AlfredEnv


@functools.cache
def bank() -> ExampleBank:
    """The expert's episodes of 6 procedural tasks (not the ones played), as D_exp holds them."""
    tasks, _ = solvable_tasks(6, seed=11)
    return ExampleBank(episodes_of(row for t in tasks for row in run_expert_episode(t).rows))


def expert_plans(task) -> list[str]:
    """The expert's plans of ``task`` (the simulator is deterministic: the episode replays them)."""
    return [row["plan"] for row in run_expert_episode(task).rows]


class ExpertStepLM:
    """Generates the expert's plan of the step the ZSP prompt asks for (and ``End`` as a second beam);
    scores that plan 0 and every other -10."""

    def __init__(self, plans: list[str]) -> None:
        self.plans = plans

    def _wanted(self, prompt: str) -> str:
        assert prompt.count("Task: ") == zsp.N_EXAMPLES + 1 and prompt.endswith(":")
        step = int(prompt.rsplit("Step ", 1)[1].rstrip(":"))
        return self.plans[step - 1]

    def generate(self, prompt: str, max_new_tokens: int, num_beams: int, stop) -> list[str]:
        assert max_new_tokens == 40 and num_beams == 3 and stop == ("\n",)
        return [" " + self._wanted(prompt), " End"]

    def score(self, prompt: str, continuations) -> list[float]:
        return [0.0 if c == self._wanted(prompt) else -10.0 for c in continuations]


def test_the_expert_scripted_lm_solves_procedural_tasks() -> None:
    tasks, _ = solvable_tasks(8, seed=5)
    policies = {}

    def factory(task, seed):
        policies[task.task_id] = zsp.ZSPPolicy(ExpertStepLM(expert_plans(task)), bank())
        return policies[task.task_id]

    result = evaluate(factory, tasks, seeds=[0], max_steps=50)
    assert result.sr_mean == 100.0
    # The episode ends when the goal is met, before the expert's last plan, End.
    assert all(p.steps == expert_plans(t)[:-1] for t, p in zip(tasks, policies.values(), strict=True))
    assert sum(e.policy_errors for e in result.episodes) == 0


def test_a_best_score_under_the_cutoff_ends_the_episode() -> None:
    task = solvable_tasks(1, seed=5)[0][0]
    plan = expert_plans(task)[0]

    class Constant(ExpertStepLM):
        def __init__(self, logp: float) -> None:
            super().__init__([plan])
            self.logp = logp

        def score(self, prompt, continuations):
            return [self.logp for _ in continuations]

    for logp, issued in ((-1.0, "End"), (-0.5, plan)):  # 1 - 0.3 = 0.7 < 0.8 <= 1 - 0.15 = 0.85
        policy = zsp.ZSPPolicy(Constant(logp), bank())
        policy.reset(task.description)
        assert policy.act(AlfredEnv(task).reset()) == issued
        assert policy.last_scores[plan] == pytest.approx(1.0 + zsp.BETA * logp)


def test_free_text_is_translated_to_the_nearest_admissible_plan() -> None:
    plans = kg_plans(["Fridge", "Apple", "CounterTop", "Microwave", "Agent", "Room"])
    assert "GotoLocation Agent" not in plans and "End" in plans
    assert translate(" pickupobject apple  countertop.", plans, bank().encoder) == (
        "PickupObject Apple CounterTop",
        1.0,
    )
    plan, cosine = translate("heat the apple in the microwave", plans, bank().encoder)
    assert plan == "HeatObject Apple Microwave" and 0.5 < cosine < 1.0


def test_examples_are_the_most_similar_tasks() -> None:
    examples = bank().examples
    target = examples[3]
    nearest = bank().nearest(target.task, 4)
    assert nearest[0].task == target.task and len(nearest) == 4
    prompt = zsp.prompt_text(nearest, "put a mug in the fridge.", ["GotoLocation Fridge"])
    assert prompt.endswith("Task: put a mug in the fridge.\nStep 1: GotoLocation Fridge\nStep 2:")
    assert prompt.index(nearest[0].task) > prompt.index(nearest[1].task)  # most similar nearest the query
