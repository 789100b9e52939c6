"""Rationale construction throughput on this CPU: transitions per second and acceptance rate for the
oracle annotator (on a D_exp of ``--trajectories`` expert episodes) and for SmolLM2-135M in-process (on
its first ``--llm-transitions`` transitions, with its own LLM self-critic and with the rule critic).

Run: ``.venv/bin/python benchmarks/bench_teachers.py [--trajectories 40] [--llm-transitions 3] [--json OUT]``
Every run starts from an empty call cache (a cached rerun would measure nothing).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import torch  # noqa: E402

from deder_training.data.expert_dataset import build_expert_dataset  # noqa: E402
from deder_training.rationales import build_rationale_dataset  # noqa: E402
from deder_training.teachers import make_teacher  # noqa: E402


def _run(name: str, expert: Path, out: Path, teacher_cfg: dict, config: dict, teacher=None) -> dict:
    build_rationale_dataset(expert, out, teacher_cfg, config, teacher=teacher, progress=False)
    summary = json.loads((out / "manifest.json").read_text())["summary"]
    tokens = summary["prompt_tokens"] + summary["completion_tokens"]
    print(f"{name:<34} {summary['transitions']:>5} tr  {summary['transitions_per_s']:>9.3f} tr/s  "
          f"accepted {summary['acceptance_rate']:>6.1%}  retries {summary['retries']:>3}  "
          f"calls {summary['calls']:>5}  hits {summary['cache_hits']:>4}  tokens {tokens:>7}  "
          f"rejected by {summary['rejected_by']}")
    return {"name": name, **summary}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trajectories", type=int, default=40, help="expert episodes for the oracle run")
    parser.add_argument("--llm-transitions", type=int, default=3, help="transitions for the SmolLM2 runs (0: skip)")
    parser.add_argument("--max-new-tokens", type=int, default=12, help="SmolLM2 rationale length cap")
    # 1 thread: on this shared 2-core machine 2 threads ran 3.5x slower per call (7 s vs 2 s) from oversubscription.
    parser.add_argument("--threads", type=int, default=1, help="torch threads for SmolLM2")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", help="also write the results here")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        expert = Path(build_expert_dataset(tmp / "dexp", n_trajectories=args.trajectories, seed=args.seed))
        print(f"D_exp: {args.trajectories} trajectories, {sum(1 for _ in expert.open())} transitions; "
              f"torch threads {torch.get_num_threads()}, {os.cpu_count()} CPUs")
        results.append(_run("oracle (ground truth, not an LLM)", expert, tmp / "oracle", {"kind": "oracle"},
                            {"encoder": "minilm"}))
        if args.llm_transitions > 0:
            cfg = {"kind": "local", "max_new_tokens": args.max_new_tokens, "critic_max_new_tokens": 3,
                   "threads": args.threads}
            teacher = make_teacher(cfg)
            base = {"k": 2, "max_retries": 1, "critic_votes": 3, "limit": args.llm_transitions, "seed": args.seed}
            for critic in ("llm", "rule"):
                results.append(_run(f"SmolLM2-135M, {critic} critic", expert, tmp / f"smol-{critic}", cfg,
                                    {**base, "critic": critic}, teacher=teacher))
            results.append(_run("SmolLM2-135M, few-shot (no critic)", expert, tmp / "smol-fs", cfg,
                                {**base, "mode": "few-shot"}, teacher=teacher))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
