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
