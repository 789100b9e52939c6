"""Φ_R training steps per second with 1, 2 and ``auto`` torch threads, on a quiet machine and with another
process burning one core (the CPU contention of issue 18).

Each setting runs in its own child process (torch's thread pool is fixed once it starts); the burner is
a Python busy loop started before the child, so ``auto`` sees it. Prints one line per setting and the
load beside it.

Run: ``.venv/bin/python benchmarks/bench_threads_contention.py [--records RUN/kg/records.jsonl]
[--steps 12]``. Time it alone on the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

CHILD = r"""
import json, random, sys, time, torch
from deder_reasoner_node.configuration_reasoner import ReasonerConfig
from deder_training.learning import distill
from deder_training.learning.model_sizes import build_reasoning_policy
from deder_training.learning.threads import resolve_threads
from deder_training.learning.tokenization import tokenizer_from_records
threads_arg, records_path, steps = sys.argv[1], sys.argv[2], int(sys.argv[3])
threads = resolve_threads(threads_arg)
torch.set_num_threads(threads)
if records_path:
    records = [json.loads(l) for l in open(records_path) if l.strip()]
else:
    from deder_training.data.synthetic_steps import synthetic_records
    records = synthetic_records(n_episodes=40, seed=0)
policy = build_reasoning_policy("tiny", tokenizer_from_records(records), ReasonerConfig(prompt_length=8), 0).train()
opt = torch.optim.AdamW([p for p in policy.parameters() if p.requires_grad], lr=1e-3)
times = []
for step in range(steps + 2):
    rng = random.Random(step)
    batch = rng.sample(range(len(records)), 8)
    t0 = time.perf_counter()
    terms = distill.reasoner_terms(policy, records, batch, rng)
    opt.zero_grad(set_to_none=True)
    terms["loss"].backward()
    opt.step()
    if step >= 2:
        times.append(time.perf_counter() - t0)
print(json.dumps({"threads": threads, "s_per_step": sum(times) / len(times)}))
"""


def run_child(threads: str, records: str, steps: int) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, threads, records, str(steps)], capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--records", default="", help="a D_Rtn records.jsonl (default: synthetic steps)")
    parser.add_argument("--steps", type=int, default=12, help="timed Φ_R steps per setting (default 12)")
    args = parser.parse_args()
    print(f"{os.cpu_count()} cores; load average {os.getloadavg()[0]:.2f} at start")
    for loaded in (False, True):
        burner = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if loaded else None
        try:
            if burner is not None:
                time.sleep(1.0)  # let the burner take its core before the child samples the load
            for threads in ("1", "2", "auto"):
                result = run_child(threads, args.records, args.steps)
                print(f"{'one core busy' if loaded else 'quiet':>13}  --threads {threads:>4} -> "
                      f"{result['threads']} threads: {result['s_per_step']:.2f} s/step "
                      f"(load average {os.getloadavg()[0]:.2f})", flush=True)
        finally:
            if burner is not None:
                burner.kill()
                burner.wait()


if __name__ == "__main__":
    main()
