"""The ground-truth world state of one episode, with the indices that keep ``step()`` cheap.

Mirrors the fluents of ALFRED's PDDL domain (``alfworld/data/alfred.pddl``): ``atLocation``, ``holds``,
``inReceptacle``, ``inReceptacleObject``, ``opened``, ``isToggled``/``isOn``, ``isSliced``, ``isHot``,
``isCool``, ``isClean``. Objects inside a movable receptacle (a bowl, a mug) are also ``inReceptacle`` the
receptacle the bowl stands in, as in ALFWorld's initial states, and travel with the bowl.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

from deder_training.sim.naming import display_names
from deder_training.sim.scenes import SceneCatalog, default_catalog
from deder_training.sim.task import Task

START_LOCATION = "loc_bar_start"  # used when a task names no start location (generated scenes)


@dataclass(slots=True)
class Entity:
    """One object or receptacle instance with its current state flags."""

    id: str
    type: str
    name: str  # display name, e.g. "alarmclock 2"
    key: str  # sort key (lower-cased id): the engine lists things in this order
    is_receptacle: bool
    location: str = ""  # receptacles: where the agent stands to reach it
    object_location: str = ""  # objects: PDDL objectAtLocation ("" while held)
    parents: list[str] = field(default_factory=list)  # receptacles it is in/on (PDDL inReceptacle)
    container: str | None = None  # movable receptacle object it is inside
    openable: bool = False
    opened: bool = False
    pickupable: bool = False
    toggleable: bool = False
    toggled: bool = False  # PDDL isToggled: set by any toggle, never cleared
    is_on: bool = False
    sliceable: bool = False
    sliced: bool = False
    heatable: bool = False
    coolable: bool = False
    cleanable: bool = False
    hot: bool = False
    cool: bool = False
    clean: bool = False
    receptacle_object: bool = False  # movable receptacle (Bowl, Mug, ...)


@dataclass
class World:
    """Entities, their placement indices and the agent (location, hand, what it has seen)."""

    entities: dict[str, Entity]
    receptacles: list[str]  # sorted by key
    receptacles_at: dict[str, list[str]]  # location id -> receptacle ids there
    contents: dict[str, list[str]]  # receptacle id -> object ids in/on it, sorted by key
    inner: dict[str, list[str]]  # movable receptacle object id -> object ids inside
    location_names: dict[str, str]  # location id -> "loc N"
    agent_location: str
    catalog: SceneCatalog
    compat: frozenset[tuple[str, str]] | None = None  # (receptacle type, object type) pairs
    # ALFWorld's engine moves a bowl without its contents (only inReceptacle facts count); elsewhere the
    # contents travel with it, which pick_and_place_with_movable_recep needs.
    carry_contents: bool = True
    by_name: dict[str, str] = field(default_factory=dict)  # display name -> id
    by_type: dict[str, list[str]] = field(default_factory=dict)  # CamelCase type -> ids sorted by key
    at_receptacle: str | None = None  # the receptacle the agent last went to
    holding: str | None = None
    last_seen: dict[str, str] = field(default_factory=dict)  # object id -> receptacle id, agent's memory
    visited: set[str] = field(default_factory=set)  # receptacle ids the agent has looked into

    def get(self, entity_id: str) -> Entity:
        """The entity with this id (KeyError if none)."""
        return self.entities[entity_id]

    def visible_receptacles(self) -> list[str]:
        """Receptacles at the agent's location."""
        return self.receptacles_at.get(self.agent_location, [])

    def parent(self, obj_id: str) -> str | None:
        """The first receptacle the object is in/on (None while held or nowhere)."""
        parents = self.entities[obj_id].parents
        return parents[0] if parents else None

    def is_accessible(self, receptacle_id: str) -> bool:
        """At the agent's location and open if openable (PDDL ``(or (not (openable ?r)) (opened ?r))``)."""
        r = self.entities[receptacle_id]
        return r.location == self.agent_location and (not r.openable or r.opened)

    def _insert(self, bucket: list[str], entity_id: str) -> None:
        keys = [self.entities[e].key for e in bucket]
        bucket.insert(bisect.bisect(keys, self.entities[entity_id].key), entity_id)

    def can_contain(self, receptacle_type: str, object_type: str) -> bool:
        """The task's ``canContain`` table where it has one (ALFWorld games), else the catalog's."""
        if self.compat is not None and receptacle_type not in self.catalog.movable_receptacles:
            return (receptacle_type, object_type) in self.compat
        return self.catalog.can_contain(receptacle_type, object_type)

    def remove_from(self, obj_id: str, receptacle_id: str) -> None:
        """PDDL ``(not (inReceptacle o r))`` for this one ``r``; what is inside ``o`` leaves ``r`` too."""
        obj = self.entities[obj_id]
        # Taken out of a bowl: no longer inside it (ALFWorld's PickupObject leaves inReceptacleObject be).
        if obj.container is not None and self.carry_contents:
            self.inner[obj.container].remove(obj_id)
            obj.container = None
        for moved in [obj_id, *self.inner.get(obj_id, [])] if self.carry_contents else [obj_id]:
            entity = self.entities[moved]
            if receptacle_id in entity.parents:
                entity.parents.remove(receptacle_id)
                self.contents[receptacle_id].remove(moved)
                entity.object_location = ""

    def place(self, obj_id: str, receptacle_id: str) -> None:
        """Put an object (and its contents) in/on a receptacle."""
        for moved in [obj_id, *self.inner.get(obj_id, [])] if self.carry_contents else [obj_id]:
            entity = self.entities[moved]
            if receptacle_id not in entity.parents:
                entity.parents.append(receptacle_id)
                self._insert(self.contents[receptacle_id], moved)
                entity.object_location = self.entities[receptacle_id].location

    def place_inside(self, obj_id: str, mrecep_id: str) -> None:
        """Put an object into a movable receptacle object; it joins the movable's receptacles too."""
        obj = self.entities[obj_id]
        obj.container = mrecep_id
        self._insert(self.inner.setdefault(mrecep_id, []), obj_id)
        for parent in self.entities[mrecep_id].parents:
            obj.parents.append(parent)
            self._insert(self.contents[parent], obj_id)


