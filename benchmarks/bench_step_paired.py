"""One policy step of two source trees, alternated step by step: the paired way to time a change here.

This VM's speed drifts (up to 1.7x within an hour), so two benchmark runs minutes apart do not compare.
Here each tree runs in its own long-lived process (its packages first on ``PYTHONPATH``), both build the
same seeded models of ``bench_policy_latency`` and the same inputs, and the driver asks them for one step
each in turn (the order flipped every step) while the other waits on its pipe. It prints each tree's
median step, Φ_R and Φ_P, the median of the per-step ratios, and on how many steps the two wrote the same
rationales and plan.

    git worktree add /tmp/old <commit>
    python benchmarks/bench_step_paired.py --other /tmp/old --size tiny --steps 100 [--json out.json]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("src/deder_msgs_py", "src/deder_task", "src/deder_pretrained", "src/deder_ros_common", "src/deder_kg_node",
            "src/deder_reasoner_node", "src/deder_planner_node", "src/deder_bringup", "training")


def worker(size: str, dtype: str, n_inputs: int) -> None:
    """Build the models, then answer each input index read from stdin with 'step_ms phi_r_ms phi_p_ms digest'."""
    import torch

    # the tree's own bench_policy_latency (DEDER_BENCH_DIR: a tree older than this script)
    sys.path.insert(0, os.environ.get("DEDER_BENCH_DIR") or str(Path(__file__).resolve().parent))
    from bench_policy_latency import DEFAULT_PROMPT_LENGTH, _inputs, _models

    from deder_training.evaluation.deder_policy import subgraph_entities

    torch.set_num_threads(1)
    single, _, planner = _models(size, 0, 16, 0, True, DEFAULT_PROMPT_LENGTH[size])
    for model in (single, planner):
        model.to(getattr(torch, dtype)).eval()
    inputs = _inputs(n_inputs, 20, 0)
    for task, graph in inputs[:3]:
        planner.generate(single.generate(task, graph), subgraph_entities(graph))
    print("ready", flush=True)
    for line in sys.stdin:
        task, graph = inputs[int(line) % len(inputs)]
        t0 = time.perf_counter()
        rationales = single.generate(task, graph)
        t1 = time.perf_counter()
        plan = planner.generate(rationales, subgraph_entities(graph))
        t2 = time.perf_counter()
        digest = hashlib.sha1(json.dumps([rationales, plan]).encode()).hexdigest()[:12]
        print(f"{(t2 - t0) * 1e3:.3f} {(t1 - t0) * 1e3:.3f} {(t2 - t1) * 1e3:.3f} {digest}", flush=True)


def _start(tree: Path, size: str, dtype: str, n_inputs: int) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(str(tree / p) for p in PACKAGES)}
    script = tree / "benchmarks" / Path(__file__).name
    if not script.exists():  # a tree from before this script: run this file, with that tree's packages
        script = Path(__file__).resolve()
    cmd = [sys.executable, str(script), "--worker", "--size", size, "--dtype", dtype, "--inputs", str(n_inputs)]
    if script == Path(__file__).resolve() and tree != ROOT:  # this file imports bench_policy_latency beside it
        env["DEDER_BENCH_DIR"] = str(tree / "benchmarks")
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
    if proc.stdout.readline().strip() != "ready":
        raise SystemExit(f"bench_step_paired: the worker of {tree} did not start")
    return proc


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--other", type=Path, help="the other source tree (a git worktree of the old commit)")
    parser.add_argument("--size", choices=("tiny", "paper"), default="tiny")
    parser.add_argument("--dtype", choices=("float32", "bfloat16"), default="float32")
    parser.add_argument("--steps", type=int, default=100, help="paired steps")
    parser.add_argument("--inputs", type=int, default=200, help="distinct inputs cycled through")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(args.size, args.dtype, args.inputs)
        return 0
    if args.other is None or not (args.other / "training").is_dir():
        parser.error("--other: a source tree of this project (with training/ and src/) is required")
    procs = {"other": _start(args.other.resolve(), args.size, args.dtype, args.inputs),
             "this": _start(ROOT, args.size, args.dtype, args.inputs)}
    rows: dict[str, list[list[float]]] = {k: [] for k in procs}
    same = 0
    for i in range(args.steps):
        digests = {}
        for name in (("other", "this") if i % 2 == 0 else ("this", "other")):
            procs[name].stdin.write(f"{i}\n")
            procs[name].stdin.flush()
            *times, digests[name] = procs[name].stdout.readline().split()
            rows[name].append([float(x) for x in times])
        same += digests["this"] == digests["other"]
    for proc in procs.values():
        proc.stdin.close()
        proc.wait()
    med = {k: [statistics.median(r[j] for r in v) for j in range(3)] for k, v in rows.items()}
    ratio = statistics.median(t[0] / o[0] for o, t in zip(rows["other"], rows["this"], strict=True))
    for name, tree in (("other", args.other), ("this", ROOT)):
        print(f"{name:5s} ({tree}): step {med[name][0]:.1f} ms (Φ_R {med[name][1]:.1f}, Φ_P {med[name][2]:.1f})")
    print(f"{args.size} {args.dtype}, {args.steps} paired steps: this / other = {ratio:.3f} (median of the "
          f"per-step ratios); same rationales and plan on {same}/{args.steps}; load {os.getloadavg()[0]:.1f}")
    if args.json:
        args.json.write_text(json.dumps({"size": args.size, "dtype": args.dtype, "steps": args.steps,
                                         "median_ms": med, "ratio_this_over_other": ratio, "same": same,
                                         "other": str(args.other)}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
