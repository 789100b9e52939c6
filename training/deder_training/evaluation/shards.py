"""Evaluation spread over processes (``--workers N``) and over machines (``--shard K/N`` + ``deder eval merge``).

An evaluation is a fixed list of units: each category's ``(task, seed)`` jobs, seed-major, cut into the
lockstep batches of ``evaluation.job_units``. A unit is always played whole and alone, so its episodes do
not depend on who plays it; workers take units from a queue, shard K of N takes units K, K + N, ..., and
the episodes are put back in unit order before SR/GC are computed. Hence ``--workers 2``, four merged
shards and one process write the same ``results.json``.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

from tqdm import tqdm

from deder_training.evaluation.episodes import EpisodeResult, play_jobs, summarize, write_report
from deder_training.evaluation.policies import PolicyFactory
from deder_training.sim.task import Task

SHARD_FORMAT = "deder-eval-shard/1"
Unit = list[tuple[Task, int]]


@dataclass
class EvalPlan:
    """What one evaluation plays: the report's config, each category's task hash, size and units."""

    config: dict
    hashes: dict[str, str]
    n_tasks: dict[str, int]
    units: dict[str, list[Unit]]

    def flat(self) -> list[tuple[str, Unit]]:
        """Every unit of every category, in category then unit order: the numbering shards use."""
        return [(name, unit) for name, units in self.units.items() for unit in units]

    def identity(self) -> dict:
        """What every shard of one evaluation must agree on (checked by ``merge``)."""
        return {"config": self.config, "data_sha256": self.hashes, "n_tasks": self.n_tasks,
                "n_units": {name: len(units) for name, units in self.units.items()}}

    def episodes(self, played: dict[int, list[EpisodeResult]]) -> dict[str, list[EpisodeResult]]:
        """Each category's episodes in one process's order, from units numbered as in ``flat``."""
        out: dict[str, list[EpisodeResult]] = {name: [] for name in self.units}
        for index, (name, _) in enumerate(self.flat()):
            out[name].extend(played[index])
        return out


def parse_shard(text: str) -> tuple[int, int]:
    """``K/N`` (0 <= K < N) -> (K, N), else a ValueError saying what is expected."""
    k, sep, n = text.partition("/")
    try:
        shard = (int(k), int(n))
    except ValueError:
        shard = None
    if not sep or shard is None or not 0 <= shard[0] < shard[1]:
        raise ValueError(f"--shard expects K/N with 0 <= K < N (e.g. 0/4), got {text!r}")
    return shard


def play(plan: EvalPlan, factory: PolicyFactory | None, max_steps: int, workers: int = 1,
         shard: tuple[int, int] | None = None, builder: Callable[[], PolicyFactory] | None = None,
         executor: str = "agent") -> dict[int, list[EpisodeResult]]:  # fmt: skip
    """Play the plan's units (shard ``(k, n)``: units k, k + n, ...) in this process or in ``workers``
    spawned ones, each building its policy once with ``builder``; unit number -> its episodes."""
    flat = plan.flat()
    chosen = [i for i in range(len(flat)) if shard is None or i % shard[1] == shard[0]]
    played: dict[int, list[EpisodeResult]] = {}
    with tqdm(total=sum(len(flat[i][1]) for i in chosen), desc="eval", unit="ep") as bar:
        if workers <= 1:
            factory = factory if factory is not None else builder()
            for i in chosen:
                bar.set_postfix_str(flat[i][0], refresh=False)
                played[i] = play_jobs(factory, flat[i][1], max_steps, executor)
                bar.update(len(flat[i][1]))
            return played
        if builder is None:
            raise ValueError("evaluating with several workers needs a picklable policy builder")
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        import torch

        threads = max(1, torch.get_num_threads() // workers)
        context = multiprocessing.get_context("spawn")  # forking a process that holds torch threads can hang
        with ProcessPoolExecutor(workers, mp_context=context, initializer=_start_worker,
                                 initargs=(builder, threads)) as pool:
            futures = {pool.submit(_play_unit, flat[i][1], max_steps, executor): i for i in chosen}
            for future in as_completed(futures):
                played[futures[future]] = future.result()
                bar.update(len(flat[futures[future]][1]))
    return played


_WORKER_FACTORY: PolicyFactory | None = None


def _start_worker(builder: Callable[[], PolicyFactory], threads: int) -> None:
    global _WORKER_FACTORY
    import torch

    torch.set_num_threads(threads)
    _WORKER_FACTORY = builder()


def _play_unit(unit: Unit, max_steps: int, executor: str) -> list[EpisodeResult]:
    return play_jobs(_WORKER_FACTORY, unit, max_steps, executor)


def shard_name(shard: tuple[int, int]) -> str:
    return f"shard-{shard[0]}-of-{shard[1]}.json"


def write_shard(plan: EvalPlan, played: dict[int, list[EpisodeResult]], shard: tuple[int, int],
                out_dir: str | Path) -> dict:  # fmt: skip
    """``out_dir/shard-K-of-N.json``: the plan's identity and the episodes of this shard's units."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    payload = {"format": SHARD_FORMAT, "shard": list(shard), "plan": plan.identity(),
               "units": {str(i): [asdict(e) for e in eps] for i, eps in sorted(played.items())}}
    path = out / shard_name(shard)
    path.write_text(json.dumps(payload) + "\n")  # insertion order: the merged results.json is byte-identical
    print(f"wrote {path} ({sum(map(len, played.values()))} episodes, shard {shard[0]} of {shard[1]}); when every "
          f"shard is done: deder eval merge --out DIR {out / 'shard-*.json'}")
    return payload


