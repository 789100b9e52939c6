"""Embodied-KG cost per planning step: U and V time (median, p99) at 50 / 200 / 1000 triples, and the prompt
tokens the retrieved subgraph saves against the full observation history.

Real engine transcripts drive the steps. For a size N the KG is capped at N triples and pre-filled to N
with facts in the engine's own text forms (receptacles of ALFRED types holding ALFRED objects), so every
measured step runs against a full graph and also pays for eviction. Tokens are counted with the
all-MiniLM-L6-v2 WordPiece tokenizer (a neutral proxy; the tiny models train their own tokenizer).

    .venv/bin/python benchmarks/bench_kg.py                     # all sizes, both encoders
    .venv/bin/python benchmarks/bench_kg.py --encoders lexical --episodes 10 --json out.json
"""

from __future__ import annotations

import argparse
import json
import os
import random
import statistics
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")

from deder_kg_node.embeddings import make_encoder, minilm_model_dir  # noqa: E402
from deder_kg_node.graph import EmbodiedKG  # noqa: E402
from deder_kg_node.replay import Episode, load_transcripts  # noqa: E402
from deder_kg_node.retrieval import retrieve_subgraph  # noqa: E402
from deder_kg_node.update import update_graph  # noqa: E402
from deder_msgs_py.prompts import format_subgraph, reasoner_input  # noqa: E402

DATA = Path(os.environ.get("DEDER_DATA", Path(__file__).resolve().parents[1].parent / "shared" / "data"))
RECEPTACLES = ["cabinet", "drawer", "shelf", "countertop", "sidetable", "desk", "dresser", "diningtable"]
OBJECTS = ["apple", "book", "bowl", "cd", "cellphone", "creditcard", "cup", "egg", "fork", "keychain", "knife",
           "ladle", "mug", "pen", "pencil", "plate", "potato", "spatula", "spoon", "tomato", "vase", "watch"]


def prefill(kg: EmbodiedKG, target: int, rng: random.Random) -> None:
    """Grow ``kg`` to ``target`` triples with arrivals at synthetic receptacles (engine text forms)."""
    i = 0
    while len(kg) < target and i < 20 * target:
        i += 1
        recep = f"{rng.choice(RECEPTACLES)} {rng.randint(1, 99)}"
        if i % 3 == 0:  # openable receptacles also contribute Is-Closed facts
            update_graph(kg, f"go to {recep}", f"You arrive at loc {i}. The {recep} is closed.")
            continue
        items = ", ".join(f"a {rng.choice(OBJECTS)} {rng.randint(1, 99)}" for _ in range(rng.randint(1, 4)))
        update_graph(kg, f"go to {recep}", f"You arrive at loc {i}. On the {recep}, you see {items}.")


def pct(values: list[float], q: float) -> float:
    """The q-quantile (0..1) by nearest rank."""
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, round(q * (len(ordered) - 1))))]


def bench_size(episodes: list[Episode], size: int, encoder_name: str, seed: int) -> dict:
    """Update/retrieval milliseconds per step on a KG capped and pre-filled at ``size`` triples."""
    encoder = make_encoder(encoder_name)
    encoder.clear_cache()  # cold start per size: first sight of every triple text is paid for here
    rng = random.Random(seed)
    update_ms, retrieve_ms, sizes = [], [], []
    for episode in episodes:
        kg = EmbodiedKG(max_triples=size)
        update_graph(kg, None, episode.steps[0][1])
        task = kg.objects("Agent", "Task")[0]
        prefill(kg, size, rng)
        for action, observation in episode.steps[1:]:
            t0 = time.perf_counter()
            update_graph(kg, action, observation)
            t1 = time.perf_counter()
            retrieve_subgraph(kg, observation, task, None, encoder)
            t2 = time.perf_counter()
            update_ms.append(1e3 * (t1 - t0))
            retrieve_ms.append(1e3 * (t2 - t1))
            sizes.append(len(kg))
    return {
        "size": size, "encoder": encoder_name, "steps": len(update_ms), "mean_triples": statistics.mean(sizes),
        "update_ms_median": statistics.median(update_ms), "update_ms_p99": pct(update_ms, 0.99),
        "retrieve_ms_median": statistics.median(retrieve_ms), "retrieve_ms_p99": pct(retrieve_ms, 0.99),
    }


