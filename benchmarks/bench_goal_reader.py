"""What the learned goal reader costs (issue 41): once per episode, the read of a new instruction (one
encoder pass over the text, six small heads, the consistent decode), and per step, settling its doubtful
slots on the room's types (``EpisodeReading.observe``, no model). Target: at most 10 ms per episode and
nothing measurable per step.

Each instruction is new to the encoder (its text cache is cleared before every read), as a robot's are.
Without ``--reader`` the base MiniLM with untrained heads is timed (the same arithmetic as a trained
reader without a fine-tuned encoder of its own).

    python benchmarks/bench_goal_reader.py --reader runs/goals/reader --reads 200 --json out.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np
import torch

WORDS = ["put", "a", "clean", "warm", "chilled", "sliced", "apple", "mug", "knife", "on", "in", "the", "counter",
         "table", "fridge", "two", "pens", "look", "at", "clock", "under", "lamp", "bowl", "with", "cabinet"]


def _instructions(n: int, seed: int) -> list[str]:
    rng = np.random.default_rng(seed)
    return [" ".join(rng.choice(WORDS, size=int(rng.integers(5, 14)))) + f" {i}" for i in range(n)]


def _untrained_reader():
    from deder_kg_node.goal_reader import KINDS, SLOTS, GoalReader

    labels = {s: ["", "Apple", "CounterTop", "DeskLamp", "Mug", "Plate"] for s in SLOTS}
    labels["kind"], labels["sliced"] = sorted(KINDS), [False, True]
    rng = np.random.default_rng(0)
    weights = {s: (rng.normal(size=(384, len(labels[s]))).astype(np.float32), np.zeros(len(labels[s]), np.float32))
               for s in SLOTS}
    return GoalReader(labels, weights, doubt_threshold=0.9)


def _stats(ms: list[float]) -> dict[str, float]:
    ordered = sorted(ms)
    return {"median_ms": statistics.median(ms), "p90_ms": ordered[int(0.9 * (len(ms) - 1))], "max_ms": ordered[-1]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--reader", type=Path, default=None, help="a goal reader folder (default: untrained heads)")
    parser.add_argument("--reads", type=int, default=100, help="new instructions read (default %(default)s)")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default %(default)s)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    from deder_kg_node.goal_reader import GoalReader

    reader = GoalReader.load(args.reader) if args.reader else _untrained_reader()
    encoder = reader.encoder
    reader.read("warm up")  # the encoder's first pass (loading, the probe) is start-up, not an episode
    texts = _instructions(args.reads, args.seed)
    per_episode, per_step = [], []
    room = {"CounterTop", "Fridge", "SideTable", "Cabinet", "Drawer", "Microwave", "SinkBasin", "Mug", "DeskLamp"}
    for text in texts:
        if hasattr(encoder, "clear_cache"):
            encoder.clear_cache()
        started = time.perf_counter()
        episode = reader.episode(text)
        per_episode.append((time.perf_counter() - started) * 1000.0)
        if episode is None:
            continue
        started = time.perf_counter()
        episode.observe(room)
        per_step.append((time.perf_counter() - started) * 1000.0)
    result = {"reader": str(args.reader or "untrained heads on MiniLM"), "reads": len(texts), "threads": args.threads,
              "per_episode": _stats(per_episode), "per_step_settle": _stats(per_step or [0.0])}
    e, s = result["per_episode"], result["per_step_settle"]
    print(f"goal reader ({result['reader']}, {args.threads} thread(s)), {len(texts)} new instructions")
    print(f"  per episode (read): median {e['median_ms']:.2f} ms, p90 {e['p90_ms']:.2f} ms, max {e['max_ms']:.2f} ms")
    print(f"  per step (settle):  median {s['median_ms'] * 1000:.1f} us, max {s['max_ms'] * 1000:.1f} us")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
