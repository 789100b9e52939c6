"""Policy distillation (paper Algorithm 1): Φ_R with L_Rtn + L_Con, then Φ_P with L_Plan on Φ_R's output.

Checkpoints follow lerobot (``distill_checkpoints``): ``<out>/<reasoner|planner>/checkpoints/<step>/
{pretrained_model, training_state}`` plus a ``last`` link; calling the same function again with the same
output directory resumes from ``last`` (and refuses if the data changed). Batches are drawn from
``Random(seed, step)``, so a resumed run sees exactly the batches an uninterrupted one would. Metrics go to
``metrics.json``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import random
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
from deder_msgs_py.prompts import observation_inputs
from deder_planner_node.modeling_planner import PlanningPolicy
from deder_reasoner_node.losses import contrastive_loss, rationale_loss, slot_embeddings
from deder_reasoner_node.modeling_reasoner import ReasoningPolicy
from tqdm.auto import tqdm

from deder_training.learning import training_state, workers
from deder_training.learning.distill_checkpoints import config_json, distill_run_dir, resume_checkpoint, save_checkpoint
from deder_training.learning.distill_config import LR_SCHEDULES, PLANNER_ONLY, RESULT_NEUTRAL, DistillConfig  # noqa: F401 - re-exported: the loops' settings
from deder_training.learning.model_sizes import build_planning_policy, build_reasoning_policy
from deder_training.learning.tokenization import tokenizer_from_records

log = logging.getLogger(__name__)
Record = dict[str, Any]


def _worker_device(config: DistillConfig, team: workers.Workers | None = None) -> torch.device:
    """This worker's device for ``config.device`` (GPU ``local_rank`` with several CUDA workers)."""
    return (team or workers.current(config.device)).device(str(workers.resolve_device(config.device)))


def records_hash(records: Sequence[Record]) -> str:
    """sha256 of the rows as canonical JSON: the data identity stored in every checkpoint."""
    digest = hashlib.sha256()
    for row in records:
        digest.update(json.dumps(row, sort_keys=True, default=str).encode() + b"\n")
    return digest.hexdigest()


def _validate(records: Sequence[Record], m: int) -> None:
    if not records:
        raise ValueError("distillation needs at least one D_Rtn record")
    for i, row in enumerate(records):
        for key in ("task", "subgraph", "plan", "rationales"):
            if key not in row:
                raise ValueError(f"record {i} has no {key!r} (D_Rtn rows need task, subgraph, plan, rationales)")
        if len(row["rationales"]) != m:
            raise ValueError(f"record {i} has {len(row['rationales'])} rationales, the policy has m={m}")


def contrastive_triplets(records: Sequence[Record], anchors: Sequence[int], rng: random.Random) -> list[tuple[int, int, int]]:
    """Algorithm 1's B_Con: (anchor, positive = another KG with the same plan, negative = consecutive step).

    Anchors without a same-plan partner or without a neighbouring step are left out.
    """
    by_plan: dict[str, list[int]] = {}
    by_step: dict[tuple[Any, Any, int], int] = {}
    for i, row in enumerate(records):
        by_plan.setdefault(row["plan"], []).append(i)
        by_step[(row.get("task_id"), row.get("episode"), int(row.get("step", 0)))] = i
    out = []
    for a in anchors:
        row = records[a]
        key = (row.get("task_id"), row.get("episode"))
        positives = [j for j in by_plan[row["plan"]] if j != a]
        negatives = [
            j for s in (1, -1)
            if (j := by_step.get((*key, int(row.get("step", 0)) + s))) is not None and records[j]["plan"] != row["plan"]
        ]  # fmt: skip
        if positives and negatives:
            out.append((a, rng.choice(positives), rng.choice(negatives)))
    return out


