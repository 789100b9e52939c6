"""Training the goal reader's heads: one linear softmax head per slot over frozen MiniLM embeddings.

The instructions are embedded once (``embed``: the shared ``SentenceEncoder``, in batches under a progress
bar) and the heads trained on those cached rows with full-batch Adam and weight decay, the sum of the six
slots' cross-entropies as the loss, seeded (``torch.manual_seed``; full-batch steps, so no data order
enters). A head's labels are the values its slot takes in the training rows, sorted (``sliced``: false,
true), so a type the training rows never name cannot be read.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
from deder_kg_node.embeddings import Encoder
from deder_kg_node.goal_reader import SLOTS, GoalReader
from tqdm import tqdm

from deder_training.goals.goal_rows import GoalRow


@dataclass(frozen=True)
class HeadConfig:
    """The heads' training settings (recorded in the reader's config.json and the metrics)."""

    epochs: int = 300
    lr: float = 0.03
    weight_decay: float = 1e-4
    seed: int = 0

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.lr <= 0 or self.weight_decay < 0:
            raise ValueError(f"goal heads: epochs >= 1, lr > 0 and weight_decay >= 0, got {self}")


def embed(encoder: Encoder, texts: Sequence[str], batch: int = 256, progress: bool = True) -> np.ndarray:
    """The encoder's rows for ``texts``, (N, dim), in batches under a progress bar."""
    out = np.zeros((len(texts), encoder.dim), dtype=np.float32)
    starts = range(0, len(texts), batch)
    for start in tqdm(starts, desc="embed", unit="batch", disable=not progress or len(starts) < 2):
        out[start:start + batch] = encoder.encode(list(texts[start:start + batch]))
    return out


def head_labels(rows: Sequence[GoalRow]) -> dict[str, list]:
    """Each slot's values over ``rows``, sorted; ``sliced`` always [false, true]."""
    labels = {s: sorted({r.slots[s] for r in rows}) for s in SLOTS if s != "sliced"}
    labels["sliced"] = [False, True]
    return labels


