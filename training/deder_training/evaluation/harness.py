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
import statistics
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

from tqdm import tqdm

from deder_training.evaluation.policies import PolicyFactory, expert_factory, random_factory
from deder_training.sim.lockstep import run_lockstep
from deder_training.sim.task import TASK_TYPES, Task

log = logging.getLogger(__name__)
_REGISTRY: dict[str, Callable[[str], PolicyFactory]] = {}


def register_policy(name: str, builder: Callable[[str], PolicyFactory]) -> None:
    """Register ``builder(spec) -> factory`` under ``name`` (``spec`` is the string the user gave)."""
    _REGISTRY[name] = builder


def registered(spec: str) -> bool:
    """Whether ``spec`` names a registered policy (``expert``, ``random``, ...) rather than a folder."""
    return spec in _REGISTRY and spec != "checkpoint"


def _checkpoint_builder(spec: str, overrides: dict | None = None) -> PolicyFactory:
    """A DederPolicy factory over the policy directory ``spec`` (deder_training.evaluation.policy_dir),
    served as its serving.json says, with ``overrides`` (serving keys; None values keep the file's)."""
    from deder_training.evaluation.policy_dir import served

    parts, serving, _ = served(spec, overrides)
    return checkpoint_factory(parts.reasoner_dir, parts.planner_dir, parts.kg_config, **serving.factory_kwargs())


def checkpoint_factory(reasoner_dir: Path, planner_dir: Path, kg_config=None, constrained: bool = False,
                       guard: bool | None = None, afford: bool = True, search_memory: bool = True,
                       translate_goal: bool = True, num_beams: int | None = None) -> PolicyFactory:  # fmt: skip
    """A factory of DederPolicy episodes over saved Φ_R / Φ_P checkpoints (loaded once); ``constrained``
    restricts Φ_P's decoding to the plan grammar and the objects in the KG, and with ``afford`` to the
    plans the KG affords; ``guard`` turns Φ_P's no-progress guard on or off (None: the checkpoint's
    ``avoid_futile_repeat``), ``search_memory`` the guard's search memory (EpisodeKG's), ``translate_goal``
    a human instruction read as a templated goal (DederPolicy's), ``num_beams`` Φ_P's beams (None: the
    checkpoint's)."""
    return checkpoints_factory({0: (reasoner_dir, planner_dir)}, kg_config, constrained, guard, afford=afford,
                               search_memory=search_memory, translate_goal=translate_goal, num_beams=num_beams)


register_policy("expert", lambda spec: expert_factory)
register_policy("random", lambda spec: random_factory)
register_policy("checkpoint", _checkpoint_builder)


def make_policy_factory(spec: str, overrides: dict | None = None) -> PolicyFactory:
    """``expert``, ``random``, any registered name, or a DederPolicy directory, served as its serving.json
    says with ``overrides`` (deder_msgs_py.serving keys; None values keep the file's; policy directories
    only)."""
    if spec in _REGISTRY:
        return _REGISTRY[spec](spec)
    if Path(spec).is_dir():
        return _checkpoint_builder(spec, overrides)
    raise ValueError(f"unknown policy {spec!r}: expected one of {sorted(_REGISTRY)} or a checkpoint directory")


@dataclass
class EpisodeResult:
    """One episode's outcome."""

    task_id: str
    task_type: str
    seed: int
    won: bool
    gc: float
    steps: int
    policy_errors: int = 0  # act() calls that raised (each sent as a rejected plan)
    plans: list[str] = field(default_factory=list)  # the plans issued, in order (episodes.jsonl)


@dataclass
class EvalResult:
    """SR and GC (percent) as mean ± std over seeds, overall and per task type."""

    sr_mean: float
    sr_std: float
    gc_mean: float
    gc_std: float
    per_type: dict[str, dict[str, float]]
    seeds: list[int]
    n_tasks: int
    episodes: list[EpisodeResult] = field(default_factory=list, repr=False)

    def summary(self) -> dict:
        """A JSON-ready dict without the per-episode list."""
        data = asdict(self)
        data.pop("episodes")
        data["mean_steps_won"] = statistics.fmean([e.steps for e in self.episodes if e.won] or [0])
        data["policy_errors"] = sum(e.policy_errors for e in self.episodes)
        return data


def run_episode(policy, task: Task, seed: int, max_steps: int) -> EpisodeResult:
    """Play one episode; a policy exception ends it as a failure (it is reported, never raised)."""
    return _play([(policy, task)], [seed], max_steps, None)[0]


def _play(episodes: Sequence[tuple[object, Task]], seeds: Sequence[int], max_steps: int, act_batch) -> list[EpisodeResult]:
    """Episodes through the one runner (lockstep.run_lockstep), each with the plans it issued."""
    plans: list[list[str]] = [[] for _ in episodes]
    played = run_lockstep(episodes, max_steps, act_batch, on_step=lambda i, _o, plan, _r: plans[i].append(plan))
    out = []
    for (_, task), seed, (env, errors), issued in zip(episodes, seeds, played, plans, strict=True):
        met, total = env.goal_conditions()
        out.append(EpisodeResult(task.task_id, task.task_type, seed, env.won, met / total if total else 0.0,
                                 env.steps, errors, issued))
    return out


