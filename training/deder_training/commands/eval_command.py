"""``deder eval``: SR and GC of a policy on the evaluation categories, mean ± std over seeds.

``--policy`` is ``expert`` (the PDDL-rule expert), ``random`` (random admissible plans), another
registered name, or a checkpoint folder holding ``reasoner/`` and ``planner/`` (the distilled DeDer
policy). Categories come from ``--categories DIR`` (written by ``deder data build``) or are built on the
fly (``--n`` expert tasks, then the other categories at ``--size`` tasks each). Writes
``<out>/results.json`` (config, data hashes, SR/GC overall and per task type) and ``<out>/sr_gc.png``.

``--workers N`` plays the episodes in N processes; ``--shard K/N`` plays the K-th of N shares and writes
``<out>/shard-K-of-N.json``, and ``deder eval merge --out DIR SHARDS...`` combines the N shards (from a
Slurm array, a Kubernetes job, ...) into the results.json one process writes (docs/cluster.md).
"""

from __future__ import annotations

import argparse
import functools
import tempfile
from pathlib import Path

from deder_training.arg_types import distinct, non_negative_int, positive_int

_CATEGORIES = ("train", "seen", "unseen_spatial", "unseen_environment")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``eval``."""
    p = subparsers.add_parser("eval", help="evaluate a policy: SR/GC per category over seeds",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", help="expert | random | <checkpoint dir> (required unless `merge`)")
    p.add_argument("--category", nargs="+", choices=_CATEGORIES, default=list(_CATEGORIES),
                   help="categories to evaluate (default all four)")
    p.add_argument("--categories", type=Path,
                   help="folder of saved categories (after `deder data build --out X`: X/categories)")
    p.add_argument("--n", type=positive_int, default=312, help="expert tasks when building categories on the fly")
    p.add_argument("--size", type=positive_int, help="tasks per category when building on the fly (default: the paper's)")
    p.add_argument("--limit", type=non_negative_int,
                   help="evaluate N tasks of each category, spread evenly over it (0: all; as `deder pipeline "
                        "--eval-limit`)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="evaluation seeds (default 0 1 2)")
    p.add_argument("--data-seed", type=int, default=0, help="seed of on-the-fly category building")
    p.add_argument("--constrained", action="store_true",
                   help="constrain Φ_P's decoding to the plan grammar and the objects in the KG")
    p.add_argument("--guard", choices=("on", "off"),
                   help="Φ_P's no-progress guard (never repeat a plan that changed nothing or that closes a "
                        "cycle, never End unless Φ_R's next-action rationale says so); off is the paper's "
                        "plain beam argmax (default: the checkpoint's setting, on)")
    add_rule_flags(p)
    p.add_argument("--max-steps", type=positive_int, default=50, help="episode step limit (default 50)")
    p.add_argument("--out", type=Path, default=Path("eval_out"), help="output folder (default ./eval_out)")
    add_scale_out_flags(p)
    p.set_defaults(func=run_eval)
    sub = p.add_subparsers(dest="eval_command", metavar="merge")
    merge = sub.add_parser("merge", help="combine the shard files of one evaluation into results.json",
                           description="Combine the shard-K-of-N.json files of `deder eval --shard K/N` (or "
                                       "`deder games --shard K/N`) into the results.json and sr_gc.png that one "
                                       "process would have written; every shard 0..N-1 must be there once.")
    merge.add_argument("shards", nargs="+", type=Path, help="shard files, or folders holding shard-*-of-*.json")
    merge.add_argument("--out", type=Path, required=True, help="folder for results.json and sr_gc.png")
    merge.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help="show the Python traceback of an error instead of one line (as DEDER_DEBUG=1)")
    merge.set_defaults(func=run_merge)


def add_scale_out_flags(p: argparse.ArgumentParser) -> None:
    """``--workers`` and ``--shard`` (deder eval and deder games)."""
    p.add_argument("--workers", type=positive_int, default=1,
                   help="processes playing episodes at once, each with its own copy of the policy; the results "
                        "are those of one process (default: %(default)s)")
    p.add_argument("--shard", metavar="K/N",
                   help="play only the K-th of N equal shares of the episodes (0 <= K < N) and write "
                        "<out>/shard-K-of-N.json; combine the N shards with `deder eval merge`")


def policy_and_scale_out(args: argparse.Namespace) -> tuple[object, dict]:
    """``--policy`` / ``--constrained`` / ``--guard`` / ``--workers`` / ``--shard`` (deder eval and deder
    games): the policy factory for this process (None when workers build their own) and the
    evaluate_categories keywords. A malformed --shard or a bad checkpoint fails here, before any work."""
    from deder_training.evaluation.harness import make_policy_factory
    from deder_training.evaluation.shards import parse_shard

    shard = parse_shard(args.shard) if args.shard else None
    guard = None if args.guard is None else args.guard == "on"
    builder = functools.partial(make_policy_factory, args.policy, constrained=args.constrained, guard=guard,
                                afford=args.afford == "on", search_memory=args.search_memory == "on",
                                translate_goal=args.translate_goal == "on")
    factory = builder()  # loaded here even with workers, so that a bad policy fails at once
    return (factory if args.workers == 1 else None), {"workers": args.workers, "shard": shard, "builder": builder}


def add_rule_flags(p: argparse.ArgumentParser) -> None:
    """``--afford on|off``, ``--search-memory on|off`` and ``--translate-goal on|off`` (deder eval and deder
    games)."""
    p.add_argument("--afford", choices=("on", "off"), default="on",
                   help="with --constrained, Φ_P writes only the plans the KG affords now (what is where, where "
                        "the agent is, what it holds; not in the paper); off: any grammatical plan over the "
                        "KG's objects (default: on)")
    p.add_argument("--search-memory", choices=("on", "off"), default="on",
                   help="the guard's search memory: no GotoLocation that can only go back to receptacles already "
                        "looked into for nothing the task names (not in the paper; default: on)")
    p.add_argument("--translate-goal", choices=("on", "off"), default="on",
                   help="a human instruction is read as the goal template Φ_R's first goal rationale grounds to "
                        "on its words, and the episode goes on with that goal as its task, as kg_node's "
                        "translate_goal does (not in the paper; a templated task is its own goal and is not "
                        "touched; default: on)")


def rule_config(args: argparse.Namespace) -> dict:
    """The run-time rules for results.json: afford and search memory only when off (nothing at their
    defaults, as before those switches), translate_goal always (its default changed in session 21, so a
    results.json without it is from a run with it off)."""
    return {**({"afford": False} if args.afford == "off" else {}),
            **({"search_memory": False} if args.search_memory == "off" else {}),
            "translate_goal": args.translate_goal == "on"}


def run_merge(args: argparse.Namespace) -> int:
    from deder_training.evaluation.shards import merge

    merge(args.shards, args.out)
    print(f"wrote {args.out / 'results.json'} and {args.out / 'sr_gc.png'}")
    return 0


def run_eval(args: argparse.Namespace) -> int:
    """Load or build the categories, evaluate, write results.json and sr_gc.png."""
    from deder_training.data.categories import build_and_save, load_categories
    from deder_training.evaluation.harness import evaluate_categories, spread_subset

    if not args.policy:
        raise ValueError("--policy is required (expert | random | <checkpoint dir>)")
    distinct(args.seeds, "--seeds")
    factory, scale = policy_and_scale_out(args)
    cat_dir = args.categories
    if cat_dir is None:
        from deder_training.data.expert_dataset import build_expert_dataset

        tmp = Path(tempfile.mkdtemp(prefix="deder_eval_"))
        jsonl = build_expert_dataset(tmp / "expert", n_trajectories=args.n, seed=args.data_seed,
                                     max_steps=args.max_steps)
        sizes = {c: args.size for c in _CATEGORIES[1:]} if args.size else None
        cat_dir = build_and_save(tmp / "categories", jsonl, sizes=sizes, seed=args.data_seed,
                                 max_steps=args.max_steps)
    cats = load_categories(cat_dir, tuple(args.category))
    if args.limit:
        cats = {k: spread_subset(v, args.limit) for k, v in cats.items()}
    config = {"policy": args.policy, "categories": str(cat_dir), "limit": args.limit, "constrained": args.constrained,
              "guard": args.guard or "checkpoint", **rule_config(args)}
    evaluate_categories(factory, cats, args.out, seeds=args.seeds, max_steps=args.max_steps, config=config, **scale)
    if not args.shard:
        print(f"wrote {args.out / 'results.json'} and {args.out / 'sr_gc.png'}")
    return 0
