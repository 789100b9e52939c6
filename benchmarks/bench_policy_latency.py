"""Per-step inference latency of Φ_R + Φ_P: single-step CoT against Iterative, tiny and paper sizes.

Paper (RTX 3090): DeDer 0.65 s per step, Iterative 2.92 s (4.5x). Targets on a 2-core CPU: tiny under
50 ms, paper size under 650 ms, Iterative / single-step at least 4.5x. Both variants share the same
weights, the same inputs and the same decoding code; only the mode switch differs.

By default the models are untrained (random weights): the worst case, as no rationale stops early and
every one runs to ``max_new_tokens``; the plan is then decoded under the plan-grammar constraint, which
bounds it to a Table A.6 plan (a random planner would otherwise babble for 40 tokens). With
``--train-steps N`` both variants and the planner are first fitted on synthetic D_Rtn rows, so
rationales end where the teacher's do and the planner decodes unconstrained, as DederPolicy does.

    python benchmarks/bench_policy_latency.py --sizes tiny paper --steps 20 --json out.json
    python benchmarks/bench_policy_latency.py --sizes tiny --train-steps 150
    python benchmarks/bench_policy_latency.py --trained runs/default --steps 100
"""

from __future__ import annotations

import argparse
import json
import os
import random
import statistics
import time
from pathlib import Path

import torch
from deder_msgs_py.prompts import format_subgraph
from deder_reasoner_node.configuration_reasoner import ReasonerConfig
from step_floor import floor_report, matmul_calls
from tqdm import tqdm

from deder_training.data.synthetic_steps import OBJECTS, SOURCES, synthetic_records
from deder_training.evaluation.deder_policy import subgraph_entities
from deder_training.learning.distill import DistillConfig, train_planning_policy, train_reasoning_policy
from deder_training.learning.model_sizes import build_planning_policy, build_reasoning_policy
from deder_training.learning.tokenization import tokenizer_from_records
from deder_training.pipeline import PipelineConfig

# P as each size is trained: the tiny CPU default (`deder pipeline --prompt-length`, PipelineConfig) and
# ReasonerConfig's own default, the paper's 20, for t5-small shapes.
DEFAULT_PROMPT_LENGTH = {"tiny": PipelineConfig().train.reasoner.prompt_length, "paper": ReasonerConfig.prompt_length}