def merge(paths: Sequence[str | Path], out_dir: str | Path) -> dict:
    """Combine the shard files of one evaluation (files, or folders holding ``shard-*-of-*.json``) into
    the ``results.json`` and ``sr_gc.png`` one process would have written."""
    files: list[Path] = []
    for p in map(Path, paths):
        if not p.exists():
            raise ValueError(f"{p}: no such shard file or folder")
        files.extend(sorted(p.glob("shard-*-of-*.json")) if p.is_dir() else [p])
    if not files:
        raise ValueError(f"no shard files in {[str(p) for p in paths]} "
                         "(deder eval --shard K/N writes shard-K-of-N.json)")
    shards: dict[int, dict] = {}
    for path in files:
        try:
            data = json.loads(path.read_text())
            k, n = data["shard"]
            identity = data["plan"]
            if not isinstance(data["units"], dict):
                raise TypeError("units is not a mapping")
        except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError) as err:
            raise ValueError(f"{path}: not a deder eval shard file ({type(err).__name__}: {err})") from err
        if data.get("format") != SHARD_FORMAT:
            raise ValueError(f"{path}: shard format {data.get('format')!r}, this version reads {SHARD_FORMAT!r}")
        first = next(iter(shards.values()), None)
        if first is not None and (first["shard"][1], first["plan"]) != (n, identity):
            raise ValueError(f"{path}: shard of another evaluation (other policy, tasks, seeds or shard count) "
                             f"than {files[0]}")
        if k in shards:
            raise ValueError(f"{path}: shard {k} of {n} given twice")
        shards[k] = data
    n = next(iter(shards.values()))["shard"][1]
    missing = sorted(set(range(n)) - set(shards))
    if missing:
        raise ValueError(f"shards {missing} of {n} are missing (have {sorted(shards)})")
    identity = shards[0]["plan"]
    played = {int(i): [EpisodeResult(**e) for e in eps] for s in shards.values() for i, eps in s["units"].items()}
    n_units = sum(identity["n_units"].values())
    if sorted(played) != list(range(n_units)):
        raise ValueError(f"the shards hold units {sorted(played)[:5]}..., expected 0..{n_units - 1}")
    seeds = identity["config"]["seeds"]
    results, index = {}, 0
    for name, count in identity["n_units"].items():
        episodes = [e for i in range(index, index + count) for e in played[i]]
        results[name] = summarize(episodes, seeds, identity["n_tasks"][name])
        index += count
    return write_report(identity["config"], identity["data_sha256"], results, out_dir)
