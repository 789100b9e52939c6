"""Fidelity against the real engine: replay every step of every ALFWorld transcript in the simulator.

Each transcript line (``data/alfworld/transcripts/*.jsonl``) was played by TextWorld's PDDL engine on a
game under ``json_2.1.1``; the same game is loaded with :func:`load_game` and driven by the same commands.
Counted: episodes reaching the engine's ``won`` at the same step, steps whose observation is exactly the
engine's text, steps naming the same objects (``apple 1``, ``loc 14`` ...), identical initial
observations and identical initial admissible-command lists.
"""

from __future__ import annotations

import json
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path

from deder_msgs_py.serving import DEFAULT_MAX_STEPS

from deder_training.sim.alfworld_games import TaskRejected, load_game
from deder_training.sim.env import AlfredEnv

BANNER = "-= Welcome to TextWorld, ALFRED! =-\n\n"
_NAMED = re.compile(r"\b([a-z]+ \d+)\b")


@dataclass
class FidelityReport:
    """Counts over all replayed transcripts; ``mismatches`` keeps the first few differences."""

    episodes: int = 0
    loaded: int = 0
    won_same_step: int = 0
    initial_exact: int = 0
    admissible_exact: int = 0
    steps: int = 0
    steps_exact: int = 0
    steps_same_objects: int = 0
    mismatches: list[dict] = field(default_factory=list)

    def summary(self) -> str:
        """Human-readable counts."""
        return (f"episodes {self.episodes} (loaded {self.loaded}); won at the same step {self.won_same_step}; "
                f"initial observation exact {self.initial_exact}; initial admissible commands exact "
                f"{self.admissible_exact}; steps {self.steps}: exact text {self.steps_exact}, "
                f"same objects named {self.steps_same_objects}")


def named_objects(text: str) -> set[str]:
    """Display names (``desk 1``, ``loc 14``) mentioned in an observation."""
    return set(_NAMED.findall(text))


def _won_step(flags: list[bool]) -> int | None:
    return next((i for i, won in enumerate(flags) if won), None)


def replay_transcript(record: dict, games_root: Path, report: FidelityReport, keep: int = 20) -> None:
    """Replay one transcript line into ``report``."""
    report.episodes += 1

    def note(kind: str, **info) -> None:
        if len(report.mismatches) < keep:
            report.mismatches.append({"game": record["game"], "kind": kind, **info})

    try:
        task = load_game(games_root / record["game"])
    except TaskRejected as err:
        note("rejected", reason=err.reason)
        return
    report.loaded += 1
    env = AlfredEnv(task, max_steps=max(DEFAULT_MAX_STEPS, len(record["steps"]) + 1), executor="oracle")
    first = env.reset()
    expected_first = record["initial_observation"].removeprefix(BANNER)
    report.initial_exact += first == expected_first
    if first != expected_first:
        note("initial", got=first, expected=expected_first)
    admissible = env.admissible_commands()
    report.admissible_exact += admissible == record.get("initial_admissible_commands")
    won_flags = []
    for i, step in enumerate(record["steps"]):
        result = env.step(step["command"])
        won_flags.append(result.won)
        report.steps += 1
        report.steps_exact += result.observation == step["observation"]
        same = named_objects(result.observation) == named_objects(step["observation"])
        report.steps_same_objects += same
        if result.observation != step["observation"]:
            note("step", step=i, command=step["command"], got=result.observation, expected=step["observation"])
    engine_won = [bool(s["won"]) for s in record["steps"]]
    report.won_same_step += _won_step(won_flags) == _won_step(engine_won)


def run_fidelity(data_root: str | Path, splits: tuple[str, ...] = ("valid_seen", "valid_train"),
                 limit: int | None = None) -> FidelityReport:
    """Replay the transcripts of ``splits`` under ``data_root`` (the folder holding ``alfworld/``)."""
    root = Path(data_root) / "alfworld"
    report = FidelityReport()
    for split in splits:
        path = root / "transcripts" / f"{split}.jsonl"
        if not path.exists():
            raise FileNotFoundError(f"{path} not found; pass the shared data folder (the one with alfworld/)")
        with path.open(encoding="utf-8") as lines:
            for n, line in enumerate(lines):
                if limit is not None and n >= limit:
                    break
                replay_transcript(json.loads(line), root / "json_2.1.1", report)
    return report


def main(data_root: str | Path, limit: int | None = None, as_json: bool = False) -> FidelityReport:
    """Run, print the counts (or the whole report as JSON) and return the report."""
    report = run_fidelity(data_root, limit=limit)
    print(json.dumps(asdict(report), indent=2) if as_json else report.summary())
    return report