def _mean_std(values: list[float]) -> tuple[float, float]:
    return (statistics.fmean(values), statistics.pstdev(values)) if values else (0.0, 0.0)


def play_jobs(policy_factory: PolicyFactory, jobs: Sequence[tuple[Task, int]], max_steps: int) -> list[EpisodeResult]:
    """Play ``(task, seed)`` jobs, in order: in lockstep (one batched model call per step) when the
    factory has ``act_batch``, else one after the other."""
    act_batch = getattr(policy_factory, "act_batch", None)
    if act_batch is None:
        return [run_episode(policy_factory(task, seed), task, seed, max_steps) for task, seed in jobs]
    return _play([(policy_factory(t, s), t) for t, s in jobs], [s for _, s in jobs], max_steps, act_batch)


def job_units(tasks: Sequence[Task], seeds: Sequence[int], batch_size: int = 64) -> list[list[tuple[Task, int]]]:
    """Every ``(task, seed)`` job of an evaluation, seed-major, cut into the units of ``batch_size`` that
    are played together (the lockstep batches): what workers and shards share out."""
    jobs = [(task, seed) for seed in seeds for task in tasks]
    return [jobs[i : i + batch_size] for i in range(0, len(jobs), batch_size)]


def summarize(episodes: Sequence[EpisodeResult], seeds: Sequence[int], n_tasks: int) -> EvalResult:
    """SR and GC (mean ± std over seeds), overall and per task type, of the played episodes."""

    def rates(eps: list[EpisodeResult]) -> tuple[list[float], list[float]]:
        sr = [100 * statistics.fmean([e.won for e in eps if e.seed == s] or [0]) for s in seeds]
        gc = [100 * statistics.fmean([e.gc for e in eps if e.seed == s] or [0]) for s in seeds]
        return sr, gc

    sr, gc = rates(list(episodes))
    per_type = {}
    for t in TASK_TYPES:
        eps = [e for e in episodes if e.task_type == t]
        if eps:
            t_sr, t_gc = rates(eps)
            per_type[t] = {"sr_mean": _mean_std(t_sr)[0], "sr_std": _mean_std(t_sr)[1], "gc_mean": _mean_std(t_gc)[0],
                           "gc_std": _mean_std(t_gc)[1], "n_tasks": len(eps) // len(seeds)}
    return EvalResult(*_mean_std(sr), *_mean_std(gc), per_type, list(seeds), n_tasks, list(episodes))


def evaluate(policy_factory: PolicyFactory, tasks: Sequence[Task], seeds: Sequence[int] = (0, 1, 2),
             max_steps: int = 50, desc: str = "eval", batch_size: int = 64) -> EvalResult:
    """Run ``policy_factory(task, seed)`` on every task for every seed.

    A factory with an ``act_batch(policies, observations)`` attribute is played in lockstep, up to
    ``batch_size`` episodes at a time, so the learned policy answers them with one batched model call.
    """
    if not seeds:
        raise ValueError("evaluate: expected at least one seed, got none")
    units = job_units(tasks, seeds, batch_size)
    episodes = []
    with tqdm(total=sum(map(len, units)), desc=desc, unit="ep") as bar:
        for unit in units:
            episodes.extend(play_jobs(policy_factory, unit, max_steps))
            bar.update(len(unit))
    return summarize(episodes, seeds, len(tasks))


def category_hash(tasks: Sequence[Task]) -> str:
    """sha256 of a category's tasks (the data identity written beside its results)."""
    from deder_training.data.task_io import task_to_dict

    payload = json.dumps([task_to_dict(t) for t in tasks], sort_keys=True).encode()
    return hashlib.sha256(payload).hexdigest()


def evaluate_categories(policy_factory: PolicyFactory | None, categories: dict[str, list[Task]],
                        out_dir: str | Path, seeds: Sequence[int] = (0, 1, 2), max_steps: int = 50,
                        config: dict | None = None, workers: int = 1, shard: tuple[int, int] | None = None,
                        builder: Callable[[], PolicyFactory] | None = None) -> dict:
    """Evaluate every category; print a table, write ``results.json`` and ``sr_gc.png`` into ``out_dir``.

    ``workers`` > 1 plays the lockstep units in that many processes, each building its policy with
    ``builder`` (a picklable callable); ``shard=(k, n)`` plays only the k-th of n shares of the units and
    writes ``shard-k-of-n.json`` instead, for ``deder eval merge`` (deder_training.evaluation.shards). Either
    way the results are those of one process, in the same order.
    """
    from deder_training.evaluation import shards as eval_shards

    if not seeds:
        raise ValueError("evaluate: expected at least one seed, got none")
    report_config = {**(config or {}), "seeds": list(seeds), "max_steps": max_steps}
    hashes = {name: category_hash(tasks) for name, tasks in categories.items()}
    plan = eval_shards.EvalPlan(report_config, hashes, {n: len(t) for n, t in categories.items()},
                                {name: job_units(tasks, seeds) for name, tasks in categories.items()})
    played = eval_shards.play(plan, policy_factory, max_steps, workers=workers, shard=shard, builder=builder)
    if shard is not None:
        return eval_shards.write_shard(plan, played, shard, out_dir)
    return write_report(plan.config, hashes, {name: summarize(eps, seeds, plan.n_tasks[name])
                                              for name, eps in plan.episodes(played).items()}, out_dir)


def write_report(config: dict, hashes: dict[str, str], results: dict[str, EvalResult], out_dir: str | Path) -> dict:
    """Print the SR/GC table of ``results``; write ``results.json``, ``sr_gc.png`` and ``episodes.jsonl``
    (one line per episode: category, task, seed, outcome, the plans issued) into ``out_dir``."""
    from deder_training.evaluation.plots import plot_categories

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summaries = {}
    for name, res in results.items():
        summaries[name] = res.summary()
        print(f"{name:>20}: SR {res.sr_mean:5.1f} ± {res.sr_std:4.1f}   GC {res.gc_mean:5.1f} ± {res.gc_std:4.1f}"
              f"   ({res.n_tasks} tasks x {len(res.seeds)} seeds)")
        for ttype, v in res.per_type.items():
            print(f"{'':>22}{ttype:<34} SR {v['sr_mean']:5.1f} ± {v['sr_std']:4.1f}   GC {v['gc_mean']:5.1f}"
                  f" ± {v['gc_std']:4.1f}   ({v['n_tasks']})")
    report = {"config": config, "data_sha256": hashes, "results": summaries}
    (out / "results.json").write_text(json.dumps(report, indent=2) + "\n")
    with open(out / "episodes.jsonl", "w") as lines:
        for name, res in results.items():
            for episode in res.episodes:
                lines.write(json.dumps({"category": name, **asdict(episode)}) + "\n")
    plot_categories(summaries, out / "sr_gc.png", title=str(config.get("policy", "")))
    return report


def spread_subset(tasks: Sequence[Task], limit: int) -> list[Task]:
    """At most ``limit`` tasks spread evenly over ``tasks`` (all of them when ``limit`` <= 0)."""
    if limit <= 0 or len(tasks) <= limit:
        return list(tasks)
    return [tasks[i * len(tasks) // limit] for i in range(limit)]


def checkpoints_factory(checkpoints: dict[int, tuple[str | Path, str | Path]], kg_config=None,
                        constrained: bool = False, guard: bool | None = None, view=None,
                        afford: bool = True, search_memory: bool = True,
                        translate_goal: bool = True, num_beams: int | None = None) -> PolicyFactory:  # fmt: skip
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
    return DederFactory(models, deder_kg_factory(kg_config, search_memory), constrained=constrained, view=view,
                        afford=afford, translate_goal=translate_goal)


def evaluate_checkpoints(checkpoints: dict[int, tuple[str | Path, str | Path]], categories_dir: str | Path,
                         out_dir: str | Path, serving, kg_config=None, limit: int = 0, workers: int = 1,
                         view=None) -> dict:
    """The pipeline's evaluation stage: ``{training seed: (Φ_R dir, Φ_P dir)}`` over the saved categories,
    served with ``serving`` (deder_msgs_py.serving.Serving: the decoding, guard, rules and step cap the
    exported policy folder records).

    SR and GC are reported as mean ± std over the training seeds (the paper's protocol); ``limit`` > 0
    evaluates at most that many tasks per category, spread evenly over it; ``workers`` processes play the
    episodes (the same results as one); ``view``: what Φ_P is shown of each rationale set (None: all of it).
    """
    import functools

    from deder_training.data.categories import load_categories

    builder = functools.partial(checkpoints_factory, checkpoints, kg_config, view=view, **serving.factory_kwargs())
    config = {"policy": "deder", "checkpoints": {s: [str(r), str(p)] for s, (r, p) in checkpoints.items()},
              "categories": str(categories_dir), "limit_per_category": limit, "constrained": serving.constrained,
              "serving": serving.to_dict()}
    if view is not None and not view.whole:  # results of the whole set keep the config they always had
        config["rationale_view"] = view.name
    if serving.constrained and not serving.afford:
        config["afford"] = False
    categories = {name: spread_subset(tasks, limit) for name, tasks in load_categories(categories_dir).items()}
    return evaluate_categories(builder() if workers == 1 else None, categories, out_dir, sorted(checkpoints),
                               serving.max_steps, config, workers=workers, builder=builder)
