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

from deder_training.lockstep import run_lockstep
from deder_training.policies import PolicyFactory, expert_factory, random_factory
from deder_training.sim.env import AlfredEnv
from deder_training.sim.task import TASK_TYPES, Task

log = logging.getLogger(__name__)
_REGISTRY: dict[str, Callable[[str], PolicyFactory]] = {}


def register_policy(name: str, builder: Callable[[str], PolicyFactory]) -> None:
    """Register ``builder(spec) -> factory`` under ``name`` (``spec`` is the string the user gave)."""
    _REGISTRY[name] = builder


def _checkpoint_builder(spec: str, constrained: bool = False, guard: bool | None = None) -> PolicyFactory:
    """A DederPolicy factory from ``spec``: a folder with ``reasoner/`` and ``planner/`` checkpoints."""
    root = Path(spec)
    dirs = {}
    for part in ("reasoner", "planner"):
        found = [d for d in (root / part / "final", root / part) if (d / "config.json").exists()]
        if not found:
            raise FileNotFoundError(f"{root}: no {part} checkpoint (looked for {part}/final/ and {part}/ "
                                    "with config.json); train one with `deder pipeline`")
        dirs[part] = found[0]
    kg_config = None
    if (root / "kg_config.json").is_file():  # an exported policy: serve it with the KG it was trained on
        from deder_kg_node.graph import KGConfig

        kg_config = KGConfig.from_json_file(root / "kg_config.json")
    return checkpoint_factory(dirs["reasoner"], dirs["planner"], kg_config, constrained, guard)


def checkpoint_factory(reasoner_dir: Path, planner_dir: Path, kg_config=None, constrained: bool = False,
                       guard: bool | None = None) -> PolicyFactory:  # fmt: skip
    """A factory of DederPolicy episodes over saved Φ_R / Φ_P checkpoints (loaded once); ``constrained``
    restricts Φ_P's decoding to the plan grammar and the objects in the KG; ``guard`` turns Φ_P's
    no-progress guard on or off (None: the checkpoint's ``avoid_futile_repeat``)."""
    from deder_planner_node.modeling_planner import PlanningPolicy
    from deder_reasoner_node.modeling_reasoner import ReasoningPolicy
    from deder_training.deder_batch import DederFactory
    from deder_training.deder_policy import deder_kg_factory

    reasoner = ReasoningPolicy.from_pretrained(reasoner_dir)
    planner = PlanningPolicy.from_pretrained(planner_dir)
    if guard is not None:
        planner.config.avoid_futile_repeat = guard
    return DederFactory({0: (reasoner, planner)}, deder_kg_factory(kg_config), constrained=constrained)


register_policy("expert", lambda spec: expert_factory)
register_policy("random", lambda spec: random_factory)
register_policy("checkpoint", _checkpoint_builder)


def make_policy_factory(spec: str, constrained: bool = False, guard: bool | None = None) -> PolicyFactory:
    """``expert``, ``random``, any registered name, or a checkpoint directory (``constrained``: Φ_P's
    decoding limited to the plan grammar and the KG's objects; ``guard``: Φ_P's no-progress guard on or
    off, None for the checkpoint's setting; checkpoints only)."""
    if spec in _REGISTRY:
        return _REGISTRY[spec](spec)
    if Path(spec).is_dir():
        return _checkpoint_builder(spec, constrained, guard)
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
    env = AlfredEnv(task, max_steps=max_steps)
    observation = env.reset()
    policy.reset(task.description)
    wants = getattr(policy, "wants_admissible", False)
    result, errors = None, 0
    while True:
        try:
            plan = policy.act(observation, admissible=env.admissible_plans()) if wants else policy.act(observation)
        except Exception as exc:  # noqa: BLE001 - a broken policy must not abort a whole evaluation
            if errors == 0:
                log.warning("policy raised on %s: %s: %s (counted; the step is a rejected plan)",
                            task.task_id, type(exc).__name__, exc)
            errors += 1
            plan = f"<policy error: {type(exc).__name__}>"
        result = env.step(plan)
        observation = result.observation
        if result.done:
            break
    met, total = result.goal_conditions
    return EpisodeResult(task.task_id, task.task_type, seed, result.won, met / total if total else 0.0, env.steps,
                         errors)


def _mean_std(values: list[float]) -> tuple[float, float]:
    return (statistics.fmean(values), statistics.pstdev(values)) if values else (0.0, 0.0)


