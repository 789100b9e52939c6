"""``deder goals train|eval``: the learned goal reader of human instructions (issue 41, docs/goal_reader.md).

``train`` reads an ALFRED json_2.1.0 (or ALFWorld json_2.1.1) split, keeps a held-out fold of its trials
(``--holdout`` %, by a hash of the trial folder's name), embeds the annotations with the frozen
all-MiniLM-L6-v2 and trains one linear softmax head per goal slot; writes ``<out>/reader/`` (config.json,
weights.npz) and ``<out>/metrics.json`` (data hash, settings, train and held-out scores, minutes).

``eval`` reads every annotation of a split with ``--goal-reader``: ``rules`` (the hand rules,
deder_training.goals.rules_reader), ``learned`` (the reader ``train`` wrote under its default --out,
runs/goals/reader) or a reader folder; prints exact match over all slots, per-slot accuracy and the top
confusions; writes ``<out>/results.json`` (data hash, config, metrics) and ``<out>/predictions.jsonl``.

ALFRED valid_seen is the report split: develop on train, its held-out fold and ALFWorld valid_train.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict
from pathlib import Path

from deder_training.arg_types import non_negative_int, positive_int

DEFAULT_OUT = Path("runs/goals")
LEARNED = DEFAULT_OUT / "reader"
REPORT_SPLITS = ("valid_seen",)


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
    train.add_argument("--epochs", type=positive_int, default=300, help="full-batch Adam steps (default %(default)s)")
    train.add_argument("--lr", type=float, default=0.03, help="Adam learning rate (default %(default)s)")
    train.add_argument("--weight-decay", type=float, default=1e-4, help="Adam weight decay (default %(default)s)")
    train.set_defaults(func=run_train)
    ev = sub.add_parser("eval", parents=[common], help="score a reader (or the hand rules) on a split")
    ev.add_argument("--goal-reader", required=True, metavar="rules|learned|DIR",
                    help=f"rules: the hand rules; learned: {LEARNED}; or a reader folder")
    ev.add_argument("--fold", choices=("all", "train", "held-out"), default="all",
                    help="score all rows, or one side of --holdout (after --limit, as train splits them)")
    ev.add_argument("--out", type=Path, default=None,
                    help=f"output folder (default {DEFAULT_OUT}/eval/<split>-<reader>)")
    ev.set_defaults(func=run_eval)


def _threads(n: int) -> None:
    import torch

    torch.set_num_threads(n)


def run_train(args: argparse.Namespace) -> int:
    from deder_kg_node.embeddings import make_encoder

    from deder_training.goals.goal_rows import data_hash, read_split, split_fold
    from deder_training.goals.goal_scoring import report_lines, score
    from deder_training.goals.goal_training import HeadConfig, embed, train_heads

    if args.split.name in REPORT_SPLITS:
        raise ValueError(f"{args.split} is a report split: train on ALFRED train (its held-out fold scores it)")
    args.holdout = 10 if args.holdout is None else args.holdout
    if args.holdout >= 100:
        raise ValueError(f"--holdout is a percentage below 100, got {args.holdout}")
    config = HeadConfig(epochs=args.epochs, lr=args.lr, weight_decay=args.weight_decay, seed=args.seed)
    _threads(args.threads)
    start = time.monotonic()
    rows = read_split(args.split, args.limit)
    train_rows, held = split_fold(rows, args.holdout)
    if not train_rows:
        raise ValueError(f"split {args.split}: no annotation left to train on after the {args.holdout} % held out")
    encoder = make_encoder("minilm")
    x = embed(encoder, [r.text for r in train_rows + held])
    meta = {"split": str(args.split), "data_hash": data_hash(train_rows), "limit": args.limit,
            "holdout_percent": args.holdout}
    reader, losses = train_heads(x[:len(train_rows)], train_rows, config, "minilm", encoder, meta)
    folder = reader.save(args.out / "reader")
    scores = {"train": score(train_rows, [r.slots() for r in reader.decode(x[:len(train_rows)])])}
    if held:
        scores["held_out"] = score(held, [r.slots() for r in reader.decode(x[len(train_rows):])])
    metrics = {"split": str(args.split), "data_hash": data_hash(rows), "train_hash": data_hash(train_rows),
               "held_out_hash": data_hash(held), "n_train": len(train_rows), "n_held_out": len(held),
               "config": {**meta, "heads": asdict(config), "threads": args.threads, "encoder": "minilm"},
               "losses": {"first": losses[0], "last": losses[-1]}, "scores": scores,
               "minutes": round((time.monotonic() - start) / 60, 3), "reader": str(folder)}
    (args.out / "metrics.json").write_text(json.dumps(metrics, indent=1, sort_keys=True) + "\n")
    for name, metric in scores.items():
        print("\n".join(report_lines(metric, name)))
    print(f"deder goals: reader in {folder}, metrics in {args.out / 'metrics.json'} ({metrics['minutes']:.1f} min)")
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
        readings = [rules_slots(r.text) for r in tqdm(rows, desc="rules", unit="ann")]
    else:
        from deder_training.goals.goal_training import embed

        _threads(args.threads)
        read = reader.decode(embed(reader.encoder, [r.text for r in rows]))
        readings, probs = [r.slots() for r in read], [r.probs for r in read]
        name = "learned" if choice == "learned" else folder.name
        config = {"goal_reader": str(folder), "reader_meta": reader.meta, "encoder": reader.encoder_name}
    fold = "" if args.fold == "all" else f"-{args.fold}"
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
