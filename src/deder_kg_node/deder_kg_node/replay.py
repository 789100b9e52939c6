"""Replaying recorded ALFWorld text through U: engine transcripts (JSONL) and plain text logs.

Used by ``deder kg show`` and ``benchmarks/bench_kg.py``; a step is (a_{t-1}, o_t), with a_{-1} = None
for the initial observation.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from deder_kg_node.graph import AGENT, EmbodiedKG
from deder_kg_node.update import update_graph


@dataclass(frozen=True)
class Episode:
    """One recorded episode: a name and its (last action, observation) steps."""

    name: str
    steps: tuple[tuple[str | None, str], ...]


def load_transcripts(path: str | Path) -> list[Episode]:
    """Episodes of an engine transcript file (``data/alfworld/transcripts/*.jsonl``).

    Raises:
        ValueError: a line is not a transcript record (names the line number).
    """
    episodes = []
    for n, line in enumerate(Path(path).read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
            steps = [(None, record["initial_observation"])]
            steps += [(s["command"], s["observation"]) for s in record["steps"]]
        except (ValueError, KeyError, TypeError) as err:
            raise ValueError(f"{path}:{n}: not a transcript record ({err})") from None
        episodes.append(Episode(str(record.get("game", f"line {n}")), tuple(steps)))
    return episodes


def load_text_log(path: str | Path) -> Episode:
    """A plain log: the initial observation, then ``> command`` lines each followed by its observation.

    Raises:
        ValueError: the file holds no initial observation.
    """
    steps: list[tuple[str | None, list[str]]] = [(None, [])]
    for line in Path(path).read_text().splitlines():
        if line.startswith(">"):
            steps.append((line[1:].strip(), []))
        else:
            steps[-1][1].append(line)
    episode = tuple((action, "\n".join(lines).strip()) for action, lines in steps)
    if not episode[0][1]:
        raise ValueError(f"{path}: no initial observation before the first '> command' line")
    return Episode(Path(path).name, episode)


def replay(episode: Episode, kg: EmbodiedKG | None = None) -> Iterator[tuple[int, EmbodiedKG, str, str]]:
    """Apply U step by step; yields (step index, graph after it, its observation, the task)."""
    kg = kg if kg is not None else EmbodiedKG()
    for i, (action, observation) in enumerate(episode.steps):
        update_graph(kg, action, observation)
        task = (kg.objects(AGENT, "Task") or [""])[0]
        yield i, kg, observation, task
