"""The batch-capable factory of DederPolicy episodes the evaluation harness plays in lockstep (the batched
step itself is ``deder_policy.act_batch``, which ``DederPolicy.act`` is a batch of one of)."""

from __future__ import annotations

from deder_msgs_py.rule_registry import GOAL_RULES

from deder_training.evaluation.deder_policy import DederPolicy, act_batch


class DederFactory:
    """A policy factory ``(task, seed) -> DederPolicy``, batch-capable for the harness.

    ``models`` maps a training seed to its (Φ_R, Φ_P) pair, so evaluating over seeds means over
    independently trained policies, as the paper reports; with one pair it serves every seed.
    """

    def __init__(self, models: dict[int, tuple], kg_factory, constrained: bool = False, view=None,
                 afford: bool = True, translate_goal: bool = True, goal_rules=GOAL_RULES,
                 goal_reader=None) -> None:
        if not models:
            raise ValueError("DederFactory: expected at least one (reasoner, planner) pair")
        self.models, self.kg_factory, self.constrained = dict(models), kg_factory, constrained
        self.view = view  # DederPolicy.view of every episode
        self.afford = afford  # DederPolicy.afford of every episode
        self.translate_goal = translate_goal  # DederPolicy.translate_goal of every episode
        self.goal_rules = frozenset(goal_rules)  # DederPolicy.goal_rules of every episode
        self.goal_reader = goal_reader  # DederPolicy.goal_reader of every episode (None: the word rules)

    def __call__(self, task, seed: int) -> DederPolicy:
        if seed in self.models:
            reasoner, planner = self.models[seed]
        elif len(self.models) == 1:
            reasoner, planner = next(iter(self.models.values()))
        else:
            raise KeyError(f"DederFactory: no policy trained with seed {seed}; have {sorted(self.models)}")
        return DederPolicy(reasoner, planner, self.kg_factory, self.constrained, self.view, self.afford,
                           self.translate_goal, self.goal_rules, self.goal_reader)

    act_batch = staticmethod(act_batch)
