"""Training a goal reader on a split, end to end: ``deder goals train`` and the ALFRED recipe's
``goal reader`` stage of ``deder pipeline`` (docs/goal_reader.md). Reads the split, holds out a fold of its
trials, trains (``finetune`` or ``heads``), chooses the doubt threshold on the fold, saves the reader to
``<out>/reader`` and its metrics to ``<out>/metrics.json``."""

from __future__ import annotations

import json
import time
from dataclasses import asdict
from pathlib import Path

MODELS = ("finetune", "heads")
REPORT_SPLITS = ("valid_seen",)


def train_reader(split: Path, out: Path, model: str = "finetune", seed: int = 0, holdout: int = 10, limit: int = 0,
                 threads: int = 1, epochs: int | None = None, lr: float | None = None,
                 weight_decay: float | None = None, progress: bool = True) -> dict:
    """Train a reader on ``split``'s annotations; returns the metrics written (ValueError: a report split,
    a bad setting, no rows)."""
    import torch
    from deder_kg_node.embeddings import make_encoder

    from deder_training.goals.goal_rows import data_hash, read_split, split_fold
    from deder_training.goals.goal_scoring import score
    from deder_training.goals.goal_training import (
        FinetuneConfig,
        HeadConfig,
        choose_threshold,
        embed,
        finetune,
        train_heads,
    )

    if split.name in REPORT_SPLITS:
        raise ValueError(f"{split} is a report split: train on ALFRED train (its held-out fold scores it)")
    if not 0 <= holdout < 100:
        raise ValueError(f"--holdout is a percentage below 100, got {holdout}")
    if model not in MODELS:
        raise ValueError(f"goal reader model must be one of {list(MODELS)}, got {model!r}")
    given = {k: v for k, v in (("epochs", epochs), ("weight_decay", weight_decay)) if v is not None}
    if model == "finetune":
        config = FinetuneConfig(**given, **({"lr_encoder": lr} if lr is not None else {}), seed=seed)
    else:
        config = HeadConfig(**given, **({"lr": lr} if lr is not None else {}), seed=seed)
    torch.set_num_threads(threads)
    start = time.monotonic()
    rows = read_split(split, limit)
    train_rows, held = split_fold(rows, holdout)
    if not train_rows:
        raise ValueError(f"split {split}: no annotation left to train on after the {holdout} % held out")
    meta = {"split": str(split), "data_hash": data_hash(train_rows), "limit": limit, "holdout_percent": holdout,
            "model": model}
    folder = out / "reader"
    if model == "finetune":
        reader, losses = finetune(train_rows, folder, config, meta, progress=progress)
        x = embed(reader.encoder, [r.text for r in train_rows + held], progress=progress)
    else:
        encoder = make_encoder("minilm")
        x = embed(encoder, [r.text for r in train_rows + held], progress=progress)
        reader, losses = train_heads(x[:len(train_rows)], train_rows, config, "minilm", encoder, meta, progress=progress)
    threshold, grid = choose_threshold(reader, held, x[len(train_rows):])
    reader.doubt_threshold = threshold
    reader.meta["doubt_grid"] = {str(k): v for k, v in grid.items()}
    reader.save(folder)
    scores = {"train": score(train_rows, [r.slots() for r in reader.decode(x[:len(train_rows)])])}
    if held:
        scores["held_out"] = score(held, [r.slots() for r in reader.decode(x[len(train_rows):])])
    metrics = {"split": str(split), "data_hash": data_hash(rows), "train_hash": data_hash(train_rows),
               "held_out_hash": data_hash(held), "n_train": len(train_rows), "n_held_out": len(held),
               "config": {**meta, "settings": asdict(config), "threads": threads, "encoder": "minilm"},
               "losses": {"first": losses[0], "last": losses[-1]}, "scores": scores,
               "doubt_threshold": threshold, "doubt_grid_exact": reader.meta["doubt_grid"],
               "minutes": round((time.monotonic() - start) / 60, 3), "reader": str(folder)}
    (out / "metrics.json").write_text(json.dumps(metrics, indent=1, sort_keys=True) + "\n")
    return metrics
