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
    add_serving_flags(p)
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


def on_off(value: str) -> bool:
    """``on`` / ``off`` of a serving switch's flag."""
    if value not in ("on", "off"):
        raise argparse.ArgumentTypeError(f"expected on or off, got {value!r}")
    return value == "on"


SWITCH_HELP = {
    "constrained": "Φ_P's decoding limited to the plan grammar over the objects in the KG (a bare "
                   "--constrained means on; off: free decoding)",
    "afford": "with constrained decoding, only the plans the KG affords now (what is where, where the agent "
              "is, what it holds; not in the paper); off: any grammatical plan over the KG's objects",
    "guard": "Φ_P's no-progress guard (never repeat a plan that changed nothing or that closes a cycle, never "
             "End unless Φ_R's next-action rationale says so); off is the paper's plain beam argmax",
    "search_memory": "the guard's search memory: no GotoLocation that can only go back to receptacles already "
                     "looked into for nothing the task names (not in the paper)",
    "translate_goal": "a human instruction is read as the goal template Φ_R's first goal rationale grounds to, "
                      "and the episode goes on with that goal as its task, as kg_node's translate_goal does "
                      "(not in the paper; a templated task is its own goal)",
}


def add_serving_flags(p: argparse.ArgumentParser) -> None:
    """One flag per serving.json key (deder_msgs_py.serving), same spelling with ``-``; every default is
    the policy folder's serving.json, and a flag given overrides it (written into results.json)."""
    from deder_msgs_py.serving import DEFAULT_MAX_STEPS, SWITCHES

    for key in SWITCHES:
        extra = {"nargs": "?", "const": True} if key == "constrained" else {}
        p.add_argument(f"--{key.replace('_', '-')}", type=on_off, metavar="on|off", default=None,
                       help=f"{SWITCH_HELP[key]} (default: the policy's serving.json)", **extra)
    p.add_argument("--num-beams", type=positive_int, help="Φ_P's beams (default: the policy's serving.json)")
    p.add_argument("--max-steps", type=positive_int,
                   help=f"episode step limit (default: the policy's serving.json; {DEFAULT_MAX_STEPS} for "
                        "expert / random)")


def serving_overrides(args: argparse.Namespace) -> dict:
    """The serving keys the command line sets (None: not given, serving.json's value stays)."""
    from deder_msgs_py.serving import SWITCHES

    return {key: getattr(args, key) for key in (*SWITCHES, "num_beams", "max_steps")}


def served_policy(args: argparse.Namespace, who: str) -> tuple[int, dict]:
    """The serving in force for ``--policy`` with the command line's overrides: prints the one line of what
    is served and returns (the step cap, the results.json config entries). A bad policy folder or
    serving.json fails here, before any work."""
    from deder_msgs_py.serving import DEFAULT_MAX_STEPS, serving_line

    from deder_training.evaluation.harness import registered

    overrides = serving_overrides(args)
    if registered(args.policy):
        max_steps = args.max_steps or DEFAULT_MAX_STEPS
        print(f"{who}: serving {args.policy} (a built-in policy, no serving.json): {max_steps} steps", flush=True)
        return max_steps, {}
    from deder_training.evaluation.policy_dir import served

    parts, serving, changed = served(args.policy, overrides)
    print(serving_line(who, parts.root, serving, changed), flush=True)
    return serving.max_steps, {"constrained": serving.constrained, "guard": "on" if serving.guard else "off",
                               "serving": serving.to_dict(), "serving_overrides": changed}


def policy_and_scale_out(args: argparse.Namespace) -> tuple[object, dict]:
    """``--policy`` with the serving flags, ``--workers`` and ``--shard`` (deder eval and deder games): the
    policy factory for this process (None when workers build their own) and the evaluate_categories
    keywords. A malformed --shard or a bad checkpoint fails here, before any work."""
    from deder_training.evaluation.harness import make_policy_factory
    from deder_training.evaluation.shards import parse_shard

    shard = parse_shard(args.shard) if args.shard else None
    builder = functools.partial(make_policy_factory, args.policy, serving_overrides(args))
    factory = builder()  # loaded here even with workers, so that a bad policy fails at once
    return (factory if args.workers == 1 else None), {"workers": args.workers, "shard": shard, "builder": builder}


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
    max_steps, served = served_policy(args, "deder eval")
    factory, scale = policy_and_scale_out(args)
    cat_dir = args.categories
    if cat_dir is None:
        from deder_training.data.expert_dataset import build_expert_dataset

        tmp = Path(tempfile.mkdtemp(prefix="deder_eval_"))
        jsonl = build_expert_dataset(tmp / "expert", n_trajectories=args.n, seed=args.data_seed,
                                     max_steps=max_steps)
        sizes = {c: args.size for c in _CATEGORIES[1:]} if args.size else None
        cat_dir = build_and_save(tmp / "categories", jsonl, sizes=sizes, seed=args.data_seed,
                                 max_steps=max_steps)
    cats = load_categories(cat_dir, tuple(args.category))
    if args.limit:
        cats = {k: spread_subset(v, args.limit) for k, v in cats.items()}
    config = {"policy": args.policy, "categories": str(cat_dir), "limit": args.limit, **served}
    evaluate_categories(factory, cats, args.out, seeds=args.seeds, max_steps=max_steps, config=config, **scale)
    if not args.shard:
        print(f"wrote {args.out / 'results.json'} and {args.out / 'sr_gc.png'}")
    return 0
