"""``deder bag record`` / ``deder bag play``: standard rosbag2 bags (MCAP, metadata v9, std_msgs/String)
of simulator episodes, and their replay through the DeDer graph with a step-by-step plan comparison."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from deder_training.arg_types import positive_int


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``bag record`` and ``bag play``."""
    p = subparsers.add_parser("bag", help="record simulator episodes as rosbag2 bags, or replay one into the graph",
                              description=__doc__)
    sub = p.add_subparsers(dest="bag_command", metavar="{record,play}", required=True)

    rec = sub.add_parser("record", help="roll out episodes and write /deder/task, /deder/observation, "
                         "/deder/reference_plan to a new bag directory",
                         description="Roll out tasks in the simulator (no ROS graph needed) and write a bag.")
    rec.add_argument("--out", type=Path, required=True, help="bag directory to create (must not exist)")
    rec.add_argument("--policy", default="expert",
                     help="'expert' (rule-based, default) or a trained policy (DederPolicy dir or pipeline run)")
    rec.add_argument("--tasks", type=positive_int, default=5, help="number of tasks (default 5)")
    rec.add_argument("--seed", type=int, default=0, help="task-generation seed (default 0)")
    rec.add_argument("--tasks-file", type=Path, help="take tasks from this JSONL (deder_training.task_io)")
    rec.add_argument("--categories", type=Path, help="take tasks from a saved categories directory")
    rec.add_argument("--category", default="seen", help="with --categories: which one (default seen)")
    rec.add_argument("--max-steps", type=positive_int, default=30, help="step limit per episode (default 30)")
    rec.add_argument("--period", type=float, default=0.5, help="seconds between recorded steps (default 0.5)")
    rec.set_defaults(func=run_record)

    play = sub.add_parser("play", help="publish a bag into the graph and compare the stack's plans with the bag's",
                          description="Replay a bag's tasks and observations; print recorded vs published plans.")
    play.add_argument("bag", type=Path, help="bag directory (metadata.yaml + .mcap)")
    play.add_argument("--mode", choices=("lockstep", "timed"), default="lockstep",
                      help="lockstep: next observation after each plan (default); timed: recorded timing")
    play.add_argument("--rate", type=float, default=1.0, help="timed mode: playback speed factor (default 1.0)")
    play.add_argument("--checkpoint", type=Path,
                      help="bring up a stack on this DederPolicy checkpoint for the replay "
                           "(default: use the stack already running in this ROS domain)")
    play.add_argument("--step-timeout", type=float, default=60.0, help="seconds to wait for one plan (default 60)")
    play.add_argument("--out", type=Path, help="write the step-by-step report as JSON here")
    play.set_defaults(func=run_play)


def policy_factory(spec: str):  # noqa: ANN201 - returns a callable task -> Policy
    """``expert`` -> the rule-based expert per task; a directory -> one DederPolicy for all tasks."""
    if spec == "expert":
        from deder_training.ros.bag_record import expert_policy

        return expert_policy
    from deder_training.ros.layout import load_policy

    policy = load_policy(spec)
    return lambda task: policy


def run_record(args: argparse.Namespace) -> int:
    """Record the bag and print where it went."""
    from deder_training.ros.bag_record import record
    from deder_training.ros.sim_node import tasks_from_args

    if args.out.exists():
        print(f"deder bag record: {args.out} exists; bags are never overwritten", file=sys.stderr)
        return 2
    try:
        tasks = tasks_from_args(args)
    except (FileNotFoundError, ValueError, KeyError) as err:
        print(f"deder bag record: cannot load tasks: {err}", file=sys.stderr)
        return 2
    path, episodes = record(args.out, tasks, policy_factory(args.policy), args.max_steps, args.period,
                            "expert" if args.policy == "expert" else str(args.policy))
    won = sum(e.won for e in episodes)
    steps = sum(len(e.observations) for e in episodes)
    print(f"wrote {path}: {len(episodes)} episodes, {steps} steps, {won} won")
    return 0


def run_play(args: argparse.Namespace) -> int:
    """Replay the bag (bringing up a stack if asked) and print the comparison."""
    from deder_training.ros.bag_play import format_report, play_bag, report_json
    from deder_training.ros.graph import GraphTimeout

    if not (args.bag / "metadata.yaml").is_file():
        print(f"deder bag play: {args.bag} is not a rosbag2 directory (no metadata.yaml)", file=sys.stderr)
        return 2
    stack = None
    if args.checkpoint:
        from deder_training.ros.bringup import Bringup, stack_overrides

        stack = Bringup(overrides=stack_overrides(args.checkpoint)).start()
    try:
        reports = play_bag(args.bag, args.mode, args.rate, args.step_timeout)
    except GraphTimeout as err:
        print(f"deder bag play: {err}", file=sys.stderr)
        return 1
    finally:
        if stack:
            stack.stop()
    print(format_report(reports))
    if args.out:
        args.out.write_text(json.dumps(report_json(reports), indent=2))
    return 0
