"""``deder bag record`` / ``deder bag play``: standard rosbag2 bags (MCAP, metadata v9, each connection's
message definition stored) of simulator episodes or of the live graph's typed topics, and their replay
through the DeDer graph with a step-by-step plan comparison. Old bags whose /deder/kg, /deder/rationales
and /deder/plan_info are JSON in std_msgs/String (schema version 1) still read and play."""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from pathlib import Path

from deder_training.arg_types import positive_int


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``bag record`` and ``bag play``."""
    p = subparsers.add_parser("bag", help="record simulator episodes or the live graph as rosbag2 bags, or replay "
                              "one into the graph", description=__doc__)
    sub = p.add_subparsers(dest="bag_command", metavar="{record,play}", required=True)

    rec = sub.add_parser("record", help="roll out episodes and write /deder/task, /deder/observation, "
                         "/deder/reference_plan to a new bag directory (--live: record the running graph)",
                         description="Roll out tasks in the simulator (no ROS graph needed) and write a bag of "
                         "std_msgs/String topics. With --live, record the running stack's topics instead "
                         "(/deder/task, /deder/observation, /deder/plan and the typed /deder/kg, "
                         "/deder/rationales, /deder/plan_info) until Ctrl-C or --duration.")
    rec.add_argument("--out", type=Path, required=True, help="bag directory to create (must not exist)")
    rec.add_argument("--live", action="store_true",
                     help="record the DeDer topics of the graph running in this ROS domain (the simulator "
                     "options below are then ignored)")
    rec.add_argument("--duration", type=float,
                     help="with --live: seconds to record (default: until Ctrl-C)")
    rec.add_argument("--policy", default="expert",
                     help="'expert' (rule-based, default) or a trained policy (DederPolicy dir or pipeline run)")
    rec.add_argument("--tasks", type=positive_int, default=5, help="number of tasks (default 5)")
    rec.add_argument("--seed", type=int, default=0, help="task-generation seed (default 0)")
    rec.add_argument("--tasks-file", type=Path, help="take tasks from this JSONL (deder_training.data.task_io)")
    rec.add_argument("--categories", type=Path, help="take tasks from a saved categories directory")
    rec.add_argument("--category", default="seen", help="with --categories: which one (default seen)")
    rec.add_argument("--max-steps", type=positive_int, default=30, help="step limit per episode (default 30)")
    rec.add_argument("--period", type=float, default=0.5, help="seconds between recorded steps (default 0.5)")
    rec.set_defaults(func=run_record)

    play = sub.add_parser("play", help="publish a bag into the graph and compare the stack's plans with the bag's",
                          description="Replay a bag's /deder/task and /deder/observation; print, step by step, "
                          "the recorded plan (/deder/reference_plan, else the recorded stack's /deder/plan_info "
                          "or /deder/plan) against the plan the stack publishes now. Plays simulator bags, "
                          "bags of the live graph (typed topics) and old JSON bags alike.")
    play.add_argument("bag", type=Path, help="bag directory (metadata.yaml + .mcap)")
    play.add_argument("--mode", choices=("lockstep", "timed"), default="lockstep",
                      help="lockstep: next observation after each plan (default); timed: recorded timing")
    play.add_argument("--rate", type=float, default=1.0, help="timed mode: playback speed factor (default 1.0)")
    play.add_argument("--checkpoint", type=Path,
                      help="bring up a stack on this DederPolicy checkpoint for the replay "
                           "(default: use the stack already running in this ROS domain)")
    play.add_argument("--step-timeout", type=float, default=60.0, help="seconds to wait for one plan (default 60)")
    play.add_argument("--out", type=Path, help="write the step-by-step report as JSON here")
    play.add_argument("--record", type=Path, metavar="OUT",
                      help="also record the stack's answers during the replay into this new bag directory "
                      "(typed /deder/kg, /deder/rationales, /deder/plan_info, plus /deder/task, "
                      "/deder/observation, /deder/plan; each with its message definition)")
    play.set_defaults(func=run_play)


def policy_factory(spec: str):  # noqa: ANN201 - returns a callable task -> Policy
    """``expert`` -> the rule-based expert per task; a directory -> one DederPolicy for all tasks."""
    if spec == "expert":
        from deder_training.ros.bag_record import expert_policy

        return expert_policy
    from deder_training.evaluation.policy_dir import load_policy

    policy = load_policy(spec)
    return lambda task: policy


def run_record(args: argparse.Namespace) -> int:
    """Record the bag and print where it went."""
    from deder_training.ros.bag_record import record
    from deder_training.ros.sim_node import tasks_from_args

    if args.out.exists():
        print(f"deder bag record: {args.out} exists; bags are never overwritten", file=sys.stderr)
        return 2
    if args.live:
        return run_record_live(args)
    if args.duration is not None:
        print("deder bag record: --duration applies only with --live", file=sys.stderr)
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


def run_record_live(args: argparse.Namespace) -> int:
    """Record the running graph until Ctrl-C or --duration and print what was written."""
    from deder_training.ros.graph_client import GraphTimeout
    from deder_training.ros.graph_recorder import RecorderError, record_live

    if args.duration is not None and args.duration <= 0:
        print(f"deder bag record: --duration must be > 0 seconds, got {args.duration}", file=sys.stderr)
        return 2
    try:
        counts = record_live(args.out, args.duration, on_ready=lambda: print(
            f"recording the DeDer topics to {args.out}; Ctrl-C stops", flush=True))
    except (GraphTimeout, RecorderError) as err:
        print(f"deder bag record: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("deder bag record: stopped before the stack was found; no bag written", file=sys.stderr)
        return 130
    print(f"wrote {args.out}: " + ", ".join(f"{topic} {n}" for topic, n in counts.items()))
    return 0


def run_play(args: argparse.Namespace) -> int:
    """Replay the bag (bringing up a stack if asked) and print the comparison."""
    from deder_msgs_py.schemas import PayloadError

    from deder_training.ros.bag_io import BagError, read_bag
    from deder_training.ros.bag_play import format_report, play_bag, report_json
    from deder_training.ros.graph_client import GraphTimeout
    from deder_training.ros.graph_recorder import RecorderError

    if not (args.bag / "metadata.yaml").is_file():
        print(f"deder bag play: {args.bag} is not a rosbag2 directory (no metadata.yaml)", file=sys.stderr)
        return 2
    if args.record is not None and args.record.exists():
        print(f"deder bag play: --record {args.record} exists; bags are never overwritten", file=sys.stderr)
        return 2
    try:
        read_bag(args.bag)  # refuse an unreadable bag before a stack is brought up for it
    except (BagError, PayloadError) as err:
        print(f"deder bag play: cannot read the bag: {err}", file=sys.stderr)
        return 1
    stack = contextlib.nullcontext()
    if args.checkpoint:
        from deder_training.ros.bringup import Bringup, stack_overrides

        stack = Bringup(overrides=stack_overrides(args.checkpoint))  # brought up (and stopped) by `with`
    try:
        with stack:
            reports = play_bag(args.bag, args.mode, args.rate, args.step_timeout, record=args.record)
    except (GraphTimeout, RecorderError, BagError, PayloadError) as err:
        print(f"deder bag play: {err}", file=sys.stderr)
        return 1
    print(format_report(reports))
    if args.record is not None:
        print(f"recorded the stack's answers to {args.record}")
    if args.out:
        args.out.write_text(json.dumps(report_json(reports), indent=2))
    return 0