def build_world(task: Task, catalog: SceneCatalog | None = None) -> World:
    """The initial world of ``task``; flags the task leaves unset come from the catalog's type sets."""
    cat = catalog or default_catalog()
    locations = set(task.extra.get("locations", ()))
    start = task.extra.get("start_location") or START_LOCATION
    locations.add(start)
    entities: dict[str, Entity] = {}
    for i, spec in enumerate(task.objects):
        if spec.object_id in entities:
            raise ValueError(f"task {task.task_id}: object id {spec.object_id!r} appears twice")
        t = spec.object_type
        loc = spec.location
        if spec.is_receptacle and not loc:
            loc = f"loc_bar_{i}_bar_0_bar_0_bar_0"  # a distinct synthetic location per receptacle
        if spec.is_receptacle:
            locations.add(loc)
        entities[spec.object_id] = Entity(
            id=spec.object_id, type=t, name="", key=spec.object_id.lower(), is_receptacle=spec.is_receptacle,
            location=loc if spec.is_receptacle else "", object_location="" if spec.is_receptacle else loc,
            container=spec.container,
            parents=[p for p in (spec.parent, *spec.also_in) if p is not None],
            openable=spec.openable if spec.openable is not None else (spec.is_receptacle and cat.is_openable(t)),
            opened=spec.opened,
            pickupable=spec.pickupable if spec.pickupable is not None else not spec.is_receptacle,
            toggleable=t in cat.toggleable, toggled=spec.toggled, is_on=spec.toggled,
            sliceable=t in cat.sliceable, sliced=spec.sliced, heatable=t in cat.heatable,
            coolable=t in cat.coolable, cleanable=t in cat.cleanable, hot=spec.hot, cool=spec.cool,
            clean=spec.clean, receptacle_object=not spec.is_receptacle and t in cat.movable_receptacles,
        )
    names = display_names([*entities, *locations])
    for e in entities.values():
        e.name = names[e.id]
    receptacles = sorted((e for e in entities.values() if e.is_receptacle), key=lambda e: e.key)
    world = World(
        entities=entities, receptacles=[r.id for r in receptacles], receptacles_at={},
        contents={r.id: [] for r in receptacles}, inner={},
        location_names={loc: names[loc] for loc in locations}, agent_location=start, catalog=cat,
        compat=frozenset(map(tuple, task.extra["can_contain"])) if task.extra.get("can_contain") else None,
        carry_contents=task.source != "alfworld",
    )
    for r in receptacles:
        world.receptacles_at.setdefault(r.location, []).append(r.id)
    for e in sorted(entities.values(), key=lambda e: e.key):
        world.by_name[e.name] = e.id
        world.by_type.setdefault(e.type, []).append(e.id)
        if e.is_receptacle:
            continue
        parents = []
        for p in e.parents:
            if p in world.contents:
                parents.append(p)
                world.contents[p].append(e.id)
            elif p in entities and e.container is None:  # a parent given as a movable receptacle object
                e.container = p
            elif p not in entities:
                raise ValueError(f"task {task.task_id}: {e.id} starts in {p!r}, which is not in task.objects")
        e.parents = parents
        if not e.object_location and parents:  # generated objects lie where their receptacle is
            e.object_location = entities[parents[0]].location
        if e.container is not None and e.container not in entities:
            raise ValueError(f"task {task.task_id}: {e.id} starts inside {e.container!r}, not in task.objects")
        if e.container is not None:
            world.inner.setdefault(e.container, []).append(e.id)
    for e in entities.values() if world.carry_contents else ():  # a bowl's contents are where it is
        if e.container is not None and not e.parents:
            for parent in entities[e.container].parents:
                e.parents.append(parent)
                world._insert(world.contents[parent], e.id)
    return world