def evaluate(policy_factory: PolicyFactory, tasks: Sequence[Task], seeds: Sequence[int] = (0, 1, 2),
             max_steps: int = 50, desc: str = "eval", batch_size: int = 64) -> EvalResult:
    """Run ``policy_factory(task, seed)`` on every task for every seed.

    A factory with an ``act_batch(policies, observations)`` attribute is played in lockstep, up to
    ``batch_size`` episodes at a time, so the learned policy answers them with one batched model call.
    """
    if not seeds:
        raise ValueError("evaluate: expected at least one seed, got none")
    jobs = [(task, seed) for seed in seeds for task in tasks]
    act_batch = getattr(policy_factory, "act_batch", None)
    episodes = []
    with tqdm(total=len(jobs), desc=desc, unit="ep") as bar:
        if act_batch is None:
            for task, seed in jobs:
                episodes.append(run_episode(policy_factory(task, seed), task, seed, max_steps))
                bar.update()
        else:
            for start in range(0, len(jobs), batch_size):
                chunk = jobs[start:start + batch_size]
                played = run_lockstep([(policy_factory(t, s), t) for t, s in chunk], max_steps, act_batch)
                for (task, seed), (env, errors) in zip(chunk, played, strict=True):
                    met, total = env.goal_conditions()
                    episodes.append(EpisodeResult(task.task_id, task.task_type, seed, env.won,
                                                  met / total if total else 0.0, env.steps, errors))
                bar.update(len(chunk))

    def rates(eps: list[EpisodeResult]) -> tuple[list[float], list[float]]:
        sr = [100 * statistics.fmean([e.won for e in eps if e.seed == s] or [0]) for s in seeds]
        gc = [100 * statistics.fmean([e.gc for e in eps if e.seed == s] or [0]) for s in seeds]
        return sr, gc

    sr, gc = rates(episodes)
    per_type = {}
    for t in TASK_TYPES:
        eps = [e for e in episodes if e.task_type == t]
        if eps:
            t_sr, t_gc = rates(eps)
            per_type[t] = {"sr_mean": _mean_std(t_sr)[0], "sr_std": _mean_std(t_sr)[1], "gc_mean": _mean_std(t_gc)[0],
                           "gc_std": _mean_std(t_gc)[1], "n_tasks": len(eps) // len(seeds)}
    return EvalResult(*_mean_std(sr), *_mean_std(gc), per_type, list(seeds), len(tasks), episodes)


def evaluate_categories(policy_factory: PolicyFactory, categories: dict[str, list[Task]], out_dir: str | Path,
                        seeds: Sequence[int] = (0, 1, 2), max_steps: int = 50, config: dict | None = None) -> dict:
    """Evaluate every category; print a table, write ``results.json`` and ``sr_gc.png`` into ``out_dir``."""
    from deder_training.plots import plot_categories
    from deder_training.task_io import task_to_dict

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results, hashes = {}, {}
    for name, tasks in categories.items():
        res = evaluate(policy_factory, tasks, seeds, max_steps, desc=name)
        results[name] = res.summary()
        payload = json.dumps([task_to_dict(t) for t in tasks], sort_keys=True).encode()
        hashes[name] = hashlib.sha256(payload).hexdigest()
        print(f"{name:>20}: SR {res.sr_mean:5.1f} ± {res.sr_std:4.1f}   GC {res.gc_mean:5.1f} ± {res.gc_std:4.1f}"
              f"   ({res.n_tasks} tasks x {len(seeds)} seeds)")
        for ttype, v in res.per_type.items():
            print(f"{'':>22}{ttype:<34} SR {v['sr_mean']:5.1f} ± {v['sr_std']:4.1f}   GC {v['gc_mean']:5.1f}"
                  f" ± {v['gc_std']:4.1f}   ({v['n_tasks']})")
    report = {"config": {**(config or {}), "seeds": list(seeds), "max_steps": max_steps},
              "data_sha256": hashes, "results": results}
    (out / "results.json").write_text(json.dumps(report, indent=2) + "\n")
    plot_categories(results, out / "sr_gc.png", title=str((config or {}).get("policy", "")))
    return report


def spread_subset(tasks: Sequence[Task], limit: int) -> list[Task]:
    """At most ``limit`` tasks spread evenly over ``tasks`` (all of them when ``limit`` <= 0)."""
    if limit <= 0 or len(tasks) <= limit:
        return list(tasks)
    return [tasks[i * len(tasks) // limit] for i in range(limit)]


def evaluate_checkpoints(checkpoints: dict[int, tuple[str | Path, str | Path]], categories_dir: str | Path,
                         out_dir: str | Path, max_steps: int = 50, kg_config=None, limit: int = 0,
                         constrained: bool = False) -> dict:
    """The pipeline's evaluation stage: ``{training seed: (Φ_R dir, Φ_P dir)}`` over the saved categories.

    SR and GC are reported as mean ± std over the training seeds (the paper's protocol); ``limit`` > 0
    evaluates at most that many tasks per category, spread evenly over it; ``constrained`` restricts
    Φ_P's decoding to the plan grammar and the objects in the KG.
    """
    from deder_planner_node.modeling_planner import PlanningPolicy
    from deder_reasoner_node.modeling_reasoner import ReasoningPolicy

    from deder_training.categories import load_categories
    from deder_training.deder_batch import DederFactory
    from deder_training.deder_policy import deder_kg_factory

    models = {seed: (ReasoningPolicy.from_pretrained(r), PlanningPolicy.from_pretrained(p))
              for seed, (r, p) in checkpoints.items()}
    factory = DederFactory(models, deder_kg_factory(kg_config), constrained=constrained)
    config = {"policy": "deder", "checkpoints": {s: [str(r), str(p)] for s, (r, p) in checkpoints.items()},
              "categories": str(categories_dir), "limit_per_category": limit, "constrained": constrained}
    categories = {name: spread_subset(tasks, limit) for name, tasks in load_categories(categories_dir).items()}
    return evaluate_categories(factory, categories, out_dir, sorted(checkpoints), max_steps, config)
