"""Data-parallel training workers under ``torchrun`` or ``accelerate launch`` (one process: a no-op).

Every worker holds the whole model and draws the same global batch from ``Random(seed, step)``; the
batch is cut into ``world x grad_accum`` parts (``split``), each worker computes its parts' share of the
loss (a part's mean times its share of the global count, so the shares add up to the one-process loss),
and the gradients are summed over the workers before the optimizer step (``sum_gradients``). The
optimizer state therefore stays identical on every worker, checkpoints are written by the main process
only, and a stopped run resumes on any number of workers. Process-group set-up (gloo on CPU, NCCL on
GPU, the ranks) is accelerate's ``PartialState``; mixed precision is torch autocast (``precision``).
"""

from __future__ import annotations

import atexit
import os
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import timedelta

import torch

#: How long a worker waits at a barrier for the main process (which alone runs the data stages,
#: an aggregation round's rollouts and evaluation): longer than any of those on a slow machine.
BARRIER_TIMEOUT = timedelta(hours=12)


def launched_world_size() -> int:
    """The number of worker processes torchrun / accelerate launch started (1 when run directly)."""
    return int(os.environ.get("WORLD_SIZE", "1"))


def resolve_device(name: str) -> torch.device:
    """``torch.device(name)``, with a clear error for a malformed name or a CUDA device that is absent."""
    try:
        device = torch.device(name)
    except (RuntimeError, TypeError) as err:
        raise ValueError(f"device must be a torch device such as cpu or cuda, got {name!r}") from err
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {name!r}: this torch build sees no CUDA device (torch.cuda.is_available() is False)")
    if device.type not in ("cpu", "cuda"):
        raise ValueError(f"device must be cpu or cuda[:N], got {name!r}")
    return device


@dataclass(frozen=True)
class Workers:
    """This process's place among the data-parallel workers."""

    rank: int = 0
    world: int = 1
    local_rank: int = 0
    local_world: int = 1

    @property
    def main(self) -> bool:
        """True on the process that writes checkpoints, logs and runs the non-training stages."""
        return self.rank == 0

    def barrier(self) -> None:
        """Wait until every worker gets here (nothing with one process)."""
        if self.world > 1:
            torch.distributed.barrier()

    def device(self, requested: str) -> torch.device:
        """The device of this worker: ``requested`` with one process; with several and a CUDA
        request, GPU ``local_rank`` (one GPU per worker)."""
        device = torch.device(requested)
        if self.world > 1 and device.type == "cuda":
            return torch.device("cuda", self.local_rank)
        return device

    def my_parts(self, grad_accum: int) -> list[int]:
        """Indices of this worker's parts among the ``world * grad_accum`` parts of a global batch."""
        return [self.rank * grad_accum + a for a in range(grad_accum)]

    def sum_gradients(self, parameters: Sequence[torch.nn.Parameter]) -> None:
        """Sum every parameter's gradient over the workers (in place, one flat all-reduce)."""
        if self.world == 1:
            return
        params = [p for p in parameters if p.requires_grad]
        for p in params:  # a parameter no part touched still takes part in the reduction
            if p.grad is None:
                p.grad = torch.zeros_like(p)
        flat = torch.cat([p.grad.reshape(-1) for p in params])
        torch.distributed.all_reduce(flat, op=torch.distributed.ReduceOp.SUM)
        offset = 0
        for p in params:
            n = p.numel()
            p.grad.copy_(flat[offset : offset + n].view_as(p.grad))
            offset += n

    def sum_values(self, values: dict[str, float]) -> dict[str, float]:
        """Each logged loss term summed over the workers (every worker gets the totals)."""
        if self.world == 1 or not values:
            return values
        keys = sorted(values)
        flat = torch.tensor([values[k] for k in keys], dtype=torch.float64)
        torch.distributed.all_reduce(flat, op=torch.distributed.ReduceOp.SUM)
        return dict(zip(keys, flat.tolist(), strict=True))

    def gather_objects(self, mine: dict) -> dict:
        """The union of every worker's ``mine`` (picklable values keyed by disjoint keys)."""
        if self.world == 1:
            return dict(mine)
        everyone: list = [None] * self.world
        torch.distributed.all_gather_object(everyone, mine)
        return {k: v for part in everyone for k, v in part.items()}

    def broadcast_parameters(self, module: torch.nn.Module) -> None:
        """Copy the main process's weights to every worker (they start identical by seed; this makes
        sure of it, whatever a device's nondeterminism did)."""
        if self.world == 1:
            return
        for tensor in [*module.parameters(), *module.buffers()]:
            torch.distributed.broadcast(tensor.data, src=0)


_CURRENT: Workers | None = None


def current(device: str = "cpu") -> Workers:
    """This process's ``Workers``; the first call under a launcher joins the process group (gloo for
    a CPU ``device``, NCCL for CUDA) through accelerate's ``PartialState``."""
    global _CURRENT
    if _CURRENT is not None:
        return _CURRENT
    if launched_world_size() <= 1:
        _CURRENT = Workers()
        return _CURRENT
    from accelerate import PartialState

    state = PartialState(cpu=torch.device(device).type == "cpu", timeout=BARRIER_TIMEOUT)
    local_world = int(os.environ.get("LOCAL_WORLD_SIZE", state.num_processes))
    _CURRENT = Workers(state.process_index, state.num_processes, state.local_process_index, local_world)
    # a worker that exits with its gloo group still joined can abort in C++ at interpreter shutdown
    # ("terminate called without an active exception"): leave the group on the way out
    atexit.register(finish)
    return _CURRENT


def optimizer_step(team: Workers, optimizer: torch.optim.Optimizer, scaler: torch.amp.GradScaler,
                   parameters: Sequence[torch.nn.Parameter], grad_clip: float) -> None:
    """The end of a step whose parts have been backpropagated: gradients summed over the workers,
    unscaled (fp16), clipped to ``grad_clip``, one optimizer step."""
    params = list(parameters)
    team.sum_gradients(params)
    scaler.unscale_(optimizer)
    torch.nn.utils.clip_grad_norm_(params, grad_clip)
    scaler.step(optimizer)
    scaler.update()


def finish() -> None:
    """Leave the process group (a no-op with one process); ``current`` joins again if called later."""
    global _CURRENT
    if _CURRENT is not None and _CURRENT.world > 1 and torch.distributed.is_initialized():
        torch.distributed.destroy_process_group()
    _CURRENT = None


def split(items: Sequence, parts: int) -> list[list]:
    """``items`` in ``parts`` round-robin parts (part k holds items k, k + parts, ...); some may be empty."""
    return [list(items[k::parts]) for k in range(parts)]


def autocast(precision: str, device: torch.device) -> torch.autocast:
    """torch autocast in ``precision`` (bf16 / fp16) on ``device``; disabled for ``no``."""
    dtype = torch.float16 if precision == "fp16" else torch.bfloat16
    return torch.autocast(device_type=device.type, dtype=dtype, enabled=precision != "no")
