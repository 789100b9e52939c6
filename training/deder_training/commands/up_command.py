"""``deder up``: bring up kg_node, reasoner_node and planner_node on a pip-only install (no ``ros2
launch``), optionally with the simulator in the loop to evaluate N tasks closed-loop through ROS.

reasoner_node and planner_node are managed nodes: both are configured (checkpoints loaded and checked)
before either is activated, so a bad checkpoint stops the bring-up before anything is served."""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import time
from pathlib import Path

from deder_msgs_py.serving import serving_line


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``up`` subcommand."""
    p = subparsers.add_parser(
        "up", help="start the three DeDer nodes (Ctrl-C stops them); --sim evaluates tasks closed-loop",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Example: deder up --checkpoint runs/default --sim --tasks 10  (make pipeline's output)\n"
               "ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE are taken from the environment.",
    )
    p.add_argument("--checkpoint", type=Path, required=True,
                   help="a DederPolicy directory (serving.json, kg_config.json, reasoner/, planner/), e.g. the "
                        "runs/default/seed0/policy that `deder pipeline` exports; the nodes serve it as its "
                        "serving.json says")
    p.add_argument("--single-process", action="store_true",
                   help="run the three nodes in one process (one torch runtime: less resident memory)")
    p.add_argument("--log-dir", type=Path, help="write each node's log here (default: a temporary directory)")
    p.add_argument("--set", action="append", default=[], metavar="NODE.PARAM=VALUE",
                   help="override a node parameter, e.g. planner_node.num_beams=1 (repeatable; a serving key "
                        "overrides the policy's serving.json and is printed, and with --sim written to --out)")
    p.add_argument("--sim", action="store_true", help="also run the simulator node and print SR/GC, then stop")
    from deder_training.ros.sim_node import add_task_arguments

    add_task_arguments(p)
    p.add_argument("--out", type=Path, help="with --sim: write the SR/GC result as JSON here")
    p.set_defaults(func=run)


def parse_sets(items: list[str]) -> dict[str, dict[str, object]]:
    """``["planner_node.num_beams=1"]`` -> ``{"planner_node": {"num_beams": 1}}`` (YAML-typed values)."""
    import yaml

    out: dict[str, dict[str, object]] = {}
    for item in items:
        key, sep, value = item.partition("=")
        node, dot, param = key.partition(".")
        if not sep or not dot or not node or not param:
            raise SystemExit(f"deder up: --set expects NODE.PARAM=VALUE, got {item!r}")
        out.setdefault(node, {})[param] = yaml.safe_load(value)
    return out


def served_by_the_stack(serving: object, sets: dict[str, dict[str, object]],
                        max_steps: int | None) -> tuple[object, dict]:
    """The serving the nodes run (the policy's serving.json with the serving keys ``--set`` gives its nodes,
    and the simulator's ``--max-steps``) and the overrides that changed something."""
    from deder_ros_common.serving_params import NODE_KEYS

    given = {key: value for node, params in sets.items() for key, value in params.items()
             if key in NODE_KEYS.get(node, ())}
    return serving.overridden({**given, "max_steps": max_steps or given.get("max_steps")}, "deder up --set")


def record_serving(out: Path, serving: object, changed: dict) -> None:
    """Add what was served to the simulator's result file."""
    import json

    result = json.loads(out.read_text())
    out.write_text(json.dumps({**result, "serving": serving.to_dict(), "serving_overrides": changed}, indent=2))


def _interrupt(signum: int, frame: object) -> None:
    """The first Ctrl-C / SIGTERM: from now on a repeat only waits for the stop (no traceback)."""
    signal.signal(signal.SIGTERM, _already_stopping)
    signal.signal(signal.SIGINT, _already_stopping)
    raise KeyboardInterrupt


def _already_stopping(signum: int, frame: object) -> None:
    """A second Ctrl-C / SIGTERM while the nodes are being stopped: let the stop finish (no traceback)."""
    print("deder up: already stopping; waiting for the nodes to exit", file=sys.stderr, flush=True)


def _sim_command(args: argparse.Namespace, max_steps: int) -> list[str]:
    """argv of the simulator node for ``--sim``."""
    sim = [sys.executable, "-m", "deder_training.ros.sim_node", "--tasks", str(args.tasks),
           "--seed", str(args.seed), "--max-steps", str(max_steps),
           "--step-timeout", str(args.step_timeout), "--category", args.category]
    for flag, value in (("--out", args.out), ("--tasks-file", args.tasks_file), ("--categories", args.categories)):
        if value:
            sim += [flag, str(value)]
    return sim


def run(args: argparse.Namespace) -> int:
    """Start the stack, wait for Ctrl-C (or the simulator), stop every node cleanly."""
    from deder_training.ros.bringup import Bringup
    from deder_training.ros.layout import node_overrides
    from deder_training.ros.lifecycle_client import LifecycleError

    parts, overrides = node_overrides(args.checkpoint)
    sets = parse_sets(args.set)
    for node, params in sets.items():
        overrides.setdefault(node, {}).update(params)
    serving, changed = served_by_the_stack(parts.serving, sets, args.max_steps if args.sim else None)
    print(serving_line("deder up", parts.root, serving, changed), flush=True)
    # SIGTERM (systemd, docker stop) takes the same clean path as Ctrl-C: the nodes live in their own
    # sessions and would otherwise outlive this process.
    signal.signal(signal.SIGTERM, _interrupt)
    signal.signal(signal.SIGINT, _interrupt)
    stack = Bringup(overrides=overrides, single_process=args.single_process, log_dir=args.log_dir)
    code = 0
    proc = None
    try:
        try:
            stack.start()  # starts the nodes, configures both managed ones, then activates them
        except LifecycleError as err:  # the children are stopped already
            print(f"deder up: error: {err}", file=sys.stderr, flush=True)
            code = 1
        else:
            if stack.failed():
                pass  # a node exited while coming up: reported below with its log
            elif args.sim:
                proc = subprocess.Popen(_sim_command(args, serving.max_steps))
                while proc.poll() is None:
                    if stack.failed():
                        proc.terminate()
                        break
                    time.sleep(0.2)  # supervising children, not waiting on the graph
                code = proc.wait()
                if code == 0 and args.out:
                    record_serving(args.out, serving, changed)
            else:
                print(f"deder up: nodes running (pids {stack.pids()}); Ctrl-C to stop", flush=True)
                while not stack.failed():
                    time.sleep(0.5)
            failed = stack.failed()
            if failed:
                for name, rc in failed.items():
                    print(f"deder up: {name} exited with code {rc}:\n{stack.log_text(name)[-2000:]}", file=sys.stderr)
                code = code or 1
    except KeyboardInterrupt:
        print("deder up: stopping", flush=True)
    finally:
        signal.signal(signal.SIGTERM, _already_stopping)
        signal.signal(signal.SIGINT, _already_stopping)
        if proc is not None and proc.poll() is None:
            proc.terminate()
            proc.wait()
        codes = stack.stop()
    print(f"deder up: stopped ({', '.join(f'{n}={c}' for n, c in codes.items())})", flush=True)
    return code
