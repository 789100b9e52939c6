"""Simulator throughput on one core: ``AlfredEnv.step`` calls per second.

Command streams are prepared first (not timed): for each procedurally generated task, a seeded random
walk over ``admissible_commands()`` mixed with Table A.6 plans and some invalid strings. The timed part
replays the streams: ``reset()`` then every ``step()``, which includes goal checks and text rendering.

    .venv/bin/python benchmarks/bench_sim.py [--tasks 40] [--steps 50] [--repeat 5] [--seed 0]
"""

from __future__ import annotations

import argparse
import os
import random
import time

from deder_msgs_py.serving import DEFAULT_MAX_STEPS

from deder_training.sim.env import AlfredEnv
from deder_training.sim.procgen import generate_tasks

TARGET_STEPS_PER_S = 5000
PLANS = ("GotoLocation CounterTop", "GotoLocation Fridge", "OpenObject Fridge", "PickupObject Apple CounterTop",
         "PutObject Apple Fridge", "GotoLocation Desk", "ToggleObject DeskLamp", "HeatObject Mug Microwave")
BAD = ("fly to the moon", "take unicorn 1 from desk 1", "PickupObject")


def command_streams(tasks, steps: int, seed: int) -> list[list[str]]:
    """A seeded mix of admissible instance commands (80%), plans (15%) and bad strings (5%) per task."""
    rng = random.Random(seed)
    streams = []
    for task in tasks:
        env = AlfredEnv(task, max_steps=steps)
        env.reset()
        stream = []
        for _ in range(steps):
            roll = rng.random()
            if roll < 0.80:
                command = rng.choice(env.admissible_commands())
            elif roll < 0.95:
                command = rng.choice(PLANS)
            else:
                command = rng.choice(BAD)
            stream.append(command)
            if env.step(command).done:
                break
        streams.append(stream)
    return streams


def main() -> None:
    """Print steps/second for the replayed streams."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", type=int, default=40, help="procedural tasks (default 40)")
    parser.add_argument("--steps", type=int, default=DEFAULT_MAX_STEPS,
                        help=f"steps per episode (default {DEFAULT_MAX_STEPS}, ALFWorld's step cap)")
    parser.add_argument("--repeat", type=int, default=5, help="timed passes over all streams (default 5)")
    parser.add_argument("--seed", type=int, default=0, help="task and command seed (default 0)")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core, as the target is stated
    tasks = generate_tasks(args.tasks, seed=args.seed)
    streams = command_streams(tasks, args.steps, args.seed)
    envs = [AlfredEnv(t, max_steps=args.steps) for t in tasks]
    total, resets = 0, 0
    start = time.perf_counter()
    for _ in range(args.repeat):
        for env, stream in zip(envs, streams, strict=True):
            env.reset()
            resets += 1
            for command in stream:
                env.step(command)
            total += len(stream)
    elapsed = time.perf_counter() - start
    rate = total / elapsed
    print(f"{total} steps + {resets} resets in {elapsed:.3f} s on one core: {rate:,.0f} steps/s "
          f"(target >= {TARGET_STEPS_PER_S:,}: {'met' if rate >= TARGET_STEPS_PER_S else 'NOT met'})")


if __name__ == "__main__":
    main()
