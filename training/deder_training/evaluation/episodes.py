"""Playing episodes and what they come to: one ``EpisodeResult`` per episode (lockstep.run_lockstep plays
them, batched when the policy factory can), SR and GC as mean ± std over seeds per task type
(``summarize``), and the report (``write_report``: the table, ``results.json``, ``sr_gc.png``,
``episodes.jsonl``). Shared by the harness (``deder_training.evaluation.harness``) and its shards
(``deder_training.evaluation.shards``).
"""

from __future__ import annotations

import json
import statistics
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

from deder_training.evaluation.policies import PolicyFactory
from deder_training.sim.lockstep import run_lockstep
from deder_training.sim.task import TASK_TYPES, Task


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


def run_episode(policy, task: Task, seed: int, max_steps: int, executor: str = "agent") -> EpisodeResult:
    """Play one episode; a policy exception ends it as a failure (it is reported, never raised)."""
    return _play([(policy, task)], [seed], max_steps, None, executor)[0]


def _play(episodes: Sequence[tuple[object, Task]], seeds: Sequence[int], max_steps: int, act_batch,
          executor: str = "agent") -> list[EpisodeResult]:
    """Episodes through the one runner (lockstep.run_lockstep), each with the plans it issued."""
    plans: list[list[str]] = [[] for _ in episodes]
    played = run_lockstep(episodes, max_steps, act_batch, on_step=lambda i, _o, plan, _r: plans[i].append(plan),
                          executor=executor)
    out = []
    for (_, task), seed, (env, errors), issued in zip(episodes, seeds, played, plans, strict=True):
        met, total = env.goal_conditions()
        out.append(EpisodeResult(task.task_id, task.task_type, seed, env.won, met / total if total else 0.0,
                                 env.steps, errors, issued))
    return out


def _mean_std(values: list[float]) -> tuple[float, float]:
    return (statistics.fmean(values), statistics.pstdev(values)) if values else (0.0, 0.0)


def play_jobs(policy_factory: PolicyFactory, jobs: Sequence[tuple[Task, int]], max_steps: int,
              executor: str = "agent") -> list[EpisodeResult]:
    """Play ``(task, seed)`` jobs, in order: in lockstep (one batched model call per step) when the
    factory has ``act_batch``, else one after the other; ``executor`` grounds the plans
    (deder_msgs_py.serving.EXECUTORS)."""
    act_batch = getattr(policy_factory, "act_batch", None)
    if act_batch is None:
        return [run_episode(policy_factory(task, seed), task, seed, max_steps, executor) for task, seed in jobs]
    return _play([(policy_factory(t, s), t) for t, s in jobs], [s for _, s in jobs], max_steps, act_batch, executor)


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
