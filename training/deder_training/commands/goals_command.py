"""``deder goals train|eval``: the learned goal reader of human instructions (issue 41, docs/goal_reader.md).

``train`` reads an ALFRED json_2.1.0 (or ALFWorld json_2.1.1) split, keeps a held-out fold of its trials
(``--holdout`` %, by a hash of the trial folder's name) and trains the reader: ``--model finetune`` (default)
fine-tunes all-MiniLM-L6-v2 with one linear softmax head per goal slot; ``--model heads`` trains the heads
alone over the frozen encoder. The doubt threshold is chosen on the held-out fold (its rooms as the seen
types). Writes ``<out>/reader/`` (config.json, weights.npz, encoder/) and ``<out>/metrics.json`` (data
hash, settings, train and held-out scores, the threshold's grid, minutes).

``eval`` reads every annotation of a split with ``--goal-reader``: ``rules`` (the hand rules,
deder_training.goals.rules_reader), ``learned`` (the reader ``train`` wrote under its default --out,
runs/goals/reader) or a reader folder; prints exact match over all slots, per-slot accuracy and the top
confusions; writes ``<out>/results.json`` (data hash, config, metrics) and ``<out>/predictions.jsonl``.
``--room on`` (default) gives each annotation its trial's room as the seen types, as kg_node has them once
the room is seen: the learned reader settles its doubtful slots on it, the rules their lamp and ambiguous
receptacle; ``off``: the words alone.

``attach`` copies a reader into an exported policy folder (``<policy>/goal_reader``) and names it in the
policy's serving.json (``goal_reader: goal_reader``): from then on kg_node, ``deder eval``, ``games`` and
``up`` read human instructions with it (``--goal-reader rules`` goes back to the word rules for one run).

ALFRED valid_seen is the report split: develop on train, its held-out fold and ALFWorld valid_train.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from deder_training.arg_types import non_negative_int, positive_int

DEFAULT_OUT = Path("runs/goals")
LEARNED = DEFAULT_OUT / "reader"
READER_DIR = "goal_reader"  # the reader's folder inside an exported policy


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``goals``."""
    p = subparsers.add_parser("goals", help="train or evaluate the learned goal reader of human instructions",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--split", type=Path, required=True,
                        help="a split folder of traj_data.json files, e.g. ../shared/data/alfred/json_2.1.0/train")
    common.add_argument("--limit", type=non_negative_int, default=0,
                        help="read N annotations, a fixed pseudo-random subset (0: all; default %(default)s)")
    common.add_argument("--threads", type=positive_int, default=1, help="torch CPU threads (default %(default)s)")
    common.add_argument("--holdout", type=non_negative_int, default=None,
                        help="percent of the trials in the held-out fold (default 10; eval: the reader's)")
    train = sub.add_parser("train", parents=[common], help="train a reader on a split's annotations")
    train.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder (default %(default)s)")
    train.add_argument("--seed", type=int, default=0, help="training seed (default %(default)s)")
    train.add_argument("--model", choices=("finetune", "heads"), default="finetune",
                       help="fine-tune MiniLM with the heads, or the heads alone on the frozen encoder (default %(default)s)")
    from deder_training.goals.goal_training import FinetuneConfig, HeadConfig  # light: no torch at import

    fine, heads = FinetuneConfig(), HeadConfig()  # the help states the defaults the training uses
    train.add_argument("--epochs", type=positive_int, default=None,
                       help=f"passes over the rows (finetune, default {fine.epochs}) or full-batch steps "
                            f"(heads, default {heads.epochs})")
    train.add_argument("--lr", type=float, default=None,
                       help=f"learning rate: the encoder's (finetune, default {fine.lr_encoder:g}) or the heads' "
                            f"(heads, default {heads.lr:g})")
    train.add_argument("--weight-decay", type=float, default=None,
                       help=f"weight decay (default {fine.weight_decay:g} finetune, {heads.weight_decay:g} heads)")
    train.set_defaults(func=run_train)
    ev = sub.add_parser("eval", parents=[common], help="score a reader (or the hand rules) on a split")
    ev.add_argument("--goal-reader", required=True, metavar="rules|learned|DIR",
                    help=f"rules: the hand rules; learned: {LEARNED}; or a reader folder")
    ev.add_argument("--fold", choices=("all", "train", "held-out"), default="all",
                    help="score all rows, or one side of --holdout (after --limit, as train splits them)")
    ev.add_argument("--room", choices=("on", "off"), default="on",
                    help="settle doubtful slots on the trial's room (default %(default)s)")
    ev.add_argument("--out", type=Path, default=None,
                    help=f"output folder (default {DEFAULT_OUT}/eval/<split>-<reader>)")
    ev.set_defaults(func=run_eval)
    attach = sub.add_parser("attach", help="make a reader part of an exported policy folder (its serving.json)")
    attach.add_argument("--policy", type=Path, required=True, help="an exported policy folder (seed<N>/policy)")
    attach.add_argument("--reader", type=Path, default=LEARNED, help="the reader folder (default %(default)s)")
    attach.set_defaults(func=run_attach)


