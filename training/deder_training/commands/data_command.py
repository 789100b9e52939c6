"""``deder data build``: the expert dataset D_exp and the four evaluation categories, on disk.

Writes ``<out>/expert/{expert.jsonl, tasks.jsonl, manifest.json}`` (D_exp, docs/CONTRACTS.md) and
``<out>/categories/{train,seen,unseen_spatial,unseen_environment}.jsonl`` + ``manifest.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from deder_training.arg_types import non_negative_int, positive_int


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``data build``."""
    p = subparsers.add_parser("data", help="build the expert dataset D_exp and the evaluation categories",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="data_command", metavar="{build}", required=True)
    b = sub.add_parser("build", help="roll out the PDDL-rule expert and build Train/Seen/Unseen categories",
                       description="Procedural tasks over the 120 ALFRED layouts (4 held out for Unseen "
                       "Environment), rolled out by the observation-only expert.")
    b.add_argument("--out", type=Path, required=True, help="output folder (expert/ and categories/ go inside)")
    b.add_argument("--n", type=positive_int, default=312, help="expert trajectories in D_exp (default 312, as the paper)")
    b.add_argument("--seed", type=int, default=0, help="seed of task generation and re-placement (default 0)")
    b.add_argument("--max-steps", type=positive_int, default=50, help="episode step limit (default 50)")
    for name, default in (("seen", 528), ("unseen-spatial", 1415), ("unseen-environment", 58)):
        b.add_argument(f"--{name}", type=positive_int, default=default, help=f"tasks in {name} (default {default})")
    b.add_argument("--source", choices=("procgen", "alfworld", "alfred"), default="procgen",
                   help="task source of D_exp: procedural (default), ALFWorld games or ALFRED trajectories")
    b.add_argument("--tasks", metavar="alfred:DIR",
                   help="real ALFRED trials from DIR (json_2.1.0 layout, e.g. ../shared/data/alfred/json_2.1.0/train): "
                        "their initial states, kept where the expert wins, each also played with --human-per-task "
                        "human descriptions; --n then counts trials")
    b.add_argument("--human-per-task", type=non_negative_int, default=1,
                   help="with --tasks alfred: episodes per trial with a human description (default 1)")
    b.add_argument("--data", type=Path, help="shared data folder with alfworld/ and alfred/ (for --source)")
    b.add_argument("--split", help="split of --source (default valid_train for alfworld, train for alfred)")
    b.add_argument("--no-categories", action="store_true", help="build D_exp only")
    b.set_defaults(func=run_build)


def run_build(args: argparse.Namespace) -> int:
    """Build D_exp, then the categories; prints the two manifests' counts."""
    from deder_training.data.categories import build_and_save
    from deder_training.data.expert_dataset import build_expert_dataset, expert_solves, real_tasks

    tasks = None
    if args.tasks:
        from deder_training.data.task_sources import alfred_tasks, parse_task_source

        try:
            kind, where = parse_task_source(args.tasks)
            if kind != "alfred":
                raise ValueError(f"--tasks takes alfred:DIR, got {args.tasks!r} (procgen is the default)")
            tasks, counts = alfred_tasks(where, args.n, seed=args.seed, max_steps=args.max_steps,
                                         human_per_task=args.human_per_task)
        except (ValueError, FileNotFoundError) as err:
            print(f"deder data build: error: {err}")
            return 2
        print(f"alfred: {counts}; {len(tasks)} episodes (templated + human descriptions)")
        if not tasks:
            print("deder data build: error: no ALFRED trial the expert solves")
            return 1
    elif args.source != "procgen":
        if args.data is None:
            print(f"--source {args.source} needs --data (the folder holding alfworld/ and alfred/)")
            return 2
        pool = real_tasks(args.source, args.data, args.split)
        tasks = [t for t in pool if expert_solves(t, args.max_steps)][: args.n]
        print(f"{args.source}: {len(pool)} tasks loaded, {len(tasks)} expert-solvable kept")
    jsonl = build_expert_dataset(args.out / "expert", n_trajectories=len(tasks) if tasks else args.n, seed=args.seed,
                                 max_steps=args.max_steps, tasks=tasks)
    manifest = json.loads((jsonl.parent / "manifest.json").read_text())
    print(f"D_exp: {manifest['trajectories']} trajectories, {manifest['transitions']} transitions, "
          f"mean expert steps {manifest['mean_expert_steps']:.2f} -> {jsonl}")
    if not args.no_categories:
        sizes = {"train": args.n, "seen": args.seen, "unseen_spatial": args.unseen_spatial,
                 "unseen_environment": args.unseen_environment}
        out = build_and_save(args.out / "categories", jsonl, sizes=sizes, seed=args.seed, max_steps=args.max_steps)
        counts = json.loads((out / "manifest.json").read_text())["sizes"]
        print(f"categories: {counts} -> {out}")
    return 0