def _inputs(n: int, triples: int, seed: int) -> list[tuple[str, str]]:
    """(task, subgraph text) pairs with about ``triples`` triples each, like a top-k retrieval."""
    rng = random.Random(seed)
    rows = synthetic_records(n_episodes=max(2, n // 4), seed=seed)
    out = []
    for row in rng.sample(rows, min(n, len(rows))):
        extra = [(rng.choice(OBJECTS), "On", rng.choice(SOURCES)) for _ in range(triples)]
        base = [tuple(t.split()) for t in row["subgraph"].split("; ")]
        out.append((row["task"], format_subgraph((base + extra)[:triples])))
    return out


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def _summary(values: list[float]) -> dict[str, float]:
    """Median and p99 (s) of one series of step timings."""
    return {"median_s": statistics.median(values), "p99_s": _percentile(values, 0.99)}


def _models(size: str, seed: int, max_new_tokens: int, train_steps: int, shared_graph: bool, prompt_length: int):
    """(single-step Φ_R, Iterative Φ_R, Φ_P): same initial weights, optionally fitted on synthetic rows."""
    records = synthetic_records(n_episodes=12, seed=seed)
    tokenizer = tokenizer_from_records(records)
    cfg = ReasonerConfig(max_new_tokens=max_new_tokens, shared_graph=shared_graph, prompt_length=prompt_length)
    iter_cfg = ReasonerConfig(**{**cfg.to_dict(), "mode": "iterative"})
    if train_steps > 0:
        distill = DistillConfig(size=size, seed=seed, reasoner_steps=train_steps, planner_steps=train_steps,
                                batch_size=4, lr=3e-3, reasoner=cfg)
        single = train_reasoning_policy(records, distill, tokenizer)
        iterative = train_reasoning_policy(records, DistillConfig(**{**distill.__dict__, "reasoner": iter_cfg}), tokenizer)
        return single, iterative, train_planning_policy(records, single, distill)
    single = build_reasoning_policy(size, tokenizer, cfg, seed=seed).eval()
    iterative = build_reasoning_policy(size, tokenizer, iter_cfg, seed=seed).eval()
    iterative.load_state_dict(single.state_dict())
    return single, iterative, build_planning_policy(size, tokenizer, seed=seed + 1).eval()


def bench_size(size: str, steps: int, warmup: int, triples: int, seed: int, max_new_tokens: int,
               train_steps: int = 0, shared_graph: bool = True, dtype: str = "float32",
               prompt_length: int | None = None, floor_steps: int = 5) -> dict:
    """Median / p99 per-step latency (s) of both variants for one size, measured interleaved."""
    prompt_length = prompt_length or DEFAULT_PROMPT_LENGTH[size]
    single, iterative, planner = _models(size, seed, max_new_tokens, train_steps, shared_graph, prompt_length)
    # bfloat16 inference: on CPUs with AMX / AVX512-BF16 oneDNN runs the large matmuls far faster.
    for model in (single, iterative, planner):
        model.to(getattr(torch, dtype)).eval()
    inputs = _inputs(steps + warmup, triples, seed)
    times: dict[str, list[float]] = {"single_step": [], "iterative": []}
    parts: dict[str, list[float]] = {f"{v}_{k}": [] for v in times for k in ("reasoner", "planner", "cpu")}
    for i in tqdm(range(len(inputs)), desc=f"{size}", leave=False):
        task, subgraph = inputs[i % len(inputs)]
        entities = subgraph_entities(subgraph) if train_steps == 0 else None
        # Alternate which variant goes first so drifting machine load hits both alike.
        order = [("single_step", single), ("iterative", iterative)][:: 1 if i % 2 == 0 else -1]
        for name, reasoner in order:
            c0, t0 = time.process_time(), time.perf_counter()
            rationales = reasoner.generate(task, subgraph)
            t1 = time.perf_counter()
            planner.generate(rationales, entities)
            c2, t2 = time.process_time(), time.perf_counter()
            if i >= warmup:
                times[name].append(t2 - t0)
                parts[f"{name}_reasoner"].append(t1 - t0)
                parts[f"{name}_planner"].append(t2 - t1)
                parts[f"{name}_cpu"].append(c2 - c0)  # CPU time: what the step costs without contention
    result = {"size": size, "steps": len(times["single_step"]), "max_new_tokens": max_new_tokens, "triples": triples,
              "train_steps": train_steps, "shared_graph": shared_graph, "dtype": dtype,
              "prompt_length": prompt_length}
    for name, values in {**times, **parts}.items():
        result[name] = _summary(values)
    result["ratio_iterative_over_single"] = result["iterative"]["median_s"] / result["single_step"]["median_s"]
    if floor_steps > 0:  # the single-step's arithmetic floor over its first measured inputs
        floors = []
        for task, subgraph in inputs[warmup : warmup + floor_steps]:
            entities = subgraph_entities(subgraph) if train_steps == 0 else None
            step = lambda t=task, g=subgraph, e=entities: planner.generate(single.generate(t, g), e)  # noqa: E731
            floors.append(floor_report(matmul_calls(step)))
        floors.sort(key=lambda f: f["floor_ms"])
        result["floor"] = floors[len(floors) // 2]
        result["ratio_over_floor"] = result["single_step"]["median_s"] * 1e3 / result["floor"]["floor_ms"]
    result["ratio_cpu"] = result["iterative_cpu"]["median_s"] / result["single_step_cpu"]["median_s"]
    result["parameters_M"] = {
        "reasoner": sum(p.numel() for p in single.parameters()) / 1e6,
        "planner": sum(p.numel() for p in planner.parameters()) / 1e6,
    }
    return result


def bench_trained(run_dir: str, steps: int, warmup: int, seed: int) -> dict:
    """Per-step latency of a `deder pipeline` run's trained policy (its lowest seed) on its own recorded KG steps.

    Single-step only (the run trains no Iterative Φ_R). Rationales end where the trained model ends
    them, and Φ_P decodes constrained to the objects of the step's subgraph (``deder eval --constrained``
    allows the whole KG's, a superset), as the untrained benchmark does.
    """
    from deder_planner_node.modeling_planner import PlanningPolicy
    from deder_reasoner_node.modeling_reasoner import ReasoningPolicy

    from deder_training.evaluation.policy_dir import resolve

    root = Path(run_dir)
    policy = resolve(min(root.glob("seed*/policy"), default=root))  # the run's first seed's exported policy
    reasoner = ReasoningPolicy.from_pretrained(policy.reasoner_dir)
    planner = PlanningPolicy.from_pretrained(policy.planner_dir)
    with open(root / "kg" / "records.jsonl") as handle:
        records = [json.loads(line) for line in handle if line.strip()]
    rows = random.Random(seed).sample(records, min(len(records), steps + warmup))
    wall, cpu, phi_r = [], [], []
    for i, row in enumerate(tqdm(rows, desc="trained", leave=False)):
        c0, t0 = time.process_time(), time.perf_counter()
        rationales = reasoner.generate(row["task"], row["subgraph"])
        t1 = time.perf_counter()
        planner.generate(rationales, subgraph_entities(row["subgraph"]))
        if i >= warmup:
            wall.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            phi_r.append(t1 - t0)
    return {"run_dir": str(root), "policy": str(policy.root), "steps": len(wall), "prompt_length": reasoner.config.prompt_length,
            "single_step": _summary(wall), "single_step_reasoner": _summary(phi_r), "single_step_cpu": _summary(cpu)}


def main() -> None:
    """Parse arguments, run each size, print a table and optionally write JSON."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", nargs="+", default=["tiny", "paper"], help="model sizes to measure")
    parser.add_argument("--steps", type=int, default=20, help="measured planning steps per size")
    parser.add_argument("--warmup", type=int, default=3, help="unmeasured steps first")
    parser.add_argument("--triples", type=int, default=20, help="triples in each step's subgraph")
    parser.add_argument("--max-new-tokens", type=int, default=16, help="rationale budget (tokens)")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch intra-op threads (1: on a shared 2-core machine a second thread mostly waits)")
    parser.add_argument("--train-steps", type=int, default=0, help="fit on synthetic rows first (0: random weights)")
    parser.add_argument("--dtype", choices=["float32", "bfloat16"], default="float32", help="inference dtype")
    parser.add_argument("--no-shared-graph", action="store_true", help="per-slot text copies instead of the packed encoder")
    parser.add_argument("--prompt-length", type=int, default=None,
                        help="soft prompt length P (default: the size's trained default, tiny 8 as `deder pipeline`, paper 20)")
    parser.add_argument("--trained", metavar="RUN_DIR",
                        help="instead: the trained policy (lowest seed) of a `deder pipeline --out RUN_DIR` run on its recorded steps")
    parser.add_argument("--floor-steps", type=int, default=5,
                        help="inputs whose matmuls give the printed floor (median of them; 0: no floor)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", help="write the results here")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    if args.trained:
        from deder_pretrained.checkpoint import CheckpointError

        try:
            r = bench_trained(args.trained, args.steps, args.warmup, args.seed)
        except (CheckpointError, OSError, ValueError) as err:
            parser.error(str(err))
        print(f"trained policy {r['policy']} (P = {r['prompt_length']}), {r['steps']} recorded steps: "
              f"median {r['single_step']['median_s'] * 1e3:.1f} ms (p99 {r['single_step']['p99_s'] * 1e3:.1f}), "
              f"Φ_R {r['single_step_reasoner']['median_s'] * 1e3:.1f} ms, CPU {r['single_step_cpu']['median_s'] * 1e3:.1f} ms")
        if args.json:
            with open(args.json, "w") as handle:
                json.dump({"threads": args.threads, "load_avg_1min": os.getloadavg()[0], "trained": r}, handle, indent=2)
        print(f"(torch threads {args.threads}; 1-min load average at the end {os.getloadavg()[0]:.1f})")
        return
    results = [
        bench_size(s, args.steps, args.warmup, args.triples, args.seed, args.max_new_tokens, args.train_steps,
                   not args.no_shared_graph, args.dtype, args.prompt_length, args.floor_steps)
        for s in args.sizes
    ]
    print(f"{'size':6} {'variant':12} {'median ms':>10} {'p99 ms':>9} {'of which Φ_R':>13} {'Φ_P':>7} {'CPU ms':>8}")
    for r in results:
        for name in ("single_step", "iterative"):
            print(f"{r['size']:6} {name:12} {r[name]['median_s'] * 1e3:10.1f} {r[name]['p99_s'] * 1e3:9.1f} "
                  f"{r[name + '_reasoner']['median_s'] * 1e3:13.1f} {r[name + '_planner']['median_s'] * 1e3:7.1f} "
                  f"{r[name + '_cpu']['median_s'] * 1e3:8.1f}")
        print(f"{r['size']:6} ratio iterative / single-step: {r['ratio_iterative_over_single']:.2f}x wall, "
              f"{r['ratio_cpu']:.2f}x CPU (P = {r['prompt_length']}, {r['triples']} triples, {r['dtype']})")
        if "floor" in r:
            f = r["floor"]
            print(f"{r['size']:6} floor of a single step: {f['mmacs']:.0f} M multiply-adds in {f['calls']} matmul calls "
                  f"({f['shapes']} shapes) at this CPU's rate for each shape ({f['gflops']:.0f} GFLOP/s over them): "
                  f"{f['floor_ms']:.1f} ms; the measured step is {r['ratio_over_floor']:.2f}x the floor")
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({"threads": args.threads, "load_avg_1min": os.getloadavg()[0], "results": results}, handle, indent=2)
    print(f"(torch threads {args.threads}; 1-min load average at the end {os.getloadavg()[0]:.1f})")


if __name__ == "__main__":
    main()
