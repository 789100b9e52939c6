"""The SR/GC harness: run a policy over tasks for several seeds; mean ± std over seeds, per task type.

SR: the fraction of episodes in which every goal condition held (the simulator's ``won``); GC: the mean
fraction of goal conditions met when the episode ends (ALFRED's goal-condition success). Policies come from
a registry: ``expert``, ``random``, or a checkpoint directory (helper D's DederPolicy, registered under
``checkpoint``); ``register_policy`` adds more.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Callable, Sequence
from pathlib import Path

from deder_msgs_py.rule_registry import GOAL_RULES
from deder_msgs_py.serving import DEFAULT_MAX_STEPS
from tqdm import tqdm

from deder_training.evaluation.episodes import EvalResult, play_jobs, summarize, write_report
from deder_training.evaluation.policies import PolicyFactory, expert_factory, random_factory
from deder_training.sim.task import Task

log = logging.getLogger(__name__)
_REGISTRY: dict[str, Callable[..., PolicyFactory]] = {}


def register_policy(name: str, builder: Callable[..., PolicyFactory]) -> None:
    """Register ``builder(spec, overrides) -> factory`` under ``name`` (``spec`` is the string the user gave,
    ``overrides`` the serving keys the command line set, or None)."""
    _REGISTRY[name] = builder


def registered(spec: str) -> bool:
    """Whether ``spec`` names a registered policy (``expert``, ``random``, ...) rather than a folder."""
    return spec in _REGISTRY and spec != "checkpoint"


def _checkpoint_builder(spec: str, overrides: dict | None = None) -> PolicyFactory:
    """A DederPolicy factory over the policy directory ``spec`` (deder_training.evaluation.policy_dir),
    served as its serving.json says, with ``overrides`` (serving keys; None values keep the file's)."""
    from deder_training.evaluation.policy_dir import goal_reader_of, served

    parts, serving, _ = served(spec, overrides)
    return checkpoint_factory(parts.reasoner_dir, parts.planner_dir, parts.kg_config, **serving.factory_kwargs(),
                              goal_reader=goal_reader_of(parts.root, serving))


def checkpoint_factory(reasoner_dir: Path, planner_dir: Path, kg_config=None, constrained: bool = False,
                       guard: bool | None = None, afford: bool = True, search_memory: bool = True,
                       translate_goal: bool = True, num_beams: int | None = None, goal_rules=GOAL_RULES,
                       seen_goal: bool = True, goal_reader=None) -> PolicyFactory:  # fmt: skip
    """A factory of DederPolicy episodes over saved Φ_R / Φ_P checkpoints (loaded once); ``constrained``
    restricts Φ_P's decoding to the plan grammar and the objects in the KG, and with ``afford`` to the
    plans the KG affords; ``guard`` turns Φ_P's no-progress guard on or off (None: the checkpoint's
    ``avoid_futile_repeat``), ``search_memory`` the guard's search memory (EpisodeKG's), ``translate_goal``
    a human instruction read as a templated goal (DederPolicy's), ``num_beams`` Φ_P's beams (None: the
    checkpoint's), ``goal_rules`` and ``seen_goal`` the other rules (deder_msgs_py.rule_registry),
    ``goal_reader`` the learned goal reader (None: the word rules)."""
    return checkpoints_factory({0: (reasoner_dir, planner_dir)}, kg_config, constrained, guard, afford=afford,
                               search_memory=search_memory, translate_goal=translate_goal, num_beams=num_beams,
                               goal_rules=goal_rules, seen_goal=seen_goal, goal_reader=goal_reader)


def _rules_only_builder(spec: str, overrides: dict | None = None) -> PolicyFactory:
    """``rules-only``: the rules with no model (evaluation.rules_only), the scored defaults' rules with
    ``overrides`` (``--rules``, a rule's own flag)."""
    from deder_msgs_py.serving import Serving

    from deder_training.evaluation.rules_only import RulesOnlyFactory

    return RulesOnlyFactory(Serving().overridden(overrides, spec)[0])


register_policy("expert", lambda spec, overrides=None: expert_factory)
register_policy("random", lambda spec, overrides=None: random_factory)
register_policy("rules-only", _rules_only_builder)
register_policy("checkpoint", _checkpoint_builder)


def make_policy_factory(spec: str, overrides: dict | None = None) -> PolicyFactory:
    """``expert``, ``random``, any registered name, or a DederPolicy directory, served as its serving.json
    says with ``overrides`` (deder_msgs_py.serving keys; None values keep the file's; policy directories
    only)."""
    if spec in _REGISTRY:
        return _REGISTRY[spec](spec, overrides)
    if Path(spec).is_dir():
        return _checkpoint_builder(spec, overrides)
    raise ValueError(f"unknown policy {spec!r}: expected one of {sorted(_REGISTRY)} or a checkpoint directory")


def job_units(tasks: Sequence[Task], seeds: Sequence[int], batch_size: int = 64) -> list[list[tuple[Task, int]]]:
    """Every ``(task, seed)`` job of an evaluation, seed-major, cut into the units of ``batch_size`` that
    are played together (the lockstep batches): what workers and shards share out."""
    jobs = [(task, seed) for seed in seeds for task in tasks]
    return [jobs[i : i + batch_size] for i in range(0, len(jobs), batch_size)]


def evaluate(policy_factory: PolicyFactory, tasks: Sequence[Task], seeds: Sequence[int] = (0, 1, 2),
             max_steps: int = DEFAULT_MAX_STEPS, desc: str = "eval", batch_size: int = 64,
             executor: str = "agent") -> EvalResult:
    """Run ``policy_factory(task, seed)`` on every task for every seed.

    A factory with an ``act_batch(policies, observations)`` attribute is played in lockstep, up to
    ``batch_size`` episodes at a time, so the learned policy answers them with one batched model call.
    ``executor`` grounds type-level plans (deder_msgs_py.serving.EXECUTORS: ``agent``, what a robot can do).
    """
    if not seeds:
        raise ValueError("evaluate: expected at least one seed, got none")
    units = job_units(tasks, seeds, batch_size)
    episodes = []
    with tqdm(total=sum(map(len, units)), desc=desc, unit="ep") as bar:
        for unit in units:
            episodes.extend(play_jobs(policy_factory, unit, max_steps, executor))
            bar.update(len(unit))
    return summarize(episodes, seeds, len(tasks))


def category_hash(tasks: Sequence[Task]) -> str:
    """sha256 of a category's tasks (the data identity written beside its results)."""
    from deder_training.data.task_io import task_to_dict

    payload = json.dumps([task_to_dict(t) for t in tasks], sort_keys=True).encode()
    return hashlib.sha256(payload).hexdigest()


def evaluate_categories(policy_factory: PolicyFactory | None, categories: dict[str, list[Task]],
                        out_dir: str | Path, seeds: Sequence[int] = (0, 1, 2), max_steps: int = DEFAULT_MAX_STEPS,
                        config: dict | None = None, workers: int = 1, shard: tuple[int, int] | None = None,
                        builder: Callable[[], PolicyFactory] | None = None, executor: str = "agent") -> dict:
    """Evaluate every category; print a table, write ``results.json`` and ``sr_gc.png`` into ``out_dir``.

    ``workers`` > 1 plays the lockstep units in that many processes, each building its policy with
    ``builder`` (a picklable callable); ``shard=(k, n)`` plays only the k-th of n shares of the units and
    writes ``shard-k-of-n.json`` instead, for ``deder eval merge`` (deder_training.evaluation.shards). Either
    way the results are those of one process, in the same order. ``executor`` grounds the plans
    (deder_msgs_py.serving.EXECUTORS); results.json's config records it.
    """
    from deder_training.evaluation import shards as eval_shards

    if not seeds:
        raise ValueError("evaluate: expected at least one seed, got none")
    report_config = {**(config or {}), "seeds": list(seeds), "max_steps": max_steps, "executor": executor}
    hashes = {name: category_hash(tasks) for name, tasks in categories.items()}
    plan = eval_shards.EvalPlan(report_config, hashes, {n: len(t) for n, t in categories.items()},
                                {name: job_units(tasks, seeds) for name, tasks in categories.items()})
    played = eval_shards.play(plan, policy_factory, max_steps, workers=workers, shard=shard, builder=builder,
                              executor=executor)
    if shard is not None:
        return eval_shards.write_shard(plan, played, shard, out_dir)
    return write_report(plan.config, hashes, {name: summarize(eps, seeds, plan.n_tasks[name])
                                              for name, eps in plan.episodes(played).items()}, out_dir)


def spread_subset(tasks: Sequence[Task], limit: int) -> list[Task]:
    """At most ``limit`` tasks spread evenly over ``tasks`` (all of them when ``limit`` <= 0)."""
    if limit <= 0 or len(tasks) <= limit:
        return list(tasks)
    return [tasks[i * len(tasks) // limit] for i in range(limit)]


def checkpoints_factory(checkpoints: dict[int, tuple[str | Path, str | Path]], kg_config=None,
                        constrained: bool = False, guard: bool | None = None, view=None,
                        afford: bool = True, search_memory: bool = True,
                        translate_goal: bool = True, num_beams: int | None = None, goal_rules=GOAL_RULES,
                        seen_goal: bool = True, goal_reader=None) -> PolicyFactory:  # fmt: skip
    """A DederFactory over ``{training seed: (Φ_R dir, Φ_P dir)}`` (see DederFactory for which pair an
    evaluation seed plays); ``guard``, ``afford`` and ``search_memory`` as in ``checkpoint_factory``; ``view``: what Φ_P is
    shown of each rationale set (rationale_views.RationaleView; None: all of it)."""
    from deder_planner_node.modeling_planner import PlanningPolicy
    from deder_reasoner_node.modeling_reasoner import ReasoningPolicy

    from deder_training.evaluation.deder_batch import DederFactory
    from deder_training.evaluation.deder_policy import deder_kg_factory

    models = {seed: (ReasoningPolicy.from_pretrained(r), PlanningPolicy.from_pretrained(p))
              for seed, (r, p) in checkpoints.items()}
    for _, planner in models.values():
        if guard is not None:
            planner.config.avoid_futile_repeat = guard
        if num_beams is not None:
            planner.config.num_beams = num_beams
    return DederFactory(models, deder_kg_factory(kg_config, search_memory, seen_goal), constrained=constrained,
                        view=view, afford=afford, translate_goal=translate_goal, goal_rules=goal_rules,
                        goal_reader=goal_reader)


def evaluate_checkpoints(checkpoints: dict[int, tuple[str | Path, str | Path]], categories_dir: str | Path,
                         out_dir: str | Path, serving, kg_config=None, limit: int = 0, workers: int = 1,
                         view=None, goal_reader=None) -> dict:
    """The pipeline's evaluation stage: ``{training seed: (Φ_R dir, Φ_P dir)}`` over the saved categories,
    served with ``serving`` (deder_msgs_py.serving.Serving: the decoding, guard, rules and step cap the
    exported policy folder records).

    SR and GC are reported as mean ± std over the training seeds (the paper's protocol); ``limit`` > 0
    evaluates at most that many tasks per category, spread evenly over it; ``workers`` processes play the
    episodes (the same results as one); ``view``: what Φ_P is shown of each rationale set (None: all of it);
    ``goal_reader``: the learned reader of human instructions (None: the word rules).
    """
    import functools

    from deder_training.data.categories import load_categories

    builder = functools.partial(checkpoints_factory, checkpoints, kg_config, view=view, goal_reader=goal_reader,
                                **serving.factory_kwargs())
    config = {"policy": "deder", "checkpoints": {s: [str(r), str(p)] for s, (r, p) in checkpoints.items()},
              "categories": str(categories_dir), "limit_per_category": limit, "constrained": serving.constrained,
              "serving": serving.to_dict()}
    if view is not None and not view.whole:  # results of the whole set keep the config they always had
        config["rationale_view"] = view.name
    if serving.constrained and not serving.afford:
        config["afford"] = False
    categories = {name: spread_subset(tasks, limit) for name, tasks in load_categories(categories_dir).items()}
    return evaluate_categories(builder() if workers == 1 else None, categories, out_dir, sorted(checkpoints),
                               serving.max_steps, config, workers=workers, builder=builder, executor=serving.executor)