def _loop(policy, steps: int, config: DistillConfig, run_dir: Path | None, data: dict, loss_fn, desc: str):
    """The shared optimisation loop: resume, AdamW, clip, log, checkpoint.

    ``loss_fn(policy, rng, part, parts)`` returns part ``part`` of ``parts``' share of the step's loss
    terms (the shares add up to the whole batch's terms). With data-parallel workers
    (deder_training.learning.workers) each takes its ``grad_accum`` parts, the gradients are summed over the
    workers and only the main process writes checkpoints; one process with ``grad_accum`` 1 computes
    the whole batch in one part.
    """
    team = workers.current(config.device)
    resumed, start, metrics, state_dir = resume_checkpoint(run_dir, type(policy).from_pretrained, data)
    if resumed is not None:
        policy = resumed.train()
        if team.main:
            log.info("%s: resuming from step %d", desc, start)
    device = _worker_device(config, team)
    policy.to(device)
    team.broadcast_parameters(policy)
    optimizer = torch.optim.AdamW([p for p in policy.parameters() if p.requires_grad], lr=config.lr)
    if state_dir is not None:
        training_state.load_training_state(state_dir, optimizer)
    scaler = torch.amp.GradScaler(device.type, enabled=config.mixed_precision == "fp16")
    parts = team.world * config.grad_accum
    trainable = [p for p in policy.parameters() if p.requires_grad]
    policy.train()
    bar = tqdm(range(start, steps), initial=start, total=steps, desc=desc, disable=not (config.progress and team.main))
    for step in bar:
        for group in optimizer.param_groups:
            group["lr"] = config.lr_at(step, steps)
        optimizer.zero_grad(set_to_none=True)
        totals: dict[str, float] = {}
        for part in team.my_parts(config.grad_accum):
            rng = random.Random(config.seed * 1_000_003 + step)  # every part draws the same global batch
            with workers.autocast(config.mixed_precision, device):
                terms = loss_fn(policy, rng, part, parts)
            if terms["loss"].requires_grad:  # a part may hold no row of a small batch
                scaler.scale(terms["loss"]).backward()
            for k, v in terms.items():
                totals[k] = totals.get(k, 0.0) + float(v.detach())
        workers.optimizer_step(team, optimizer, scaler, trainable, config.grad_clip)
        values = team.sum_values(totals)
        bar.set_postfix({k: f"{v:.3f}" for k, v in values.items()}, refresh=False)
        if step == 0 or (step + 1) % config.log_every == 0:
            metrics.append({"step": step + 1, **values})
        if team.main and ((step + 1) % config.save_every == 0 or step + 1 == steps):
            save_checkpoint(run_dir, policy, optimizer, step + 1, config, data, metrics)
    return policy.cpu().eval(), metrics


