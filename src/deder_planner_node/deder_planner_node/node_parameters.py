"""planner_node's parameters: the policy node's own (checkpoint, diagnostics; ``managed_policy``) and, once a
checkpoint is configured, its decoding parameters with the checkpoint's values as defaults."""

from __future__ import annotations

from typing import Any

from deder_ros_common.managed_policy import policy_parameters
from deder_ros_common.param_spec import ParamSpec, positive_int
from deder_ros_common.serving_params import serving_specs

KG_WAIT_S = 1.0  # the KG of a step normally arrives long before its rationales; this covers a slow hop

PARAMETERS = policy_parameters("PlanningPolicy save_pretrained directory")


def decoding_specs(config: Any, serving: Any) -> dict[str, ParamSpec]:
    """Length (the checkpoint's PlannerConfig ``config``) and the serving keys planner_node applies:
    constrained decoding, affordance, beams and the no-progress guard, their defaults the policy folder's
    serving.json (``serving``; beams it leaves open are the checkpoint's)."""
    return {
        "max_new_tokens": ParamSpec(config.max_new_tokens, positive_int,
                                    "most tokens of one plan string (default: the checkpoint's)"),
        **serving_specs("planner_node", serving, {"num_beams": config.num_beams}),
    }
