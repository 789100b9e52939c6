"""``deder games``: SR/GC of a policy on real ALFWorld games (e.g. the 140 solvable valid_seen ones)."""

from __future__ import annotations

import argparse
from pathlib import Path

from deder_training.arg_types import distinct
from deder_training.commands.eval_command import (
    add_scale_out_flags,
    add_serving_flags,
    policy_and_scale_out,
    served_policy,
)

DESCRIPTION = """\
Evaluate a policy on real ALFWorld game files (game.tw-pddl: the real initial state of every object),
with ALFWorld's 50-step cap, once with the templated ALFWorld goal and once with a human ALFRED
annotation as the task description. Unsolvable games (by the engine's own flag) are skipped and counted.
Example:
  deder games --policy runs/default/seed0/policy --split ../shared/data/alfworld/json_2.1.1/valid_seen"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("games", help="evaluate a policy on real ALFWorld games (templated and human goals)",
                       description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", required=True, help="expert | random | <policy dir with reasoner/ and planner/>")
    p.add_argument("--split", type=Path, required=True, help="a json_2.1.1 split folder, e.g. .../valid_seen")
    p.add_argument("--descriptions", nargs="+", choices=["templated", "human"], default=["templated", "human"],
                   help="task descriptions to evaluate with (default: both)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0], help="evaluation seeds (default: 0)")
    add_serving_flags(p)
    p.add_argument("--out", type=Path, default=Path("games_out"), help="output folder (default: %(default)s)")
    add_scale_out_flags(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from deder_training.evaluation.games_eval import evaluate_games

    if not args.split.is_dir():
        raise ValueError(f"{args.split} is not a folder of ALFWorld games")
    distinct(args.seeds, "--seeds")
    max_steps, served = served_policy(args, "deder games")  # a bad policy fails here, before any game is loaded
    factory, scale = policy_and_scale_out(args)
    evaluate_games(factory, args.split, args.out, tuple(args.descriptions), tuple(args.seeds), max_steps,
                   {"policy": args.policy, **served}, **scale)
    return 0