def reasoner_terms(
    policy: ReasoningPolicy, records: Sequence[Record], batch: Sequence[int], rng: random.Random,
    chunk_rows: int | None = 8, part: int = 0, parts: int = 1,
) -> dict[str, torch.Tensor]:  # fmt: skip
    """L_Rtn on all KGs of the step and L_Con on its Algorithm-1 triplets, from one encoder pass per row.

    The rows (anchors, positives, negatives) are encoded in chunks of ``chunk_rows`` rows of similar
    subgraph length, so a short graph is not padded to the longest of the step: the same losses as one
    padded batch (padding is masked out), at about two thirds of the arithmetic. None: one batch.

    ``part`` of ``parts`` (data-parallel workers, gradient accumulation): the triplets are dealt out
    round-robin, each row's L_Rtn is counted by one part (the first whose triplets use it), and the terms
    come back as this part's share of the whole step's means, so the parts' terms add up to ``parts=1``'s.
    """
    triplets = contrastive_triplets(records, batch, rng)
    all_rows = list(dict.fromkeys([*batch, *(j for t in triplets for j in t[1:])]))
    owner = {r: 0 for r in all_rows}
    if parts > 1:
        owner = {}
        for k, t in enumerate(triplets):
            for r in t:
                owner.setdefault(r, k % parts)
        for k, r in enumerate(r for r in all_rows if r not in owner):
            owner[r] = k % parts
    my_triplets = triplets[part::parts]
    rows = list(dict.fromkeys([*(r for r in all_rows if owner[r] == part), *(j for t in my_triplets for j in t)]))
    if not rows:
        zero = torch.zeros((), device=next(policy.parameters()).device)
        return {"loss": zero, "l_rtn": zero, "l_con": zero}
    where = {r: i for i, r in enumerate(rows)}
    size = len(rows) if chunk_rows is None else max(1, chunk_rows)
    by_length = sorted(range(len(rows)), key=lambda i: len(records[rows[i]]["subgraph"]))
    log_lik, emb = {}, [None] * len(rows)
    for start in range(0, len(rows), size):
        part_rows = by_length[start : start + size]
        sel = [records[rows[i]] for i in part_rows]
        z_hat, mask = policy.prompted_encodings(
            [r["task"] for r in sel], [r["subgraph"] for r in sel], [r["rationales"] for r in sel]
        )  # (n, m, T, d)
        mine = [k for k, i in enumerate(part_rows) if owner[rows[i]] == part]
        if mine:  # L_Rtn of the rows this part counts (the others are here for L_Con only)
            pick = torch.tensor(mine, dtype=torch.long) if len(mine) < len(part_rows) else slice(None)
            ll = policy.rationale_log_likelihood(z_hat[pick], mask[pick], [sel[k]["rationales"] for k in mine])
            for j, k in enumerate(mine):
                log_lik[part_rows[k]] = ll[j]
        e = slot_embeddings(z_hat, mask)  # (n, m, d)
        for k, i in enumerate(part_rows):
            emb[i] = e[k]
    # L_Rtn on every KG of the step (anchors, positives, negatives): they are encoded for L_Con anyway,
    # so this triples the supervised rows per step for the cost of the extra decoder passes.
    counted = [log_lik[i] for i in sorted(log_lik)]
    l_rtn = (rationale_loss(torch.stack(counted), policy.config.rationale_weights) * (len(counted) / len(all_rows))
             if counted else torch.zeros((), device=emb[0].device))
    embeddings = torch.stack(emb)  # (R, m, d)
    pick = lambda k: embeddings[torch.tensor([where[t[k]] for t in my_triplets], dtype=torch.long)]  # noqa: E731
    l_con = contrastive_loss(pick(0), pick(1), pick(2), policy.config.contrastive_margin)
    if triplets:
        l_con = l_con * (len(my_triplets) / len(triplets))
    return {"loss": l_rtn + policy.config.contrastive_weight * l_con, "l_rtn": l_rtn, "l_con": l_con}


def train_reasoning_policy(records: Sequence[Record], config: DistillConfig, tokenizer=None,
                           init: ReasoningPolicy | None = None) -> ReasoningPolicy:
    """Algorithm 1, first loop: fit Φ_R (backbone and θ_Pre, θ_Pos, θ_Dec, Ψ) with L_Rtn + L_Con.

    ``init``: continue from this trained Φ_R (its tokenizer and config; no copy pretraining), as an
    aggregation round does (deder_training.data.dagger).
    """
    # SCOTT's counterfactual rows teach Φ_P to follow its rationales; Φ_R learns only the expert's plans.
    # (Their words are in the tokenizer all the same: Φ_P reads them through it.)
    everything, records = records, [r for r in records if not r.get("counterfactual")]
    if init is not None:
        _validate(records, init.config.m)
        policy = init.train()
    else:
        _validate(records, config.reasoner.m)
        tokenizer = tokenizer or tokenizer_from_records(everything, ground=config.reasoner.ground_task)
        policy = build_reasoning_policy(config.size, tokenizer, config.reasoner, config.seed, config.pretrained_t5)
    data = {"records_sha256": records_hash(records), "n_records": str(len(records))}
    n = len(records)
    run_dir = distill_run_dir(config, "reasoner")
    resuming = run_dir is not None and (run_dir / "checkpoints" / "last").exists()
    if (config.copy_pretrain_steps and init is None and not resuming
            and not getattr(policy.backbone, "deder_pretrained", False)):
        from deder_task.grounding import reasoner_input

        from deder_training.learning.pretrain import pretrain_copy

        texts = [reasoner_input(r["task"], r["subgraph"], policy.config.ground_task) for r in records]
        team = workers.current(config.device)
        policy.backbone.to(_worker_device(config, team))
        pretrain_copy(policy.backbone, policy.tokenizer, texts, config.copy_pretrain_steps, lr=config.lr,
                      seed=config.seed, max_input_tokens=config.reasoner.max_input_tokens,
                      progress=config.progress and team.main, team=team, grad_accum=config.grad_accum,
                      precision=config.mixed_precision)

    def loss_fn(p: ReasoningPolicy, rng: random.Random, part: int, parts: int) -> dict[str, torch.Tensor]:
        batch = rng.sample(range(n), min(config.batch_size, n))
        return reasoner_terms(p, records, batch, rng, part=part, parts=parts)

    policy, metrics = _loop(policy, config.reasoner_steps, config, run_dir, data, loss_fn, "Φ_R")
    policy.metrics = metrics
    policy.provenance = (config_json(config), data)  # what save_pretrained of the final policy records
    return policy


