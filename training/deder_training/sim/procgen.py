"""Procedural tasks for all 7 ALFRED types over the 120 real scene layouts (the embedded default).

Rules (seeded, deterministic): a scene's receptacles are its layout's static receptacle instances plus one
generated instance of each static receptacle type the scene lists but the layout file lacks (GarbageCan,
CoffeeMachine, StoveBurner, ...). Each pickupable type the scene lists gets 1-3 instances, each placed on a
compatible receptacle (ALFRED's ``VAL_RECEPTACLE_OBJECTS``): a type uniformly, then one of its instances;
lamps stand on a surface.
A goal is drawn only if the scene can achieve it, and the goal's objects never start in the goal receptacle.
Descriptions use ALFWorld's templates (``alfworld/gen/goal_library.py``), e.g. "put a clean apple in fridge.".
"""

from __future__ import annotations

import hashlib
import random
from collections.abc import Sequence

from deder_training.sim.naming import display_type, mangle_alfred_id
from deder_training.sim.scenes import SceneCatalog, default_catalog
from deder_training.sim.task import TASK_TYPES, Goal, ObjectSpec, Task

# ALFWorld's goal templates (goal_library.py 'templates'), plain and sliced variants.
TEMPLATES: dict[str, tuple[str, ...]] = {
    "pick_and_place_simple": ("put a {obj} in {recep}.", "put some {obj} on {recep}."),
    "pick_two_obj_and_place": ("put two {obj} in {recep}.", "find two {obj} and put them in {recep}."),
    "look_at_obj_in_light": ("look at {obj} under the {toggle}.", "examine the {obj} with the {toggle}."),
    "pick_clean_then_place_in_recep": ("put a clean {obj} in {recep}.", "clean some {obj} and put it in {recep}."),
    "pick_heat_then_place_in_recep": ("put a hot {obj} in {recep}.", "heat some {obj} and put it in {recep}."),
    "pick_cool_then_place_in_recep": ("put a cool {obj} in {recep}.", "cool some {obj} and put it in {recep}."),
    "pick_and_place_with_movable_recep": (
        "put {obj} in a {mrecep} and then put them in {recep}.", "put a {mrecep} of {obj} in {recep}.",
        "put {obj} {mrecep} in {recep}."),
}
SLICED_TEMPLATES: dict[str, tuple[str, ...]] = {
    "pick_and_place_simple": ("slice {obj} and put in {recep}.", "put sliced {obj} in {recep}."),
    "pick_two_obj_and_place": ("put two sliced {obj} in {recep}.", "find two sliced {obj} and put them in {recep}."),
    "look_at_obj_in_light": ("look at sliced {obj} under the {toggle}.", "examine the sliced {obj} with the {toggle}."),
    "pick_clean_then_place_in_recep": ("put a clean slice of {obj} in {recep}.",
                                       "clean some sliced {obj} and put it in {recep}."),
    "pick_heat_then_place_in_recep": ("put a hot slice of {obj} in {recep}.",
                                      "heat some sliced {obj} and put it in {recep}."),
    "pick_cool_then_place_in_recep": ("put a cool slice of {obj} in {recep}.",
                                      "cool some sliced {obj} and put it in {recep}."),
    "pick_and_place_with_movable_recep": (
        "put sliced {obj} in a {mrecep} and then put them in {recep}.", "put a {mrecep} of sliced {obj} in {recep}.",
        "put sliced {obj} {mrecep} in {recep}."),
}
LAMPS = ("DeskLamp", "FloorLamp")
LAMP_SURFACES = ("Desk", "SideTable", "Dresser", "CoffeeTable", "DiningTable", "TVStand", "Shelf", "CounterTop")
KNIVES = ("Knife", "ButterKnife")
_STATE_RECEPTACLE = {"pick_clean_then_place_in_recep": "SinkBasin", "pick_heat_then_place_in_recep": "Microwave",
                     "pick_cool_then_place_in_recep": "Fridge"}


def describe_goal(goal: Goal, variant: int = 0) -> str:
    """ALFWorld's templated goal text; ``variant`` picks among the type's templates (modulo their count)."""
    table = SLICED_TEMPLATES if goal.object_sliced else TEMPLATES
    options = table[goal.task_type]
    return options[variant % len(options)].format(
        obj=goal.object_target.lower(), recep=goal.parent_target.lower(), mrecep=goal.mrecep_target.lower(),
        toggle=goal.toggle_target.lower())


