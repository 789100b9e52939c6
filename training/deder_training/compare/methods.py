"""The rows of ``deder compare``: named methods of one harness, each a switch of the existing code.

A row trains through the pipeline with dotted overrides of PipelineConfig (an ablation of Φ_R's
objective or structure), or reuses another row's trained policy and changes only what happens at run time
(Figure 4's rationale views). Rows sharing the data config share its stages (D_exp, D_Rtn, the KG).
The paper's tables: Table 1 (main comparison), Table 2 (rationale dataset construction), Table 3
(embodied KG and L_Con), Table 4 (attention structure Ψ), Figure 4 (each rationale).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from deder_msgs_py.prompts import M_RATIONALES, QUERY_NAMES
from deder_msgs_py.rule_registry import RULE_NAMES

from deder_training.evaluation.rationale_views import RationaleView

#: The teachers that are LLMs (the construction rows' prompts mean nothing to the oracle).
LLM_TEACHERS = ("local", "openai")
TABLES = {
    "table1": "Table 1: embodied task planning, DeDer against the baselines",
    "table2": "Table 2: rationale dataset construction",
    "table3": "Table 3: embodied KG and contrastive learning",
    "table4": "Table 4: attention structure of the reasoning-policy",
    "figure4": "Figure 4: each rationale (run-time views of DeDer's rationale set)",
    "attribution": "What the learned policy adds: the rules alone, the model alone, and both (same tasks and seeds)",
}
#: A rule set by its switches (deder_msgs_py.rule_registry): the serving overrides of the attribution rows.
NO_RULES = dict.fromkeys(RULE_NAMES, False)
ALL_RULES = dict.fromkeys(RULE_NAMES, True)
AFFORD_ONLY = {**NO_RULES, "afford": True}


@dataclass(frozen=True)
class Method:
    """One row: ``overrides`` of the base PipelineConfig by dotted field name (a trained row), or
    ``policy_of`` another row whose trained policy it plays with ``view`` (a run-time row)."""

    name: str
    label: str
    tables: tuple[str, ...]
    overrides: dict[str, Any] = field(default_factory=dict)
    policy_of: str | None = None
    view: RationaleView = RationaleView()
    lm_planner: str | None = None
    """A language planner on an LM (``saycan``, ``zsp``, ``llm-planner``): not trained, played on the first
    trained row's tasks."""
    teachers: tuple[str, ...] = ()
    """The teacher kinds the row's switch needs (none: any): the dataset construction rows need an LLM,
    since the oracle answers from ground truth whatever the prompt says."""
    serving: dict[str, Any] = field(default_factory=dict)
    """Serving keys a run-time row changes (deder_msgs_py.serving): a rule set, free decoding."""
    builtin: str | None = None
    """A registered policy with no training (``rules-only``, ``expert``): played on the first trained row's
    tasks and seeds, with ``serving``'s rules."""

    @property
    def trains(self) -> bool:
        return self.policy_of is None and self.lm_planner is None and self.builtin is None


def _figure4() -> list[Method]:
    rows = [Method(f"omit-{name}", f"without rationale {i + 1} ({name})", ("figure4",), policy_of="deder",
                   view=RationaleView(omit=i)) for i, name in enumerate(QUERY_NAMES)]
    rows += [Method(f"first-{k}", f"rationales 1..{k}", ("figure4",), policy_of="deder", view=RationaleView(first=k))
             for k in range(1, M_RATIONALES)]
    return rows


