"""``deder eval``: SR and GC of a policy on the evaluation categories, mean ± std over seeds.

``--policy`` is ``expert`` (the PDDL-rule expert), ``random`` (random admissible plans), another
registered name, or a DederPolicy folder (serving.json, kg_config.json, reasoner/, planner/: the distilled
DeDer policy, served as its serving.json says; a serving flag overrides one key, and results.json records
it). Categories come from ``--categories DIR`` (written by ``deder data build``) or are built on the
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
from dataclasses import dataclass
from pathlib import Path

from deder_msgs_py.serving import DEFAULT_MAX_STEPS, EXECUTORS, SWITCHES, Serving

from deder_training.arg_types import distinct, non_negative_int, positive_int
from deder_training.config_cli import add_config_flags, add_options, names_of
from deder_training.data.categories import CATEGORIES, DEFAULT_SIZES


@dataclass(frozen=True)
class EvalOptions:
    """``deder eval``'s options (one flag each, generated: config_cli); the serving flags come from
    deder_msgs_py.serving.Serving (add_serving_flags), --workers / --shard from ScaleOut."""

    policy: str | None = None
    """expert | random | rules-only (the rules, no model) | <DederPolicy dir> (required unless `merge`)"""
    category: tuple[str, ...] = CATEGORIES
    """categories to evaluate"""
    categories: Path | None = None
    """folder of saved categories (after `deder data build --out X`: X/categories)"""
    n: int = DEFAULT_SIZES["train"]
    """expert tasks when building categories on the fly"""
    size: int | None = None
    """tasks per category when building on the fly"""
    limit: int | None = None
    """evaluate N tasks of each category, spread evenly over it (0: all; as `deder pipeline --eval-limit`)"""
    seeds: tuple[int, ...] = (0, 1, 2)
    """evaluation seeds"""
    data_seed: int = 0
    """seed of on-the-fly category building"""
    out: Path = Path("eval_out")
    """output folder"""


@dataclass(frozen=True)
class ScaleOut:
    """--workers and --shard of deder eval and deder games."""

    workers: int = 1
    """processes playing episodes at once, each with its own copy of the policy; the results are those of
    one process"""
    shard: str | None = None
    """play only the K-th of N equal shares of the episodes (0 <= K < N) and write <out>/shard-K-of-N.json;
    combine the N shards with `deder eval merge`"""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``eval``; ``eval merge`` (a sub-subcommand with positional shards) stays hand-written."""
    p = subparsers.add_parser("eval", help="evaluate a policy: SR/GC per category over seeds",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_options(p, EvalOptions, names_of(EvalOptions, without=("out",)), choices={"category": CATEGORIES},
                types={"n": positive_int, "size": positive_int, "limit": non_negative_int},
                shown={"policy": "", "category": "all four", "categories": "", "size": "the paper's", "limit": ""})
    add_serving_flags(p)
    add_options(p, EvalOptions, ("out",))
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
    """``--workers`` and ``--shard`` (deder eval and deder games), from ScaleOut."""
    add_options(p, ScaleOut, types={"workers": positive_int}, shown={"shard": ""},
                options={"shard": {"metavar": "K/N"}})


#: The serving keys with a flag of deder eval / games, in --help's order.
SERVING_FLAGS = (*SWITCHES, "num_beams", "max_steps", "executor", "goal_reader")


def goal_reader_arg(text: str) -> str:
    """argparse type of ``--goal-reader``: ``rules``, or a reader folder (one that exists here is made
    absolute; another is taken relative to the policy folder, as serving.json's is)."""
    if text == "rules" or not text.strip():
        return text
    return str(Path(text).resolve()) if Path(text).is_dir() else text


def add_serving_flags(p: argparse.ArgumentParser) -> None:
    """One flag per serving.json key (deder_msgs_py.serving.Serving, generated: its docstrings are the help),
    same spelling with ``-``; a switch reads ``on|off`` (a bare --constrained: on). Every default is the
    policy folder's serving.json (None here), and a flag given overrides it (written into results.json)."""
    policy = "the policy's serving.json"
    add_config_flags(p, Serving, Serving(), SERVING_FLAGS, kinds=dict.fromkeys(SWITCHES, "on|off"),
                     choices={"executor": EXECUTORS},
                     defaults_of=dict.fromkeys(SERVING_FLAGS), types={"num_beams": positive_int, "max_steps": positive_int,
                                                                 "goal_reader": goal_reader_arg},
                     shown={**dict.fromkeys(SERVING_FLAGS, policy), "constrained": f"{policy}; a bare --constrained: on",
                            "max_steps": f"{policy}; {DEFAULT_MAX_STEPS} for expert / random",
                            "executor": f"{policy}; agent for expert / random"},
                     options={"constrained": {"nargs": "?", "const": True},
                              "goal_reader": {"metavar": "rules|DIR"}})
    add_rules_flag(p, policy)


def add_rules_flag(p: argparse.ArgumentParser, default: str) -> None:
    """``--rules all|none|NAME,...`` (deder_msgs_py.rule_registry): every rule switch at once."""
    from deder_msgs_py.rule_registry import RULE_NAMES

    p.add_argument("--rules", metavar="all|none|NAME,...", type=rules_spec, default=None,
                   help=f"the agent-side rules at once: all, none (the paper's Φ_R -> Φ_P over the plan grammar) "
                        f"or those named, of {', '.join(RULE_NAMES)} (docs/rules.md); a rule's own flag wins "
                        f"(default: {default})")


def rules_spec(text: str) -> str:
    """argparse type of ``--rules``: the spec itself, checked."""
    from deder_msgs_py.rule_registry import parse_rules

    try:
        parse_rules(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return text


def serving_overrides(args: argparse.Namespace) -> dict:
    """The serving keys the command line sets (None: not given, serving.json's value stays): ``--rules``
    first, then each key's own flag."""
    from deder_msgs_py.rule_registry import parse_rules

    given = parse_rules(args.rules) if getattr(args, "rules", None) else {}
    return {**given, **{key: getattr(args, key) for key in SERVING_FLAGS if getattr(args, key) is not None}}


def served_policy(args: argparse.Namespace, who: str) -> tuple[int, str, dict]:
    """The serving in force for ``--policy`` with the command line's overrides: prints the one line of what
    is served and returns (the step cap, the executor, the results.json config entries). A bad policy
    folder or serving.json fails here, before any work."""
    from deder_msgs_py.serving import serving_line

    from deder_training.evaluation.harness import registered

    overrides = serving_overrides(args)
    if args.policy == "rules-only":  # no model: the scored defaults' rules, with the command line's
        serving, changed = Serving().overridden(overrides, "deder eval")
        print(serving_line(who, "rules-only (no model)", serving, changed), flush=True)
        return serving.max_steps, serving.executor, {"serving": serving.to_dict(), "serving_overrides": changed}
    if registered(args.policy):
        max_steps, executor = args.max_steps or DEFAULT_MAX_STEPS, args.executor or Serving().executor
        print(f"{who}: serving {args.policy} (a built-in policy, no serving.json): {executor} executor, "
              f"{max_steps} steps", flush=True)
        return max_steps, executor, {}
    from deder_training.evaluation.policy_dir import served

    parts, serving, changed = served(args.policy, overrides)
    print(serving_line(who, parts.root, serving, changed), flush=True)
    return serving.max_steps, serving.executor, {"constrained": serving.constrained, "guard": "on" if serving.guard else "off",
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
        raise ValueError("--policy is required (expert | random | rules-only | <DederPolicy dir>)")
    distinct(args.seeds, "--seeds")
    max_steps, executor, served = served_policy(args, "deder eval")
    factory, scale = policy_and_scale_out(args)
    cat_dir = args.categories
    if cat_dir is None:
        from deder_training.data.expert_dataset import build_expert_dataset

        tmp = Path(tempfile.mkdtemp(prefix="deder_eval_"))
        jsonl = build_expert_dataset(tmp / "expert", n_trajectories=args.n, seed=args.data_seed,
                                     max_steps=max_steps)
        sizes = {c: args.size for c in CATEGORIES[1:]} if args.size else None
        cat_dir = build_and_save(tmp / "categories", jsonl, sizes=sizes, seed=args.data_seed,
                                 max_steps=max_steps)
    cats = load_categories(cat_dir, tuple(args.category))
    if args.limit:
        cats = {k: spread_subset(v, args.limit) for k, v in cats.items()}
    config = {"policy": args.policy, "categories": str(cat_dir), "limit": args.limit, **served}
    evaluate_categories(factory, cats, args.out, seeds=args.seeds, max_steps=max_steps, config=config,
                        executor=executor, **scale)
    if not args.shard:
        print(f"wrote {args.out / 'results.json'} and {args.out / 'sr_gc.png'}")
    return 0
