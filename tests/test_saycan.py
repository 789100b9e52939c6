"""SayCan over the embodied KG: the affordance never rules out the expert's plan (an expert-scripted LM
wins every episode the expert wins), it rules out what the KG says cannot work, and a real SmolLM2 plays
through the same code."""

from __future__ import annotations

import pytest
from deder_msgs_py.serving import Serving

from deder_training.compare.saycan import RuledSayCanPolicy, SayCanFactory, SayCanPolicy, affordable
from deder_training.data.expert_dataset import solvable_tasks
from deder_training.evaluation.harness import evaluate
from deder_training.evaluation.policies import ExpertPolicy
from deder_training.evaluation.rules_only import RulesOnlyFactory
from deder_training.sim.env import AlfredEnv


class ExpertScripted:
    """An LM that gives the expert's plan of this step log-probability 0 and every other plan -10."""

    def __init__(self) -> None:
        self.plan = ""

    def score(self, prompt: str, continuations):
        assert "Task:" in prompt and prompt.endswith("Next plan:")
        return [0.0 if c == self.plan else -10.0 for c in continuations]


class ScriptedSayCan:
    """SayCan whose LM is told the expert's plan for the observation both see."""

    def __init__(self, task) -> None:
        self.lm, self.expert = ExpertScripted(), ExpertPolicy(task.goal)
        self.saycan = SayCanPolicy(self.lm)
        self.missed: list[str] = []

    def reset(self, task_description: str) -> None:
        self.expert.reset(task_description)
        self.saycan.reset(task_description)

    def act(self, observation: str) -> str:
        self.lm.plan = self.expert.act(observation)
        plan = self.saycan.act(observation)
        if plan != self.lm.plan:
            self.missed.append(self.lm.plan)
        return plan


def test_the_expert_scripted_lm_picks_the_experts_plan_every_step() -> None:
    tasks, _ = solvable_tasks(12, seed=5)
    policies = {}

    def factory(task, seed):
        policies[task.task_id] = ScriptedSayCan(task)
        return policies[task.task_id]

    result = evaluate(factory, tasks, seeds=[0], max_steps=50)
    missed = {tid: p.missed for tid, p in policies.items() if p.missed}
    assert not missed, missed  # the affordance never pruned the plan the expert needed
    assert result.sr_mean == 100.0


def test_the_affordance_rules_out_what_the_kg_says_cannot_work() -> None:
    triples = [("Agent", "At", "CounterTop 1"), ("Apple 1", "On", "CounterTop 1"), ("Room", "Has", "Fridge 1"),
               ("Fridge 1", "Is", "Closed"), ("Room", "Has", "CounterTop 1")]
    plans = ["PickupObject Apple CounterTop", "PickupObject Apple Fridge", "PutObject Apple Fridge",
             "GotoLocation Fridge", "GotoLocation CounterTop", "OpenObject Fridge", "End"]
    assert affordable(plans, triples) == ["PickupObject Apple CounterTop", "GotoLocation Fridge", "End"]
    # what lies on another countertop is not at hand at this one
    two = [("Agent", "At", "CounterTop 1"), ("Apple 1", "On", "CounterTop 2"), ("DeskLamp 1", "On", "CounterTop 2"),
           ("Room", "Has", "CounterTop 1"), ("Room", "Has", "CounterTop 2")]
    assert affordable(["PickupObject Apple CounterTop", "ToggleObject DeskLamp", "GotoLocation CounterTop"], two) == [
        "GotoLocation CounterTop"]
    holding = [("Agent", "At", "Fridge 1"), ("Agent", "Holding", "Apple 1"), ("Fridge 1", "Is", "Closed")]
    assert affordable(["PickupObject Apple CounterTop", "CoolObject Apple Fridge", "OpenObject Fridge",
                       "PutObject Apple Fridge"], holding) == ["CoolObject Apple Fridge", "OpenObject Fridge"]
    # nothing goes into the fridge while it is shut (the simulator refuses it); once open, it does
    opened = [t if t[1] != "Is" else ("Fridge 1", "Is", "Open") for t in holding]
    assert affordable(["OpenObject Fridge", "PutObject Apple Fridge"], opened) == ["PutObject Apple Fridge"]


class Recording:
    """An LM that prefers the alphabetically last plan and records what it was asked to score."""

    def __init__(self) -> None:
        self.asked: list[list[str]] = []

    def score(self, prompt: str, continuations):
        self.asked.append(list(continuations))
        return [-float(sorted(continuations, reverse=True).index(c)) for c in continuations]


def test_saycan_with_the_rules_scores_only_what_the_rules_leave() -> None:
    tasks, _ = solvable_tasks(6, seed=5)
    lm = Recording()
    factory = SayCanFactory(lm, serving=Serving())  # every rule on
    policies = []

    def played(task, seed):
        policies.append(factory(task, seed))
        return policies[-1]

    result = evaluate(played, tasks, seeds=[0], max_steps=30)
    assert all(isinstance(p, RuledSayCanPolicy) for p in policies) and lm.asked
    assert isinstance(SayCanFactory(Recording())(tasks[0], 0), SayCanPolicy)  # without serving: the paper's
    # What it scores at each step is what rules-only chooses among on the same observations.
    task = tasks[0]
    saycan, rules = SayCanFactory(lm, serving=Serving())(task, 0), RulesOnlyFactory(Serving())(task, 0)
    env = AlfredEnv(task)
    observation = env.reset()
    saycan.reset(task.description)
    rules.reset(task.description)
    for _ in range(30):
        lm.asked.clear()
        options = rules.options(observation)
        rules.last_plan = plan = saycan.act(observation)
        assert plan in options and (plan == "End" or lm.asked == [options])
        step = env.step(plan)
        if step.done:
            break
        observation = step.observation
    for episode in result.episodes:
        assert episode.policy_errors == 0
    assert all("End" not in asked or len(asked) > 1 for asked in lm.asked)  # End is issued, not scored, once allowed
    assert result.sr_mean >= 50.0  # the rules leave little to get wrong on these tasks


@pytest.mark.slow
def test_smollm2_plays_saycan_through_the_same_code(smollm2_lm) -> None:
    policy = SayCanPolicy(smollm2_lm)
    tasks, _ = solvable_tasks(1, seed=5)
    result = evaluate(lambda task, seed: policy, tasks, seeds=[0], max_steps=4)
    episode = result.episodes[0]
    assert episode.policy_errors == 0 and 1 <= len(episode.plans) <= 4
    assert policy.last_scores and all(score <= 0.0 for score in policy.last_scores.values())
    assert policy.last_plan == max(policy.last_scores, key=policy.last_scores.get)
