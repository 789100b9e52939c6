"""``deder serving show|init DIR``: what a policy folder serves (its serving.json), or write one.

``show`` prints the one line every command and node prints when it serves the policy. ``init`` writes the
scored defaults (deder_msgs_py.serving.Serving) into a folder that has none, e.g. a policy exported before
serving.json existed; ``--set KEY=VALUE`` changes a key (YAML-typed: ``constrained=false``, ``num_beams=1``).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``serving``."""
    p = subparsers.add_parser("serving", help="show or write a policy folder's serving.json",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("action", choices=("show", "init"), help="show: print what is served; init: write serving.json")
    p.add_argument("policy", type=Path, help="a DederPolicy directory (kg_config.json, reasoner/, planner/)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="with init: a serving key to change from the defaults (repeatable)")
    p.add_argument("--force", action="store_true", help="with init: replace an existing serving.json")
    p.set_defaults(func=run)


def _parse_sets(items: list[str]) -> dict:
    import yaml

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--set expects KEY=VALUE, got {item!r}")
        out[key] = yaml.safe_load(value)
    return out


def run(args: argparse.Namespace) -> int:
    from deder_msgs_py.serving import SERVING_FILE, Serving, read_serving, serving_line, write_serving

    if args.action == "show":
        print(serving_line("deder serving", args.policy / SERVING_FILE, read_serving(args.policy), {}))
        return 0
    if not args.policy.is_dir():
        raise FileNotFoundError(f"{args.policy} is not a folder")
    if (args.policy / SERVING_FILE).exists() and not args.force:
        raise FileExistsError(f"{args.policy / SERVING_FILE} exists; --force replaces it")
    serving, _ = Serving().overridden(_parse_sets(args.set), "--set")
    path = write_serving(args.policy, serving)
    print(serving_line("deder serving", path, serving, {}))
    return 0
