"""One internal task representation shared by every task source (ALFWorld games, ALFRED trajectories,
procedural generation): the goal in ALFRED's ``pddl_params`` terms plus the full initial placement."""

from __future__ import annotations

from dataclasses import dataclass, field

TASK_TYPES: tuple[str, ...] = (
    "pick_and_place_simple",
    "pick_two_obj_and_place",
    "look_at_obj_in_light",
    "pick_clean_then_place_in_recep",
    "pick_heat_then_place_in_recep",
    "pick_cool_then_place_in_recep",
    "pick_and_place_with_movable_recep",
)


@dataclass(frozen=True)
class Goal:
    """ALFRED's goal parameters (``traj_data.json`` ``pddl_params``), types in ALFRED CamelCase."""

    task_type: str
    object_target: str
    parent_target: str = ""
    mrecep_target: str = ""
    toggle_target: str = ""
    object_sliced: bool = False

    def __post_init__(self) -> None:
        if self.task_type not in TASK_TYPES:
            raise ValueError(f"Goal.task_type: expected one of {TASK_TYPES}, got {self.task_type!r}")
        if not self.object_target:
            raise ValueError("Goal.object_target: expected an object type such as 'Apple', got ''")


@dataclass(frozen=True)
class ObjectSpec:
    """One object or receptacle instance at the start of an episode.

    ``object_id`` follows ALFWorld's PDDL ids where the source has them (``Apple_bar__minus_01_dot_20...``)
    and ``<Type>_<n>`` style ids for generated scenes; display names (``apple 2``) derive from them.
    """

    object_id: str
    object_type: str
    is_receptacle: bool = False
    parent: str | None = None  # the receptacle instance id this object starts in/on
    opened: bool = False
    toggled: bool = False
    sliced: bool = False
    dirty: bool = False
    # Added for the simulator (all optional; None = derive from the type via the SceneCatalog):
    location: str = ""  # receptacles: the ALFWorld location that reaches it; objects: objectAtLocation
    openable: bool | None = None
    pickupable: bool | None = None
    hot: bool = False
    cool: bool = False  # ALFWorld starts some fridge contents cool
    clean: bool = False
    container: str | None = None  # the movable receptacle object (bowl, mug, ...) it starts inside
    also_in: tuple[str, ...] = ()  # further receptacles it is in/on at once (a pan across two burners)


@dataclass(frozen=True)
class Task:
    """A task: what to achieve (goal, description) and the world it starts in (objects)."""

    task_id: str
    source: str  # "alfworld" | "alfred" | "procgen"
    scene: str  # e.g. "FloorPlan301"
    goal: Goal
    description: str  # templated ALFWorld goal text, e.g. "look at alarmclock under the desklamp."
    objects: tuple[ObjectSpec, ...]
    annotations: tuple[str, ...] = ()  # human ALFRED task descriptions, when the source has them
    expert_plan: tuple[str, ...] = ()  # ALFRED's high-level expert plan in the Table A.6 grammar
    extra: dict = field(default_factory=dict, compare=False, hash=False)

    @property
    def task_type(self) -> str:
        return self.goal.task_type


class TaskRejected(ValueError):
    """A task source (an ALFWorld game, an ALFRED trajectory) this simulator cannot turn into a ``Task``;
    ``reason`` (also ``str(exc)``) says why."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason
