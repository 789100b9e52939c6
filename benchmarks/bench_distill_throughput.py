"""Rows per second of the Φ_R training loop (L_Rtn + L_Con, forward, backward and AdamW), tiny size.

Compares, all with the same losses: the teacher-forced decoder with the slots in length groups (the
default) against one padded call over every slot (the code before session 8), and Ψ on the packed
layout (the default: each text row projected once, text-to-text attention once per step) against Ψ run
slot by slot. A row is one D_Rtn row the step supervises (anchor, positive or negative: L_Rtn covers
all of them). ``--psi-module FILE`` adds a variant with another ``PromptedAttention`` (e.g. an older
``prompt_attention.py`` from git) for before/after figures.

Run: ``.venv/bin/python benchmarks/bench_distill_throughput.py [--records RUN/kg/records.jsonl]
[--steps 20] [--threads 2]``. Without ``--records`` it uses synthetic steps (shorter texts than D_Rtn).
Time it alone on the machine; the load average is printed beside the figures.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import random
import time

import torch
from deder_reasoner_node.configuration_reasoner import ReasonerConfig
from deder_reasoner_node.modeling_reasoner import GROUP_CALL_POSITIONS

from deder_training.learning import distill
from deder_training.learning.model_sizes import build_reasoning_policy
from deder_training.learning.tokenization import tokenizer_from_records
from deder_training.pipeline import read_jsonl


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--records", help="a D_Rtn records.jsonl (e.g. runs/default/kg/records.jsonl)")
    parser.add_argument("--steps", type=int, default=20, help="timed optimizer steps per variant (default 20)")
    parser.add_argument("--warmup", type=int, default=3, help="untimed steps first (default 3)")
    parser.add_argument("--threads", type=int, default=2, help="torch threads (default 2)")
    parser.add_argument("--batch-size", type=int, default=8, help="anchors per step (default 8, the pipeline's)")
    parser.add_argument("--psi-module", help="a prompt_attention.py whose PromptedAttention is timed as well")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    if args.records:
        records = read_jsonl(args.records)
    else:
        from deder_training.data.synthetic_steps import synthetic_records

        records = synthetic_records(n_episodes=40, seed=0)
    tokenizer = tokenizer_from_records(records)
    print(f"{len(records)} rows; {args.threads} threads; load average {os.getloadavg()[0]:.2f}")
    variants = [("one padded call, per-slot Ψ", 10**9, "per-slot"), ("length groups, per-slot Ψ", GROUP_CALL_POSITIONS,
                "per-slot"), ("length groups, packed Ψ", GROUP_CALL_POSITIONS, "packed")]
    if args.psi_module:
        variants.append((f"length groups, Ψ of {os.path.basename(args.psi_module)}", GROUP_CALL_POSITIONS, args.psi_module))
    for name, call_positions, psi in variants:
        policy = build_reasoning_policy("tiny", tokenizer, ReasonerConfig(prompt_length=8), 0).train()
        if psi == "per-slot":  # the general path: no packed-layout shortcut
            policy.psi._prompt_positions = lambda mask, shared: None
        elif psi != "packed":
            spec = importlib.util.spec_from_file_location("other_prompt_attention", psi)
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            policy.psi.__class__ = module.PromptedAttention  # same parameters, other forward
        optimizer = torch.optim.AdamW([p for p in policy.parameters() if p.requires_grad], lr=1e-3)
        original = policy.rationale_log_likelihood
        policy.rationale_log_likelihood = lambda z, m, r, _f=original, _c=call_positions: _f(z, m, r, _c)
        rows, elapsed = 0, 0.0
        for step in range(args.warmup + args.steps):
            rng = random.Random(step)
            batch = rng.sample(range(len(records)), min(args.batch_size, len(records)))
            triplets = distill.contrastive_triplets(records, batch, random.Random(step))
            t0 = time.perf_counter()
            terms = distill.reasoner_terms(policy, records, batch, rng)
            optimizer.zero_grad(set_to_none=True)
            terms["loss"].backward()
            optimizer.step()
            if step >= args.warmup:
                elapsed += time.perf_counter() - t0
                rows += len(set(batch) | {j for t in triplets for j in t[1:]})
        print(f"{name:>40}: {1000 * elapsed / args.steps:7.1f} ms/step, {rows / elapsed:5.1f} rows/s "
              f"(load average {os.getloadavg()[0]:.2f})")


if __name__ == "__main__":
    main()
