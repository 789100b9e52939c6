"""Trains Φ_R then Φ_P on synthetic rows for ``tests/test_workers.py``, under torchrun or alone.

python tests/dp_train.py OUT [--steps N] [--grad-accum K]: the main process writes OUT/weights.safetensors
(both policies' final weights) beside the loops' checkpoints under OUT/run.
"""

import argparse
import json

import torch
from deder_reasoner_node.configuration_reasoner import ReasonerConfig
from safetensors.torch import save_file

from deder_training.data.synthetic_steps import synthetic_records
from deder_training.learning import workers
from deder_training.learning.distill import DistillConfig, train_planning_policy, train_reasoning_policy


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("out")
    parser.add_argument("--steps", type=int, default=4)
    parser.add_argument("--grad-accum", type=int, default=1)
    parser.add_argument("--float64", action="store_true", help="build and train in float64 (exact comparisons)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    if args.float64:
        torch.set_default_dtype(torch.float64)
    rows = synthetic_records(n_episodes=6, seed=2)
    config = DistillConfig(reasoner_steps=args.steps, planner_steps=args.steps, copy_pretrain_steps=2, batch_size=6,
                           planner_batch_size=8, lr=3e-3, log_every=1, save_every=2, progress=False,
                           output_dir=f"{args.out}/run", grad_accum=args.grad_accum,
                           reasoner=ReasonerConfig(prompt_length=4, max_new_tokens=12, contrastive_weight=1.0))
    reasoner = train_reasoning_policy(rows, config)
    planner = train_planning_policy(rows, reasoner, config)
    team = workers.current()
    if team.main:
        tensors = {f"reasoner.{k}": v.detach().clone() for k, v in reasoner.state_dict().items()}
        tensors.update({f"planner.{k}": v.detach().clone() for k, v in planner.state_dict().items()})
        save_file(tensors, f"{args.out}/weights.safetensors")
        with open(f"{args.out}/metrics.json", "w") as f:
            json.dump({"world": team.world, "reasoner": reasoner.metrics, "planner": planner.metrics}, f)
    team.barrier()
    workers.finish()


if __name__ == "__main__":
    main()
