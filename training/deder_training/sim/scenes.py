"""Scene facts read at run time from the installed ``alfworld`` package (never copied into this repo).

Sources inside the wheel: ``gen/layouts/FloorPlan<N>-objects.json`` (types present in a scene),
``gen/layouts/FloorPlan<N>-openable.json`` (each static receptacle instance and the agent pose that reaches
it), ``gen/constants.py`` (receptacle compatibility and the heatable/coolable/... type sets; parsed with
``ast`` so none of its side effects or optional dependencies matter) and ``data/alfred.pddl`` (which
receptacle types the Heat/Cool/Clean actions need and which tools slice).
"""

from __future__ import annotations

import ast
import functools
import importlib.util
import json
import re
from dataclasses import dataclass
from pathlib import Path

from deder_training.sim.naming import TypeNames, mangle_alfred_id

_CONSTANT_NAMES = (
    "OBJECTS", "RECEPTACLES", "MOVABLE_RECEPTACLES", "OPENABLE_CLASS_LIST", "VAL_RECEPTACLE_OBJECTS",
    "VAL_ACTION_OBJECTS",
)
_ROOM_TYPES = {0: "Kitchen", 2: "LivingRoom", 3: "Bedroom", 4: "Bathroom"}  # scene number // 100


class AlfworldDataMissing(RuntimeError):
    """The ``alfworld`` wheel (or one of its data files) is not installed."""


def alfworld_root() -> Path:
    """The installed ``alfworld`` package directory (``pip install --no-deps alfworld==0.4.2``)."""
    spec = importlib.util.find_spec("alfworld")
    if spec is None or not spec.submodule_search_locations:
        raise AlfworldDataMissing("package 'alfworld' not found; run: pip install --no-deps alfworld==0.4.2")
    return Path(next(iter(spec.submodule_search_locations)))


def _subscript(node: ast.expr, found: dict[str, object]) -> tuple[dict, object] | None:
    """``NAME['key']`` on an already-read dict -> (that dict, key)."""
    if isinstance(node, ast.Subscript) and isinstance(node.value, ast.Name) and node.value.id in found:
        target = found[node.value.id]
        if isinstance(target, dict):
            return target, ast.literal_eval(node.slice)
    return None


def read_constants(path: Path) -> dict[str, object]:
    """The literal tables of ``gen/constants.py`` named in ``_CONSTANT_NAMES``.

    Besides plain literal assignments this follows the file's later edits of those dicts
    (``VAL_RECEPTACLE_OBJECTS['DiningTable'] = VAL_RECEPTACLE_OBJECTS['TableTop']`` and ``del ...``).
    """
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found: dict[str, object] = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and len(node.targets) == 1:
            target = node.targets[0]
            if isinstance(target, ast.Name) and target.id in _CONSTANT_NAMES:
                found[target.id] = ast.literal_eval(node.value)
            elif (slot := _subscript(target, found)) is not None:
                source = _subscript(node.value, found)
                slot[0][slot[1]] = source[0][source[1]] if source else ast.literal_eval(node.value)
        elif isinstance(node, ast.Delete):
            for target in node.targets:
                if (slot := _subscript(target, found)) is not None:
                    slot[0].pop(slot[1], None)
    missing = set(_CONSTANT_NAMES) - set(found)
    if missing:
        raise AlfworldDataMissing(f"{path}: constants {sorted(missing)} not found")
    return found


def _action_block(domain: str, action: str) -> str:
    match = re.search(rf"\(:action {action}\b(.*?)(?=\(:action |\Z)", domain, re.S)
    if match is None:
        raise AlfworldDataMissing(f"alfred.pddl: action {action} not found")
    # Drop PDDL comments so commented-out alternatives never count.
    return re.sub(r";[^\n]*", "", match.group(1))


def read_domain_rules(domain: str) -> dict[str, frozenset[str]]:
    """Receptacle types each state-change action needs and the tool types SliceObject accepts."""
    rules = {}
    for action in ("HeatObject", "CoolObject", "CleanObject"):
        rules[action] = frozenset(re.findall(r"\(receptacleType \?r (\w+)Type\)", _action_block(domain, action)))
    rules["SliceObject"] = frozenset(re.findall(r"\(objectType \?ko (\w+)Type\)", _action_block(domain, "SliceObject")))
    return rules


@dataclass(frozen=True)
class ReceptacleInstance:
    """A static receptacle of a scene: ALFRED id, type, the pose that reaches it and its PDDL location."""

    object_id: str  # ALFRED id, e.g. "Sink|-01.90|+00.97|-01.50|SinkBasin"
    object_type: str  # e.g. "SinkBasin"
    pose: tuple[float, float, int, int]  # x, z, rotation (deg), horizon (deg)
    location: str  # ALFWorld location id, e.g. "loc_bar__minus_5_bar__minus_6_bar_3_bar_45"

    @property
    def pddl_id(self) -> str:
        """The ALFWorld PDDL spelling of ``object_id``."""
        return mangle_alfred_id(self.object_id)