def token_savings(episodes: list[Episode], encoder_name: str) -> dict:
    """Prompt tokens per step: KG prompt (task + retrieved g) vs task + the full action/observation history."""
    from transformers import AutoTokenizer

    tokenizer = AutoTokenizer.from_pretrained(minilm_model_dir(), local_files_only=True)
    tokenizer.model_max_length = 1 << 20  # only counting tokens, never running the model on them
    encoder = make_encoder(encoder_name)

    def count(text: str) -> int:
        return len(tokenizer(text, add_special_tokens=False)["input_ids"])

    kg_tokens, history_tokens, retrieved = [], [], []
    for episode in episodes:
        kg = EmbodiedKG()
        history: list[str] = []
        for action, observation in episode.steps:
            update_graph(kg, action, observation)
            task = (kg.objects("Agent", "Task") or [""])[0]
            history += ([f"> {action}"] if action else []) + [observation]
            g = retrieve_subgraph(kg, observation, task, None, encoder)
            kg_tokens.append(count(reasoner_input(task, format_subgraph(g))))
            history_tokens.append(count(f"task: {task} history: " + " ".join(history)))
            retrieved.append(len(g))
    return {
        "encoder": encoder_name, "steps": len(kg_tokens), "retrieved_triples_mean": statistics.mean(retrieved),
        "kg_prompt_tokens_mean": statistics.mean(kg_tokens), "kg_prompt_tokens_max": max(kg_tokens),
        "history_tokens_mean": statistics.mean(history_tokens), "history_tokens_max": max(history_tokens),
        "saved_fraction": 1 - sum(kg_tokens) / sum(history_tokens),
    }


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print a table (and optionally JSON)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--transcripts", type=Path, default=DATA / "alfworld" / "transcripts" / "valid_seen.jsonl")
    parser.add_argument("--episodes", type=int, default=20, help="transcript episodes per size (default 20)")
    parser.add_argument("--sizes", type=int, nargs="+", default=[50, 200, 1000])
    parser.add_argument("--encoders", nargs="+", choices=("minilm", "lexical"), default=["minilm", "lexical"])
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1: the machine is shared)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, help="also write the results here")
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(args.threads)
    all_episodes = load_transcripts(args.transcripts)
    episodes = random.Random(args.seed).sample(all_episodes, min(args.episodes, len(all_episodes)))
    results: dict[str, list[dict]] = {"timing": [], "tokens": []}
    print(f"{'encoder':8} {'cap':>5} {'triples':>7} {'steps':>5} {'U med ms':>9} {'U p99':>7} {'V med ms':>9} {'V p99':>7}")
    for name in args.encoders:
        make_encoder(name).encode(["warm up"])  # model load is not a per-step cost
        for size in args.sizes:
            row = bench_size(episodes, size, name, args.seed)
            results["timing"].append(row)
            print(f"{name:8} {size:5d} {row['mean_triples']:7.0f} {row['steps']:5d} {row['update_ms_median']:9.3f} "
                  f"{row['update_ms_p99']:7.3f} {row['retrieve_ms_median']:9.3f} {row['retrieve_ms_p99']:7.3f}")
    for name in args.encoders:
        row = token_savings(episodes, name)
        results["tokens"].append(row)
        print(f"tokens/step ({name}, {row['steps']} real steps, {row['retrieved_triples_mean']:.1f} triples retrieved): "
              f"KG prompt mean {row['kg_prompt_tokens_mean']:.0f} (max {row['kg_prompt_tokens_max']}) vs full history "
              f"mean {row['history_tokens_mean']:.0f} (max {row['history_tokens_max']}): "
              f"{100 * row['saved_fraction']:.0f}% fewer tokens")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
