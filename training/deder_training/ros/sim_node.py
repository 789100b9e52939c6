"""The simulator in the loop: a node that publishes each episode's task and observations and executes
every plan the stack answers with, so the whole ROS stack is evaluated closed-loop.

The episode loop is ``deder_training.evaluation.harness.evaluate`` itself, driven through ``RosPolicy`` (a
Policy whose ``act`` is a round trip through the graph), so closed-loop SR/GC are computed by exactly
the code that scores the in-process policy.

Usage: ``python -m deder_training.ros.sim_node --tasks 10 --seed 0 --out result.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any

from deder_msgs_py.serving import DEFAULT_MAX_STEPS

from deder_training.ros.graph_client import GraphTimeout, StackClient
from deder_training.ros.sim_tasks import add_task_arguments, make_tasks, tasks_from_args

__all__ = ["RosPolicy", "add_task_arguments", "build_parser", "main", "make_tasks", "run_closed_loop", "tasks_from_args"]


class RosPolicy:
    """The Policy interface over the graph: reset publishes the task, act publishes o_t, waits for a_t."""

    def __init__(self, client: StackClient, step_timeout_s: float = 60.0) -> None:
        self.client = client
        self.step_timeout_s = step_timeout_s
        self.episode = -1
        self.step = 0
        self.latencies_ms: list[float] = []  # observation publish -> plan receipt
        self.held_goal: str | None = None  # the stack's goal at the last step (KnowledgeGraph.task)

    def reset(self, task_description: str) -> None:
        """Start a new episode in the stack."""
        self.episode = self.client.start_episode(task_description)
        self.step = 0
        self.held_goal = None

    def act(self, observation: str) -> str:
        """Send o_t and return the stack's a_t for this (episode, step).

        Raises:
            GraphTimeout: the stack did not answer in ``step_timeout_s``.
        """
        sent = self.client.publish_observation(observation)
        reply = self.client.wait_reply(self.episode, self.step, self.step_timeout_s)
        self.latencies_ms.append((reply.received - sent) * 1000.0)
        self.held_goal = self.client.held_goal(self.episode, self.step) or self.held_goal
        self.step += 1
        return reply.plan


def _plain(value: Any) -> Any:
    """JSON-ready form of an evaluation result (dataclasses, tuples, nested dicts)."""
    if is_dataclass(value):
        return _plain(asdict(value))
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def run_closed_loop(tasks: list, seeds: list[int], max_steps: int, step_timeout_s: float = 60.0,
                    stack_timeout_s: float = 60.0, executor: str = "agent") -> tuple[Any, list[float]]:
    """Evaluate ``tasks`` through the running stack; returns the EvalResult and per-step latencies. The
    ``agent`` executor grounds each plan with the goal the stack published on ``/deder/kg``."""
    from deder_training.evaluation.harness import evaluate

    client = StackClient("deder_sim")
    try:
        client.wait_for_stack(stack_timeout_s)
        policy = RosPolicy(client, step_timeout_s)
        result = evaluate(lambda task, seed: policy, tasks, seeds, max_steps, desc="closed loop", executor=executor)
        return result, policy.latencies_ms
    finally:
        client.close()


def build_parser() -> argparse.ArgumentParser:
    """Arguments of the simulator node: TaskOptions' generated flags (sim_tasks, also ``deder up --sim``'s)
    and its own ``--out``."""
    parser = argparse.ArgumentParser(prog="deder_sim", description=__doc__.split("\n\n")[0])
    add_task_arguments(parser)
    parser.add_argument("--out", type=Path, help="write the SR/GC result as JSON here")
    return parser


def summary_line(result: Any) -> str:
    """``SR 40.0 ± 0.0 %  GC 55.0 ± 0.0 %  (10 tasks x 1 seed)`` from an EvalResult."""
    return (f"SR {result.sr_mean:.1f} ± {result.sr_std:.1f} %  GC {result.gc_mean:.1f} ± {result.gc_std:.1f} %  "
            f"({result.n_tasks} tasks x {len(result.seeds)} seed)")


def main(argv: list[str] | None = None) -> int:
    """Run the closed loop and print SR/GC; exit code 1 when the stack never answered."""
    args = build_parser().parse_args(argv)
    try:
        tasks = tasks_from_args(args)
    except (FileNotFoundError, ValueError, KeyError) as err:
        print(f"deder_sim: cannot load tasks: {err}", file=sys.stderr)
        return 2
    try:
        result, latencies = run_closed_loop(tasks, [args.seed], args.max_steps or DEFAULT_MAX_STEPS, args.step_timeout,
                                            executor=args.executor or "agent")
    except GraphTimeout as err:
        print(f"deder_sim: {err}", file=sys.stderr)
        return 1
    print(summary_line(result), flush=True)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"result": result.summary(), "episodes": _plain(result.episodes),
                                        "executor": args.executor or "agent", "latencies_ms": latencies}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
