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

from deder_training.evaluation.rationale_views import RationaleView

TABLES = {
    "table1": "Table 1: embodied task planning, DeDer against the baselines",
    "table2": "Table 2: rationale dataset construction",
    "table3": "Table 3: embodied KG and contrastive learning",
    "table4": "Table 4: attention structure of the reasoning-policy",
    "figure4": "Figure 4: each rationale (run-time views of DeDer's rationale set)",
}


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
    """A language planner on an LM (``saycan``): not trained, played on the first trained row's tasks."""

    @property
    def trains(self) -> bool:
        return self.policy_of is None and self.lm_planner is None


def _figure4() -> list[Method]:
    rows = [Method(f"omit-{name}", f"without rationale {i + 1} ({name})", ("figure4",), policy_of="deder",
                   view=RationaleView(omit=i)) for i, name in enumerate(QUERY_NAMES)]
    rows += [Method(f"first-{k}", f"rationales 1..{k}", ("figure4",), policy_of="deder", view=RationaleView(first=k))
             for k in range(1, M_RATIONALES)]
    return rows


#: Every row the harness has, by name. ``deder`` is the reference of every table.
METHODS: dict[str, Method] = {m.name: m for m in [
    Method("deder", "DeDer", ("table1", "table3", "table4", "figure4")),
    # End2End: one GPT-2 from the task and the raw observation history straight to the plan (no Φ_R: it is
    # given no steps and not run); the same Φ_P size and budget as DeDer's.
    Method("end2end", "End2End", ("table1",), {"train.planner.inputs": "observations", "kg.reasoner_input": "history",
                                               "train.reasoner_steps": 0, "train.copy_pretrain_steps": 0}),
    Method("saycan", "SayCan", ("table1",), lm_planner="saycan"),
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
]}
#: Baseline methods of Table 1 the issue names that this harness does not have yet (a clear refusal).
PLANNED = ("scotd", "scott", "zsp", "llm-planner", "few-shot")
#: The baselines of Table 1 (``--methods``); ``--ablations all`` is every other row.
BASELINES = ("end2end", "saycan")
ABLATIONS = tuple(name for name in METHODS if name != "deder" and name not in BASELINES)


def select(methods: list[str], ablations: list[str]) -> list[Method]:
    """The rows to run, in table order, each once: ``methods`` and ``ablations`` by name (``all``: every
    ablation); a run-time row brings the row whose policy it plays. Unknown names are a ValueError."""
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
        if method.lm_planner is not None:  # it plays the tasks of the first trained row
            chosen.setdefault("deder", METHODS["deder"])
    return sorted(chosen.values(), key=lambda m: list(METHODS).index(m.name))
