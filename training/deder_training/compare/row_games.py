"""``deder compare --games``: every row's policy also plays real ALFWorld games (evaluation/games_eval.py).

The simulator's categories are at their ceiling for DeDer, so most ablation rows differ there by a task
or two; the ALFWorld games with a human ALFRED instruction as the task are a harder split on which the
rows come apart. A row's games results live beside its table results in ``row.json`` (``"games"``), each
split's under a key of its own: the row's config hash, the split's tasks, the descriptions, the step cap
and the task limit. Adding or changing a split plays only that split again; the row is not retrained.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from deder_msgs_py.serving import DEFAULT_MAX_STEPS

from deder_training.evaluation.games_eval import DESCRIPTIONS, evaluate_games
from deder_training.evaluation.harness import category_hash
from deder_training.stages import config_hash


@dataclass(frozen=True)
class GamesSettings:
    """The ALFWorld splits every row plays (``json_2.1.1`` split folders, e.g. ``.../valid_seen``), with which
    task descriptions (``templated`` and/or ``human``) and ALFWorld's step cap."""

    splits: tuple[str, ...] = ()
    descriptions: tuple[str, ...] = ("human",)
    max_steps: int = DEFAULT_MAX_STEPS
    executor: str = "agent"  # how the simulator grounds the plans (deder_training.sim.plan_executor)

    def check(self) -> None:
        """Refuse a split that is not a folder of loadable games, or an unknown description, before any row runs.

        Raises:
            ValueError: naming the split or the description.
        """
        for kind in self.descriptions:
            if kind not in DESCRIPTIONS:
                raise ValueError(f"--games-descriptions: expected {' or '.join(DESCRIPTIONS)}, got {kind!r}")
        if self.max_steps < 1:
            raise ValueError(f"--games-max-steps must be >= 1, got {self.max_steps}")
        names = [Path(split).name for split in self.splits]
        if len(set(names)) != len(names):
            raise ValueError(f"--games: two splits with one folder name: {names}")
        for split in self.splits:
            if not Path(split).is_dir():
                raise ValueError(f"--games: {split} is not a folder of ALFWorld games")
            if not split_tasks(str(Path(split).resolve())):
                raise ValueError(f"--games: no loadable ALFWorld games under {split}")


@functools.cache
def split_tasks(split: str) -> tuple:
    """The solvable games of a split (loaded once per process)."""
    from deder_training.sim.alfworld_games import load_split

    return tuple(load_split(split)[0])


def games_key(row_key: str, split: str, settings: GamesSettings, limit: int) -> str:
    """The hash a split's games results of a row are kept under."""
    tasks = split_tasks(str(Path(split).resolve()))
    return config_hash({"row": row_key, "split": Path(split).name, "tasks_sha256": category_hash(list(tasks)),
                        "descriptions": list(settings.descriptions), "max_steps": settings.max_steps, "limit": limit})


def play_games(row: dict, row_dir: Path, builder: Callable[[], Any], settings: GamesSettings, workers: int = 1,
               limit: int = 0, log: Callable[[str], None] = print) -> bool:
    """Play every split of ``settings`` that ``row`` lacks (or holds under another key) with the policy
    ``builder()`` makes, into ``row_dir/games/<split>/``; the results go into ``row["games"]``. ``workers``
    > 1 needs a picklable ``builder`` (each process builds its own policy); ``limit`` > 0 plays that many
    games spread over each split (the language planners' ``--lm-limit``). Returns whether anything was played."""
    games = row.setdefault("games", {})
    played = False
    for split in settings.splits:
        name = Path(split).name
        key = games_key(row["config_sha256"], split, settings, limit)
        if games.get(name, {}).get("config_sha256") == key:
            log(f"[compare] {row['method']}: games {name} finished already")
            continue
        log(f"[compare] {row['method']}: playing the {name} games -> {row_dir / 'games' / name}")
        factory = builder() if workers == 1 else None
        report = evaluate_games(factory, split, row_dir / "games" / name, settings.descriptions,
                                tuple(row["seeds"]), settings.max_steps,
                                {"policy": row["method"], "row_config_sha256": row["config_sha256"]},
                                limit=limit, workers=workers, builder=builder if workers > 1 else None,
                                executor=settings.executor)
        games[name] = {"config_sha256": key, "split": str(split), "n_games": report["config"]["n_games"],
                       "limit": limit, "data_sha256": report["data_sha256"], "results": report["results"]}
        played = True
    return played


def write_row(row: dict, path: Path) -> None:
    """``row.json``, sorted and indented."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(row, indent=2, sort_keys=True))