#: Every row the harness has, by name. ``deder`` is the reference of every table.
METHODS: dict[str, Method] = {m.name: m for m in [
    Method("deder", "DeDer", ("table1", "table2", "table3", "table4", "figure4", "attribution")),
    # End2End: one GPT-2 from the task and the raw observation history straight to the plan (no Φ_R: it is
    # given no steps and not run); the same Φ_P size and budget as DeDer's.
    Method("end2end", "End2End", ("table1", "attribution"), {"train.planner.inputs": "observations", "kg.reasoner_input": "history",
                                               "train.reasoner_steps": 0, "train.copy_pretrain_steps": 0}),
    Method("saycan", "SayCan", ("table1", "attribution"), lm_planner="saycan"),
    Method("zsp", "ZSP", ("table1",), lm_planner="zsp"),
    Method("llm-planner", "LLM-Planner", ("table1",), lm_planner="llm-planner"),
    # SCoTD: plain few-shot prompting (fixed examples, no critic), 3 rationale sets sampled per state at
    # temperature 0.7, every one a D_Rtn row; Φ_R then Φ_P as DeDer's, same sizes and steps.
    Method("scotd", "SCoTD", ("table1",), {"rationales.mode": "few-shot", "rationales.samples": 3,
                                           "rationales.temperature": 0.7}, teachers=LLM_TEACHERS),
    # SCOTT: few-shot prompting with contrastive decoding against a perturbed plan, and counterfactual
    # rows (rationales for the perturbed plan) that only Φ_P trains on: it learns to follow its rationales.
    Method("scott", "SCOTT", ("table1",), {"rationales.mode": "few-shot", "rationales.decoding": "contrastive",
                                           "rationales.counterfactual": True}, teachers=("local",)),
    # Table 2's Few-shot: a fixed set of examples, no MDP-featured retrieval, no critic.
    Method("few-shot", "Few-shot", ("table2",), {"rationales.mode": "few-shot"}, teachers=LLM_TEACHERS),
    Method("no-lcon", "− L_Con", ("table3",), {"train.reasoner.contrastive_weight": 0.0}),
    Method("no-kg", "− KG", ("table3",), {"kg.reasoner_input": "history"}),
    Method("no-kg-lcon", "− KG & L_Con", ("table3",), {"kg.reasoner_input": "history",
                                                        "train.reasoner.contrastive_weight": 0.0}),
    Method("iterative", "Iterative", ("table4",), {"train.reasoner.mode": "iterative"}),
    Method("no-psi-c", "− Ψ_c", ("table4",), {"train.reasoner.psi": "gated"}),
    Method("no-psi-g", "− Ψ_g", ("table4",), {"train.reasoner.psi": "causal"}),
    Method("no-psi", "− Ψ_c & Ψ_g", ("table4",), {"train.reasoner.psi": "none"}),
    Method("psi-a", "DeDer w Ψ_a", ("table4",), {"train.reasoner.psi": "plain"}),
    *_figure4(),
    # What the learned policy adds (docs/rules.md): the same tasks and seeds, the rules without a model, the
    # model without rules (the paper's Φ_R -> Φ_P, over the plan grammar or free), with the affordance only.
    Method("rules-only", "rules only (no model)", ("attribution",), builtin="rules-only"),
    Method("deder-no-rules-free", "Φ_R → Φ_P, no rules, free decoding", ("attribution",), policy_of="deder",
           serving={**NO_RULES, "constrained": False}),
    Method("deder-no-rules", "Φ_R → Φ_P, no rules (plan grammar)", ("attribution",), policy_of="deder",
           serving=NO_RULES),
    Method("deder-afford", "Φ_R → Φ_P, grammar + affordance", ("attribution",), policy_of="deder",
           serving=AFFORD_ONLY),
    Method("end2end-no-rules", "End2End, no rules (plan grammar)", ("attribution",), policy_of="end2end",
           serving=NO_RULES),
    Method("end2end-afford", "End2End, grammar + affordance", ("attribution",), policy_of="end2end",
           serving=AFFORD_ONLY),
    Method("saycan-rules", "SayCan over the plans the rules leave", ("attribution",), lm_planner="saycan",
           serving=ALL_RULES),
    Method("expert", "the expert (privileged teacher)", ("attribution",), builtin="expert"),
]}
#: ``--methods attribution``: the rows of the attribution table (docs/rules.md).
ATTRIBUTION = tuple(name for name, m in METHODS.items() if "attribution" in m.tables)
#: Baseline methods of Table 1 the issue names that this harness does not have yet (a clear refusal).
PLANNED: tuple[str, ...] = ()
#: The baselines of Table 1 (``--methods``); ``--ablations all`` is every other row.
BASELINES = ("end2end", "saycan", "zsp", "llm-planner")
#: The distillation baselines of Table 1 (``--methods scotd scott``), with an LLM teacher.
DISTILLATION = ("scotd", "scott")
#: ``--ablations all``: every other row that runs on any teacher (``few-shot`` needs an LLM: name it).
ABLATIONS = tuple(name for name in METHODS if name != "deder" and name not in (*BASELINES, *DISTILLATION, *ATTRIBUTION)
                  and not METHODS[name].teachers)


def select(methods: list[str], ablations: list[str]) -> list[Method]:
    """The rows to run, in table order, each once: ``methods`` and ``ablations`` by name (``all``: every
    ablation); a run-time row brings the row whose policy it plays. Unknown names are a ValueError."""
    methods = [n for m in methods for n in (ATTRIBUTION if m == "attribution" else (m,))]
    names = list(methods) + (list(ABLATIONS) if "all" in ablations else [a for a in ablations if a != "all"])
    for name in names:
        if name in PLANNED:
            raise ValueError(f"method {name!r} is not in the harness yet (issue #16); available: {sorted(METHODS)}")
        if name not in METHODS:
            raise ValueError(f"unknown method {name!r}; available: {sorted(METHODS)}")
    chosen = {name: METHODS[name] for name in names}
    for method in list(chosen.values()):
        if method.policy_of is not None:
            chosen.setdefault(method.policy_of, METHODS[method.policy_of])
        if method.lm_planner is not None or method.builtin is not None:  # it plays the first trained row's tasks
            chosen.setdefault("deder", METHODS["deder"])
    return sorted(chosen.values(), key=lambda m: list(METHODS).index(m.name))


def check_teacher(methods: list[Method], teacher_kind: str) -> None:
    """Refuse rows whose switch needs another teacher than the base recipe's (every row, DeDer's
    included, uses the one teacher, so the rows differ by their switch alone).

    Raises:
        ValueError: naming the rows, the teacher they need and the --set that gives it.
    """
    refused = [m.name for m in methods if m.teachers and teacher_kind not in m.teachers]
    if refused:
        needs = sorted(set.intersection(*(set(m.teachers) for m in methods if m.name in refused)))
        raise ValueError(
            f"rows {refused} change how the teacher writes D_Rtn and need an LLM teacher ({' or '.join(needs)}), "
            f"got teacher.kind={teacher_kind!r} (the oracle answers from ground truth whatever the prompt says; "
            "contrastive decoding needs the local teacher's token log-probabilities): "
            f"add --set teacher.kind={needs[0]} (SmolLM2 in-process: every row, deder's included, then uses it)")