def train_heads(x: np.ndarray, rows: Sequence[GoalRow], config: HeadConfig = HeadConfig(),
                encoder_name: str = "minilm", encoder: Encoder | None = None, meta: dict | None = None,
                progress: bool = True) -> tuple[GoalReader, list[float]]:
    """A GoalReader whose heads are trained on the embeddings ``x`` (N, dim) of ``rows``; and the loss of
    each epoch."""
    import torch

    if len(rows) == 0 or len(rows) != len(x):
        raise ValueError(f"goal heads: {len(x)} embeddings for {len(rows)} rows (need as many, at least one)")
    labels = head_labels(rows)
    torch.manual_seed(config.seed)
    inputs = torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))
    targets = {s: torch.tensor([labels[s].index(r.slots[s]) for r in rows]) for s in SLOTS}
    heads = torch.nn.ModuleDict({s: torch.nn.Linear(inputs.shape[1], len(labels[s])) for s in SLOTS})
    optimiser = torch.optim.Adam(heads.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    losses = []
    for _ in tqdm(range(config.epochs), desc="train heads", unit="epoch", disable=not progress):
        optimiser.zero_grad()
        loss = sum(torch.nn.functional.cross_entropy(heads[s](inputs), targets[s]) for s in SLOTS)
        loss.backward()
        optimiser.step()
        losses.append(loss.item())
    weights = {s: (heads[s].weight.detach().numpy().T.copy(), heads[s].bias.detach().numpy().copy()) for s in SLOTS}
    meta = {**(meta or {}), "heads": asdict(config), "n_train": len(rows), "final_loss": losses[-1]}
    return GoalReader(labels, weights, encoder_name, encoder, meta), losses


@dataclass(frozen=True)
class FinetuneConfig:
    """Fine-tuning MiniLM with the heads (``finetune``); recorded in the reader's config.json."""

    epochs: int = 4
    """passes over the rows; chosen on train's held-out fold (docs/goal_reader.md, "Figures")"""
    batch: int = 64
    lr_encoder: float = 8e-5
    lr_heads: float = 2e-3
    weight_decay: float = 0.01
    warmup: int = 50
    scale: float = 20.0
    """the unit sentence embedding is multiplied by this in training (folded into the saved heads)"""
    seed: int = 0

    def __post_init__(self) -> None:
        if min(self.epochs, self.batch) < 1 or min(self.lr_encoder, self.lr_heads, self.scale) <= 0 \
                or self.weight_decay < 0 or self.warmup < 0:
            raise ValueError(f"goal fine-tuning: epochs, batch >= 1, learning rates and scale > 0, got {self}")


def finetune(rows: Sequence[GoalRow], folder, config: FinetuneConfig = FinetuneConfig(), meta: dict | None = None,
             progress: bool = True) -> tuple[GoalReader, list[float]]:
    """A GoalReader whose MiniLM encoder is fine-tuned with its heads on ``rows`` (FILM's recipe: a
    pretrained encoder and a classifier per slot, trained on ALFRED's annotations): the sentence embedding
    exactly as ``SentenceEncoder`` makes it (mean over tokens, unit length), one linear head per slot, the
    sum of the six cross-entropies, AdamW with linear warm-up and decay, seeded shuffles. The encoder is
    saved to ``<folder>/encoder`` (the reader's own folder, ``GoalReader.save(folder)``). Returns the reader
    and the loss of each batch."""
    import random
    from pathlib import Path

    import torch
    from deder_kg_node.embeddings import SentenceEncoder, minilm_model_dir
    from deder_kg_node.goal_reader import ENCODER_DIR
    from transformers import AutoModel, AutoTokenizer

    if len(rows) == 0:
        raise ValueError("goal fine-tuning: no rows to train on")
    labels = head_labels(rows)
    torch.manual_seed(config.seed)
    order_rng = random.Random(config.seed)
    base = minilm_model_dir()
    tokenizer = AutoTokenizer.from_pretrained(base, local_files_only=True)
    model = AutoModel.from_pretrained(base, local_files_only=True)
    dim = int(model.config.hidden_size)
    heads = torch.nn.ModuleDict({s: torch.nn.Linear(dim, len(labels[s])) for s in SLOTS})
    targets = {s: torch.tensor([labels[s].index(r.slots[s]) for r in rows]) for s in SLOTS}
    optimiser = torch.optim.AdamW([{"params": model.parameters(), "lr": config.lr_encoder},
                                   {"params": heads.parameters(), "lr": config.lr_heads}],
                                  weight_decay=config.weight_decay)
    per_epoch = (len(rows) + config.batch - 1) // config.batch
    total = config.epochs * per_epoch
    schedule = torch.optim.lr_scheduler.LambdaLR(
        optimiser, lambda i: min(1.0, (i + 1) / max(1, config.warmup)) * max(0.0, 1.0 - i / total))
    losses = []
    model.train()
    bar = tqdm(total=total, desc="fine-tune reader", unit="batch", disable=not progress)
    for _ in range(config.epochs):
        order = list(range(len(rows)))
        order_rng.shuffle(order)
        for start in range(0, len(order), config.batch):
            idx = order[start:start + config.batch]
            batch = tokenizer([rows[j].text for j in idx], padding=True, truncation=True, max_length=128,
                              return_tensors="pt")
            hidden = model(**batch).last_hidden_state
            mask = batch["attention_mask"].unsqueeze(-1).to(hidden.dtype)
            x = torch.nn.functional.normalize((hidden * mask).sum(1) / mask.sum(1).clamp(min=1e-9), dim=-1)
            loss = sum(torch.nn.functional.cross_entropy(heads[s](x * config.scale), targets[s][idx]) for s in SLOTS)
            loss.backward()
            optimiser.step()
            schedule.step()
            optimiser.zero_grad()
            losses.append(loss.item())
            bar.update(1)
            bar.set_postfix(loss=f"{losses[-1]:.3f}")
    bar.close()
    encoder_dir = Path(folder) / ENCODER_DIR
    model.eval()
    model.save_pretrained(encoder_dir)
    tokenizer.save_pretrained(encoder_dir)
    weights = {s: (heads[s].weight.detach().numpy().T.copy() * config.scale, heads[s].bias.detach().numpy().copy())
               for s in SLOTS}
    meta = {**(meta or {}), "finetune": asdict(config), "n_train": len(rows), "final_loss": losses[-1]}
    reader = GoalReader(labels, weights, "minilm", SentenceEncoder(model_dir=encoder_dir), meta,
                        encoder_dir=encoder_dir)
    return reader, losses


DOUBT_GRID = (0.0, 0.5, 0.7, 0.8, 0.9, 0.95, 0.99, 1.0)


def choose_threshold(reader: GoalReader, rows: Sequence[GoalRow], x: np.ndarray) -> tuple[float, dict[float, float]]:
    """The doubt threshold (``DOUBT_GRID``) whose settled readings of ``rows`` (their rooms as the seen types)
    match most exactly, the lowest of equals; and the exact match of each. Rows with no room give 0."""
    from deder_kg_node.goal_reader import settle

    from deder_training.goals.goal_scoring import score

    if not rows or not any(r.room for r in rows):
        return 0.0, {}
    readings = reader.decode(x)
    exact = {t: score(rows, [settle(r, row.room, t)[0].slots() for r, row in zip(readings, rows, strict=True)])["exact_match"]
             for t in DOUBT_GRID}
    best = max(DOUBT_GRID, key=lambda t: (exact[t], -t))
    return best, exact