def template_count(goal: Goal) -> int:
    """How many description templates exist for this goal."""
    return len((SLICED_TEMPLATES if goal.object_sliced else TEMPLATES)[goal.task_type])


def task_rng(seed: int, *parts: object) -> random.Random:
    """A private RNG keyed by ``seed`` and ``parts`` (stable across processes, unlike ``hash``)."""
    key = "/".join(str(p) for p in (seed, *parts)).encode()
    return random.Random(int.from_bytes(hashlib.sha256(key).digest()[:8], "big"))


def scene_receptacles(catalog: SceneCatalog, scene: str) -> list[ObjectSpec]:
    """The layout's static receptacles plus one generated instance of each listed static type it lacks."""
    info = catalog.scene(scene)
    # A layout id whose display name disagrees with its type (FloorPlan420's "Bathtub|...|SinkBasin" shows as
    # "bathtubbasin" but is a SinkBasin) would make type-level plans ungroundable: leave it out.
    specs = [ObjectSpec(object_id=r.pddl_id, object_type=r.object_type, is_receptacle=True, location=r.location)
             for r in info.receptacles if display_type(r.pddl_id) == r.object_type.lower()]
    have = {r.object_type for r in specs}
    for t in info.object_types:
        if t in catalog.receptacle_types and t not in catalog.movable_receptacles and t not in have:
            specs.append(ObjectSpec(object_id=mangle_alfred_id(f"{t}|gen|01"), object_type=t, is_receptacle=True))
    return specs


def pickupable_types(catalog: SceneCatalog, scene: str) -> list[str]:
    """Object types of the scene that some receptacle accepts (movable receptacles included)."""
    return sorted(t for t in catalog.scene(scene).object_types if catalog.compatible_receptacles(t))


def feasible_goals(catalog: SceneCatalog, scene: str, task_type: str, sliced: bool) -> list[Goal]:
    """Every goal of ``task_type`` the scene can achieve."""
    recep_types = sorted({r.object_type for r in scene_receptacles(catalog, scene)})
    objs = pickupable_types(catalog, scene)
    present = set(catalog.scene(scene).object_types)
    if sliced and not (present & set(KNIVES)):
        return []
    if sliced:
        objs = [o for o in objs if o in catalog.sliceable]
    lamp_ok = any(r in recep_types for r in LAMP_SURFACES)
    present = {t for t in present if t not in LAMPS or lamp_ok}

    def placeable(t: str, avoid: str = "") -> bool:  # some receptacle other than the goal one takes it
        return any(catalog.can_contain(r, t) for r in recep_types if r != avoid)

    objs = [o for o in objs if o in present]
    goals = []
    for o in objs:
        if not placeable(o):
            continue
        if o in catalog.movable_receptacles and task_type != "pick_and_place_simple":
            continue
        parents = [p for p in recep_types if catalog.can_contain(p, o) and placeable(o, avoid=p)]
        if task_type in ("pick_and_place_simple", "pick_two_obj_and_place"):
            goals += [Goal(task_type, o, parent_target=p, object_sliced=sliced) for p in parents]
        elif task_type == "look_at_obj_in_light":
            goals += [Goal(task_type, o, toggle_target=lamp, object_sliced=sliced) for lamp in LAMPS if lamp in present]
        elif task_type in _STATE_RECEPTACLE:
            pool = {"pick_clean_then_place_in_recep": catalog.cleanable, "pick_heat_then_place_in_recep":
                    catalog.heatable, "pick_cool_then_place_in_recep": catalog.coolable}[task_type]
            if o in pool and _STATE_RECEPTACLE[task_type] in recep_types:
                goals += [Goal(task_type, o, parent_target=p, object_sliced=sliced) for p in parents
                          if p != _STATE_RECEPTACLE[task_type]]
        else:  # pick_and_place_with_movable_recep
            for m in sorted(present & catalog.movable_receptacles):
                if catalog.can_contain(m, o):
                    goals += [Goal(task_type, o, parent_target=p, mrecep_target=m, object_sliced=sliced)
                              for p in recep_types if catalog.can_contain(p, m) and placeable(m, avoid=p)
                              and placeable(o, avoid=p)]
    return goals


