"""Seconds per Φ_R optimizer step with 1 process against N data-parallel torchrun workers (gloo, CPU).

Every configuration trains the same tiny Φ_R on the same global batches (``--batch-size`` anchors a
step, the pipeline's 8) from a D_Rtn ``records.jsonl`` (or synthetic steps); one process runs with ``--threads`` torch
threads, N workers with ``--threads // N`` each (the pipeline's ``--threads auto`` split). Prints one
line per configuration and the speed-up; ``--json FILE`` writes them too.

Run alone on the machine: ``.venv/bin/python benchmarks/bench_data_parallel.py --records
RUN/kg/records.jsonl [--workers 1 2] [--steps 20] [--warmup 3] [--threads 2]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time


def worker(args: argparse.Namespace) -> None:
    """Inside torchrun (or alone): train ``warmup + steps`` Φ_R steps, the main process prints timings."""
    import torch
    from deder_reasoner_node.configuration_reasoner import ReasonerConfig

    from deder_training.learning import distill, workers
    from deder_training.pipeline import read_jsonl

    torch.set_num_threads(args.threads_each)
    if args.records:
        records = read_jsonl(args.records)
    else:
        from deder_training.data.synthetic_steps import synthetic_records

        records = synthetic_records(n_episodes=12, seed=0)
    team = workers.current()
    stamps: list[float] = []

    class Clock(distill.DistillConfig):  # a log hook: lr_at is called once per step, before its work
        def lr_at(self, step: int, steps: int) -> float:
            stamps.append(time.perf_counter())
            return super().lr_at(step, steps)

    config = Clock(reasoner_steps=args.warmup + args.steps, batch_size=args.batch_size, progress=False,
                   reasoner=ReasonerConfig(prompt_length=8), log_every=10**9, save_every=10**9)
    distill.train_reasoning_policy(records, config)
    stamps.append(time.perf_counter())
    if team.main:
        timed = stamps[args.warmup :]
        print(json.dumps({"workers": team.world, "threads_each": args.threads_each,
                          "s_per_step": (timed[-1] - timed[0]) / (len(timed) - 1)}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--records", help="a D_Rtn records.jsonl (e.g. runs/default/kg/records.jsonl; default: "
                                           "synthetic steps, shorter than D_Rtn's)")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="worker counts to time (default 1 2)")
    parser.add_argument("--steps", type=int, default=20, help="timed optimizer steps (default 20)")
    parser.add_argument("--warmup", type=int, default=3, help="untimed steps first (default 3)")
    parser.add_argument("--threads", type=int, default=2, help="torch threads in all (default 2)")
    parser.add_argument("--batch-size", type=int, default=8, help="global anchors per step (default 8)")
    parser.add_argument("--json", help="also write the figures to this file")
    parser.add_argument("--threads-each", type=int, help=argparse.SUPPRESS)  # set for the workers
    args = parser.parse_args()
    if args.threads_each is not None:
        worker(args)
        return
    rows = []
    for n in args.workers:
        each = max(1, args.threads // n)
        records = ["--records", args.records] if args.records else []
        script = [os.path.abspath(__file__), *records, "--steps", str(args.steps), "--warmup", str(args.warmup),
                  "--batch-size", str(args.batch_size), "--threads-each", str(each)]
        launcher = [sys.executable] if n == 1 else [sys.executable, "-m", "torch.distributed.run", "--standalone",
                                                    f"--nproc_per_node={n}"]
        env = {**os.environ, "OMP_NUM_THREADS": str(each), "HF_HUB_OFFLINE": "1"}
        start = time.perf_counter()
        done = subprocess.run([*launcher, *script], env=env, capture_output=True, text=True)
        if done.returncode != 0:
            sys.exit(f"{n} workers failed:\n{done.stderr[-3000:]}")
        row = json.loads([line for line in done.stdout.splitlines() if line.startswith("{")][-1])
        row["wall_s"] = round(time.perf_counter() - start, 1)
        rows.append(row)
        print(f"{n} worker(s) x {each} thread(s): {row['s_per_step']:.3f} s / step "
              f"(whole run {row['wall_s']} s incl. start-up)", flush=True)
    base = rows[0]["s_per_step"]
    for row in rows[1:]:
        print(f"speed-up of {row['workers']} workers over {rows[0]['workers']}: {base / row['s_per_step']:.2f}x")
    print(f"load average (1 min) at the end: {os.getloadavg()[0]:.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows, "records": args.records, "batch_size": args.batch_size}, f, indent=2)


if __name__ == "__main__":
    main()
