"""planner_node's parameters: the policy node's own (checkpoint, diagnostics; ``managed_node``) and, once a
checkpoint is configured, its decoding parameters with the checkpoint's values as defaults."""

from __future__ import annotations

from typing import Any

from deder_ros_common.managed_node import policy_parameters
from deder_ros_common.param_spec import ParamSpec, boolean, positive_int

KG_WAIT_S = 1.0  # the KG of a step normally arrives long before its rationales; this covers a slow hop

PARAMETERS = policy_parameters("PlanningPolicy save_pretrained directory")


def decoding_specs(config: Any) -> dict[str, ParamSpec]:
    """Beam width, length, constrained decoding and the no-progress guard; defaults from the checkpoint's
    PlannerConfig ``config``."""
    return {
        "num_beams": ParamSpec(config.num_beams, positive_int, "beam size of the plan decoder (default: the checkpoint's)"),
        "max_new_tokens": ParamSpec(config.max_new_tokens, positive_int,
                                    "most tokens of one plan string (default: the checkpoint's)"),
        # Off by default, as in DederPolicy; on, plans may only name the objects present in the KG.
        "constrained_decoding": ParamSpec(False, boolean, "restrict decoding to Table A.6 plans over the objects in the KG"),
        "afford": ParamSpec(True, boolean, "with constrained_decoding, only the plans the KG affords (KnowledgeGraph.afford)"),
        "avoid_futile_repeat": ParamSpec(config.avoid_futile_repeat, boolean,
                                         "no-progress guard: skip KnowledgeGraph.avoid's plans, and End unless Φ_R's next action is End"),
    }