def place_objects(catalog: SceneCatalog, scene: str, goal: Goal, rng: random.Random,
                  keep: dict[str, str] | None = None) -> tuple[ObjectSpec, ...]:
    """Receptacles plus a random placement of the scene's objects satisfying the goal's needs.

    ``keep`` maps object ids to parents that must not move (the Seen category re-places only the rest).
    """
    receps = scene_receptacles(catalog, scene)
    by_type: dict[str, list[str]] = {}
    for r in receps:
        by_type.setdefault(r.object_type, []).append(r.object_id)
    need = {goal.object_target: 2 if goal.task_type == "pick_two_obj_and_place" else 1}
    if goal.mrecep_target:
        need[goal.mrecep_target] = 1
    if goal.toggle_target:
        need[goal.toggle_target] = 1
    if goal.object_sliced:
        need.setdefault(next(k for k in KNIVES if k in catalog.scene(scene).object_types), 1)
    lamps = set(LAMPS) & set(catalog.scene(scene).object_types)
    types = sorted(set(pickupable_types(catalog, scene)) | set(need) | lamps)
    keep = keep or {}
    objects: list[ObjectSpec] = []
    for t in types:
        if t in LAMPS:
            options = [rt for rt in LAMP_SURFACES if rt in by_type]
        else:
            options = sorted(rt for rt in by_type if catalog.can_contain(rt, t))
        if t in (goal.object_target, goal.mrecep_target):
            # The goal must not start satisfied: its objects never start in/on the goal receptacle type.
            options = [rt for rt in options if rt != goal.parent_target] or options
        if not options:
            continue
        count = max(need.get(t, 0), rng.randint(1, 3) if t not in LAMPS else 1)
        for k in range(count):
            oid = mangle_alfred_id(f"{t}|{scene}|{k + 1:02d}")
            # A receptacle type first, then one of its instances: 26 drawers do not swallow every object.
            parent = keep.get(oid) or rng.choice(by_type[rng.choice(options)])
            objects.append(ObjectSpec(object_id=oid, object_type=t, parent=parent))
    return tuple(receps) + tuple(objects)


def generate_tasks(n: int, seed: int, scenes: Sequence[str] | None = None,
                   task_types: Sequence[str] | None = None, sliced_fraction: float = 0.0,
                   catalog: SceneCatalog | None = None, prefix: str = "procgen") -> list[Task]:
    """``n`` procedural tasks cycling through ``task_types`` (default all 7) over ``scenes`` (default all 120).

    Raises:
        ValueError: ``n`` negative, an unknown task type or scene, or no scene can host a requested type.
    """
    catalog = catalog or default_catalog()
    if n < 0:
        raise ValueError(f"generate_tasks: n must be >= 0, got {n}")
    types = tuple(task_types or TASK_TYPES)
    bad = [t for t in types if t not in TASK_TYPES]
    if bad:
        raise ValueError(f"generate_tasks: unknown task types {bad}; expected some of {TASK_TYPES}")
    pool = tuple(scenes or catalog.scenes)
    unknown = [s for s in pool if s not in catalog.scenes]
    if unknown:
        raise ValueError(f"generate_tasks: unknown scenes {unknown[:5]}")
    tasks = []
    for i in range(n):
        rng = task_rng(seed, prefix, i)
        task_type = types[i % len(types)]
        sliced = rng.random() < sliced_fraction
        for scene in rng.sample(pool, len(pool)):
            goals = (feasible_goals(catalog, scene, task_type, sliced)
                     or feasible_goals(catalog, scene, task_type, False))
            if goals:
                break
        else:
            raise ValueError(f"generate_tasks: no scene among {len(pool)} can host {task_type}")
        goal = rng.choice(goals)
        variant = rng.randrange(template_count(goal))
        tasks.append(Task(
            task_id=f"{prefix}/{seed}/{i:05d}", source="procgen", scene=scene, goal=goal,
            description=describe_goal(goal, variant), objects=place_objects(catalog, scene, goal, rng),
            extra={"seed": seed, "index": i, "template": variant}))
    return tasks
