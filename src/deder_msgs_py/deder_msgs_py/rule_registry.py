"""Every agent-side rule in one place: its name (its switch, a serving.json key: deder_msgs_py.serving), a
one-line purpose, the data it was developed on, and where it runs. None is in the paper, whose policy is
Φ_R -> Φ_P with beam search over the plan grammar: ``--rules none``. ``--rules all`` is the shipped default;
``--rules NAME,...`` keeps only those. Plain data, no rclpy (docs/rules.md is the table in prose).

"Developed on" says where each rule was chosen, as docs/RESULTS.md's lever table records it: most were kept
after they won episodes on the procedural categories (50 tasks per category, seed 0 of the task seed the
default reports) or on the ALFWorld valid_seen games, the splits the figures of sessions up to 30 were then
reported on. Those splits are spent for these rules; held-out figures need another task seed and other games.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Rule:
    """One agent-side rule."""

    name: str  # its switch: a serving.json key, a node parameter, the CLI flag --<name with ->
    purpose: str
    developed_on: str  # where it was chosen (docs/RESULTS.md's lever table)
    node: str  # the node that applies it (the in-process DederPolicy applies it at the same point)
    needs: tuple[str, ...] = ()  # rules it only refines (off, they leave it nothing to do)


RULES: tuple[Rule, ...] = (
    Rule("afford", "constrained decoding writes only the plans the KG affords now (what is where, where the "
         "agent stands, what it holds)", "the reported procedural categories, 3 seeds (session 15); valid_seen games",
         "planner_node"),
    Rule("goal_filter", "of the afforded plans, only those the goal calls for: pick up only its objects, put them "
         "only where it puts them, heat / cool / clean / slice / toggle only as it asks (the task itself when it is "
         "a goal template, else Φ_R's goal rationale)", "the reported procedural categories (sessions 18, 19, 24)",
         "planner_node", ("afford",)),
    Rule("pinned_steps", "where the KG pins the expert's next plan down (carry what is ready to its place, the knife "
         "before a cut, the heat at the station), only that plan", "the reported procedural categories, 3 seeds "
         "(session 25)", "planner_node", ("afford", "goal_filter")),
    Rule("end_check", "no End before the KG shows Φ_R's sub-goal and every condition of its goal done",
         "the reported procedural categories, 3 seeds (sessions 16, 17)", "planner_node", ("afford",)),
    Rule("goal_words", "Φ_R's goal rationale made to agree with what a human instruction's words say (object, state, "
         "receptacle, slicing, count)", "valid_seen games, human (sessions 20, 22, 28, 29); valid_train annotations "
         "(session 23)", "planner_node", ("afford", "goal_filter")),
    Rule("guard", "never a plan that changed nothing, closes a cycle or undoes the last one; End only on Φ_R's End; "
         "fall back to the next beam", "the reported procedural categories (sessions 3, 6, 9, 15, 17)", "planner_node"),
    Rule("search_memory", "no GotoLocation that can only go back to receptacles looked into for nothing the task names",
         "the reported procedural categories, 3 seeds (session 18)", "kg_node", ("guard",)),
    Rule("translate_goal", "a human instruction read as the goal template Φ_R's first goal rationale grounds to, the "
         "episode's task from then on", "valid_seen games, human (session 20)", "kg_node"),
    Rule("seen_goal", "a goal's lamp or receptacle the words leave open (\"the lamp\", \"the table\") taken from the "
         "types the room shows", "valid_seen games, human (sessions 28, 29)", "kg_node"),
)

RULE_NAMES: tuple[str, ...] = tuple(rule.name for rule in RULES)
BY_NAME: dict[str, Rule] = {rule.name: rule for rule in RULES}
#: The rules goal_affordance.goal_afford applies to the afforded plans (planner_node's, DederPolicy's).
GOAL_RULES: tuple[str, ...] = ("goal_filter", "pinned_steps", "end_check", "goal_words")


def parse_rules(spec: str) -> dict[str, bool]:
    """``all`` | ``none`` | ``NAME,NAME,...`` -> every rule's switch (on for the named ones).

    Raises:
        ValueError: an empty spec or an unknown name (the message lists the known ones).
    """
    text = str(spec).strip()
    if text == "all":
        return dict.fromkeys(RULE_NAMES, True)
    if text == "none":
        return dict.fromkeys(RULE_NAMES, False)
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in BY_NAME]
    if not names or unknown:
        raise ValueError(f"rules: expected all, none or a comma-separated list of {', '.join(RULE_NAMES)}; "
                         f"got {spec!r}" + (f" (unknown: {', '.join(unknown)})" if unknown else ""))
    return {name: name in names for name in RULE_NAMES}


def rules_text(switches: dict[str, bool]) -> str:
    """``all``, ``none`` or the names on, comma-separated: the one-word form of a rule set."""
    on = [name for name in RULE_NAMES if switches.get(name)]
    if len(on) == len(RULE_NAMES):
        return "all"
    return ",".join(on) if on else "none"