def _threads(n: int) -> None:
    import torch

    torch.set_num_threads(n)


def run_train(args: argparse.Namespace) -> int:
    from deder_training.goals.goal_scoring import report_lines
    from deder_training.goals.reader_job import train_reader

    metrics = train_reader(args.split, args.out, args.model, args.seed, 10 if args.holdout is None else args.holdout,
                           args.limit, args.threads, args.epochs, args.lr, args.weight_decay)
    for name, metric in metrics["scores"].items():
        print("\n".join(report_lines(metric, f"{name} (words only)")))
    if metrics["doubt_grid_exact"]:
        print(f"doubt threshold {metrics['doubt_threshold']} (held-out fold, settled on its rooms: "
              + ", ".join(f"{k}: {v:.1f}" for k, v in metrics["doubt_grid_exact"].items()) + ")")
    print(f"deder goals: reader in {metrics['reader']}, metrics in {args.out / 'metrics.json'} "
          f"({metrics['minutes']:.1f} min)")
    return 0


def run_eval(args: argparse.Namespace) -> int:
    from deder_kg_node.goal_reader import GoalReader
    from tqdm import tqdm

    from deder_training.goals.goal_rows import data_hash, read_split, split_fold
    from deder_training.goals.goal_scoring import report_lines, score, write_predictions
    from deder_training.goals.rules_reader import rules_slots

    choice, reader = str(args.goal_reader), None
    if choice != "rules":
        folder = LEARNED if choice == "learned" else Path(choice)
        reader = GoalReader.load(folder)  # a missing or corrupt reader fails before any reading
    holdout = args.holdout if args.holdout is not None else int((reader.meta if reader else {}).get("holdout_percent", 10))
    rows = read_split(args.split, args.limit)
    if args.fold != "all":
        rows = split_fold(rows, holdout)[args.fold == "held-out"]
        if not rows:
            raise ValueError(f"split {args.split}: no annotation in the {args.fold} fold of {holdout} %")
    probs = None
    if reader is None:
        name, config = "rules", {"goal_reader": "rules", "description": "deder_training.goals.rules_reader"}
        readings = [rules_slots(r.text, r.room if args.room == "on" else None) for r in tqdm(rows, desc="rules", unit="ann")]
    else:
        from deder_training.goals.goal_training import embed

        _threads(args.threads)
        from deder_kg_node.goal_reader import settle

        read = reader.decode(embed(reader.encoder, [r.text for r in rows]))
        if args.room == "on":
            read = [settle(r, row.room, reader.doubt_threshold)[0] for r, row in zip(read, rows, strict=True)]
        readings, probs = [r.slots() for r in read], [r.probs for r in read]
        name = "learned" if choice == "learned" else folder.name
        config = {"goal_reader": str(folder), "reader_meta": reader.meta, "encoder": reader.encoder_name,
                  "doubt_threshold": reader.doubt_threshold}
    config["room"] = args.room
    fold = ("" if args.fold == "all" else f"-{args.fold}") + ("" if args.room == "on" else "-words")
    out = args.out or DEFAULT_OUT / "eval" / f"{args.split.name}{fold}-{name}"
    out.mkdir(parents=True, exist_ok=True)
    metrics = score(rows, readings)
    results = {"split": str(args.split), "data_hash": data_hash(rows), "limit": args.limit,
               "fold": args.fold, "holdout_percent": holdout,
               "config": config, "metrics": metrics}
    (out / "results.json").write_text(json.dumps(results, indent=1, sort_keys=True) + "\n")
    write_predictions(out / "predictions.jsonl", rows, readings, probs)
    print("\n".join(report_lines(metrics, f"{args.split.name} / {name}")))
    print(f"deder goals: results in {out / 'results.json'}")
    return 0


def run_attach(args: argparse.Namespace) -> int:
    import shutil
    from dataclasses import replace

    from deder_kg_node.goal_reader import GoalReader
    from deder_msgs_py.serving import write_serving

    from deder_training.evaluation.policy_dir import resolve

    GoalReader.load(args.reader)  # a missing or corrupt reader fails before the policy is touched
    parts = resolve(args.policy)
    target = parts.root / READER_DIR
    if target.resolve() != args.reader.resolve():
        if target.exists():
            shutil.rmtree(target)
        shutil.copytree(args.reader, target)
    GoalReader.load(target)
    write_serving(parts.root, replace(parts.serving, goal_reader=READER_DIR))
    print(f"deder goals: {target} attached; {parts.root / 'serving.json'} names it (goal_reader: {READER_DIR})")
    return 0