def generate_rationales(reasoner: ReasoningPolicy, records: Sequence[Record], batch_size: int = 256,
                        progress: bool = True) -> list[list[str]]:  # fmt: skip
    """Φ_R's own rationale set for every record (the planner's training input in Algorithm 1), in the
    records' order; each batch is decoded by ``generate_batch`` in chunks of similar input length. With
    data-parallel workers each decodes every ``world``-th batch and all get the whole list (each batch is
    decoded exactly as one process would)."""
    team = workers.current()
    starts = list(range(0, len(records), batch_size))[team.rank :: team.world]  # data-parallel: blocks dealt out
    mine: dict[int, list[list[str]]] = {}
    with tqdm(total=len(records), desc="Φ_R rationales", unit="row", disable=not (progress and team.main)) as bar:
        for i in starts:
            chunk = records[i : i + batch_size]
            mine[i] = reasoner.generate_batch([r["task"] for r in chunk], [r["subgraph"] for r in chunk])
            bar.update(len(chunk) * team.world)
    blocks = team.gather_objects(mine)
    return [rationales for i in sorted(blocks) for rationales in blocks[i]]


def train_planning_policy(records: Sequence[Record], reasoner: ReasoningPolicy, config: DistillConfig,
                          init: PlanningPolicy | None = None) -> PlanningPolicy:
    """Algorithm 1, second loop: fit Φ_P with L_Plan on rationales the trained Φ_R generates.

    Φ_R is frozen in this loop, so its rationales are generated once up front instead of per batch.
    ``init``: continue from this trained Φ_P instead of a fresh one (an aggregation round).
    """
    _validate(records, reasoner.config.m)
    if config.planner.inputs == "observations":  # End2End: no rationales, the task and the KG-stage text
        rationales = [observation_inputs(r["task"], r["subgraph"]) for r in records]
    elif config.planner_rationales == "generated":
        # A counterfactual row (SCOTT) keeps the teacher's rationales for its perturbed plan: Φ_R would
        # write the expert's, and the row is there to make Φ_P follow the rationales it is given.
        factual = [i for i, r in enumerate(records) if not r.get("counterfactual")]
        reasoner.to(_worker_device(config))
        generated = generate_rationales(reasoner, [records[i] for i in factual], progress=config.progress)
        reasoner.cpu()
        rationales = [list(r["rationales"]) for r in records]
        for i, written in zip(factual, generated, strict=True):
            rationales[i] = written
    else:
        rationales = [list(r["rationales"]) for r in records]
    if init is not None:
        policy = init.train()
    else:
        policy = build_planning_policy(config.size, reasoner.tokenizer, config.planner, config.seed,
                                       config.pretrained_gpt2)
    data = {"records_sha256": records_hash(records), "n_records": str(len(records)), "rationales_sha256": records_hash([{"r": r} for r in rationales])}
    plans = [r["plan"] for r in records]
    n = len(records)

    def loss_fn(p: PlanningPolicy, rng: random.Random, part: int, parts: int) -> dict[str, torch.Tensor]:
        batch = rng.sample(range(n), min(config.planner_batch_size, n))
        mine = workers.split(batch, parts)[part]
        if not mine:
            return {"loss": torch.zeros(())}
        loss = p.plan_loss([rationales[b] for b in mine], [plans[b] for b in mine])
        return {"loss": loss * (len(mine) / len(batch))}  # this part's share of the batch mean

    policy, metrics = _loop(policy, config.planner_steps, config, distill_run_dir(config, "planner"), data, loss_fn, "Φ_P")
    policy.metrics = metrics
    policy.provenance = (config_json(config), data)  # what save_pretrained of the final policy records
    return policy
