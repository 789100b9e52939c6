"""Graph-test harness (a uniquely named module: several ``conftest`` modules exist in this repo): tiny
untrained checkpoints built from config (plan equality holds for any weights) and node processes."""

from __future__ import annotations

import random
import subprocess
import sys
from pathlib import Path

import yaml

NODE_MODULES = {
    "kg_node": "deder_kg_node.kg_node",
    "reasoner_node": "deder_reasoner_node.reasoner_node",
    "planner_node": "deder_planner_node.planner_node",
}


def simulator_texts(n_tasks: int = 4, seed: int = 0) -> list[str]:
    """Task, observation and plan text of a few simulator episodes: the tiny tokenizer's vocabulary."""
    from deder_training.sim.env import AlfredEnv
    from deder_training.sim.procgen import generate_tasks

    rng = random.Random(seed)
    texts: list[str] = []
    for task in generate_tasks(n_tasks, seed):
        env = AlfredEnv(task, max_steps=12)
        texts.append(env.reset())
        for _ in range(10):
            plans = env.admissible_plans()
            texts += plans
            result = env.step(rng.choice(plans))
            texts.append(result.observation)
            if result.done:
                break
    return texts


def scramble(module, std: float, seed: int) -> None:
    """Redraw every weight matrix with a larger spread: an untrained T5 emits EOS at once, which would
    make every rationale empty and every plan the same; scrambled weights make outputs input-sensitive."""
    import torch

    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for param in module.parameters():
            if param.dim() >= 2:
                param.copy_(torch.randn(param.shape, generator=gen) * std)


def build_tiny_checkpoint(root: Path, seed: int = 0, max_new_tokens: int = 8) -> Path:
    """A DederPolicy checkpoint of tiny random (untrained) models built from config.

    Short decoding budgets keep the graph tests fast on 2 cores; equality of plans holds for any setting.
    """
    import torch
    from deder_kg_node.graph import KGConfig

    from deder_training.evaluation.policy_dir import write_policy_dir
    from deder_training.learning.model_sizes import build_planning_policy, build_reasoning_policy
    from deder_training.learning.tokenization import train_domain_tokenizer

    torch.set_num_threads(1)
    tokenizer = train_domain_tokenizer(simulator_texts())
    from deder_planner_node.configuration_planner import PlannerConfig
    from deder_reasoner_node.configuration_reasoner import ReasonerConfig

    reasoner = build_reasoning_policy("tiny", tokenizer, ReasonerConfig(max_new_tokens=max_new_tokens), seed=seed)
    planner = build_planning_policy("tiny", tokenizer, PlannerConfig(max_new_tokens=max_new_tokens, max_input_tokens=256),
                                    seed=seed + 1)
    scramble(reasoner, 0.3, seed)
    scramble(planner, 0.3, seed + 1)
    # The lexical encoder keeps the KG stage cheap on 2 cores; equality of plans holds for either encoder.
    write_policy_dir(root, reasoner, planner, KGConfig(encoder="lexical", delta=0.1, top_k=24))
    return root


def run_node_once(module: str, node: str, params: dict, env: dict[str, str], tmp: Path,
                  timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    """Start one node process with ``params`` and wait for it to exit (start-up failures do)."""
    params_file = tmp / f"{node}.yaml"
    params_file.write_text(yaml.safe_dump({node: {"ros__parameters": params}}))
    argv = [sys.executable, "-m", module, "--ros-args", "--params-file", str(params_file)]
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return subprocess.CompletedProcess(argv, proc.returncode, out, "")