@dataclass(frozen=True)
class SceneInfo:
    """One of the 120 ALFRED scenes: its room type, static receptacles and object types present."""

    name: str
    room_type: str
    receptacles: tuple[ReceptacleInstance, ...]
    object_types: tuple[str, ...]


def location_id(pose: tuple[float, float, int, int]) -> str:
    """ALFWorld's location id for an agent pose (grid of 0.25 m, rotation in quarter turns)."""
    parts = (round(pose[0] / 0.25), round(pose[1] / 0.25), int(pose[2]) // 90, int(pose[3]))
    return "loc" + "".join("_bar_" + (f"_minus_{-p}" if p < 0 else str(p)) for p in parts)


class SceneCatalog:
    """Scene -> receptacle instances and object types; type properties and compatibility."""

    def __init__(self, root: Path | None = None) -> None:
        self.root = root or alfworld_root()
        consts = read_constants(self.root / "gen" / "constants.py")
        self.object_types: frozenset[str] = frozenset(consts["OBJECTS"]) | frozenset(consts["MOVABLE_RECEPTACLES"])
        self.receptacle_types: frozenset[str] = frozenset(consts["RECEPTACLES"])
        self.movable_receptacles: frozenset[str] = frozenset(consts["MOVABLE_RECEPTACLES"])
        self.openable_types: frozenset[str] = frozenset(consts["OPENABLE_CLASS_LIST"])
        self._contains = {r: frozenset(o) for r, o in consts["VAL_RECEPTACLE_OBJECTS"].items()}
        actions = consts["VAL_ACTION_OBJECTS"]
        self.heatable = frozenset(actions["Heatable"])
        self.coolable = frozenset(actions["Coolable"])
        self.cleanable = frozenset(actions["Cleanable"])
        self.toggleable = frozenset(actions["Toggleable"])
        self.sliceable = frozenset(actions["Sliceable"])
        domain_path = self.root / "data" / "alfred.pddl"
        if not domain_path.exists():
            raise AlfworldDataMissing(f"{domain_path} not found")
        self.domain_text = domain_path.read_text(encoding="utf-8")
        self.domain_rules = read_domain_rules(self.domain_text)
        self.types = TypeNames(self.object_types | self.receptacle_types | {"Sink", "Bathtub"})

    @functools.cached_property
    def scenes(self) -> tuple[str, ...]:
        """Every scene name with layout files, sorted by scene number (FloorPlan1 ... FloorPlan430)."""
        names = [p.name[: -len("-objects.json")] for p in (self.root / "gen" / "layouts").glob("FloorPlan*-objects.json")]
        return tuple(sorted(names, key=lambda n: int(n[len("FloorPlan"):])))

    @functools.cache  # noqa: B019 - the catalog lives for the whole process
    def scene(self, name: str) -> SceneInfo:
        """Facts of one scene, e.g. ``scene("FloorPlan301")``; raises KeyError for an unknown scene."""
        if name not in self.scenes:
            raise KeyError(f"unknown scene {name!r}; expected one of FloorPlan1..FloorPlan430")
        layout = self.root / "gen" / "layouts"
        object_types = json.loads((layout / f"{name}-objects.json").read_text())
        openable = json.loads((layout / f"{name}-openable.json").read_text())
        receptacles = []
        for object_id, pose in sorted(openable.items()):
            rtype = object_id.split("|")[-1] if object_id.count("|") == 4 else object_id.split("|")[0]
            p = (float(pose[0]), float(pose[1]), int(pose[2]), int(pose[3]))
            receptacles.append(ReceptacleInstance(object_id, rtype, p, location_id(p)))
        room = _ROOM_TYPES.get(int(name[len("FloorPlan"):]) // 100, "Kitchen")
        return SceneInfo(name, room, tuple(receptacles), tuple(sorted(object_types)))

    def can_contain(self, receptacle_type: str, object_type: str) -> bool:
        """ALFRED's compatibility table (``VAL_RECEPTACLE_OBJECTS``): may ``object_type`` go in/on it?"""
        return object_type in self._contains.get(receptacle_type, ())

    def compatible_receptacles(self, object_type: str) -> frozenset[str]:
        """Receptacle types that accept ``object_type``."""
        return frozenset(r for r, objs in self._contains.items() if object_type in objs)

    def is_openable(self, receptacle_type: str) -> bool:
        """Whether instances of the type start closed and must be opened (Fridge, Cabinet, ...)."""
        return receptacle_type in self.openable_types


@functools.lru_cache(maxsize=1)
def default_catalog() -> SceneCatalog:
    """The process-wide catalog over the installed alfworld wheel."""
    return SceneCatalog()
