"""Task grounding: the object types a task's words name, in the KG's CamelCase spelling.

A task reaches the students in the words of whoever wrote it: ALFWorld's templated goals spell a type in
lower case and run together (``put some alarmclock on desk``), ALFRED's human annotators use everyday
words (``Put the keys on the couch`` for KeyChain and Sofa). The knowledge graph and the plans name the
same things ``AlarmClock``, ``KeyChain``, ``Sofa``. A small Φ_R does not learn that mapping from a few
hundred tasks: the session-12 failure analysis (docs/RESULTS.md) found most lost games pick up an object
the task does not name. ``ground_task`` makes the link explicit, so Φ_R's input carries the names it has to
copy: ``task: put the keys on the couch objects: KeyChain Sofa graph: ...`` (not in the paper; our
extension, a switch of ReasonerConfig).

The type vocabulary is ALFRED's own list (``alfworld`` wheel, ``gen/constants.py`` ``OBJECTS_WSLICED``,
read at run time) plus the types the retrieved subgraph names; each type is matched in its run-together
form (``alarmclock``), its words (``alarm clock``) and their plurals. ``ALIASES`` adds the everyday words;
they were chosen by counting, over ALFRED's train annotations, the words annotators use for a goal type
whose own name they do not write (e.g. GarbageCan: trash, bin; DeskLamp: lamp). An ambiguous word
(``table``) names every candidate type, the ones the subgraph holds first.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Iterable, Sequence

from deder_msgs_py import prompts

# everyday words -> the ALFRED types they name (candidates in order of how often annotators meant them)
ALIASES: dict[str, tuple[str, ...]] = {
    "table": ("DiningTable", "SideTable", "CoffeeTable", "Desk"),
    "end table": ("SideTable",), "night stand": ("SideTable",), "nightstand": ("SideTable",),
    "stand": ("SideTable",), "counter": ("CounterTop",), "kitchen counter": ("CounterTop",),
    "sink": ("SinkBasin", "Sink"), "tub": ("BathtubBasin",), "bathtub": ("BathtubBasin", "Bathtub"), "bath": ("BathtubBasin",),
    "trash": ("GarbageCan",), "trash can": ("GarbageCan",), "bin": ("GarbageCan",), "garbage": ("GarbageCan",),
    "trashcan": ("GarbageCan",), "lamp": ("DeskLamp", "FloorLamp"), "light": ("DeskLamp", "FloorLamp"),
    "keys": ("KeyChain",), "key": ("KeyChain",), "key ring": ("KeyChain",), "soap": ("SoapBar", "SoapBottle"),
    "bar of soap": ("SoapBar",), "chair": ("ArmChair", "Chair"), "couch": ("Sofa",),
    "glass": ("Cup",), "cup": ("Cup", "Mug"), "coffee cup": ("Mug",), "sponge": ("DishSponge",),
    "knife": ("Knife", "ButterKnife"), "refrigerator": ("Fridge",), "remote": ("RemoteControl",),
    "coffee maker": ("CoffeeMachine",), "coffee pot": ("CoffeeMachine",), "rag": ("Cloth",),
    "phone": ("CellPhone",), "stove": ("StoveBurner",),
    "burner": ("StoveBurner",), "cupboard": ("Cabinet",), "scoop": ("Ladle",), "clock": ("AlarmClock",),
    "tissues": ("TissueBox",), "tissue": ("TissueBox",), "skillet": ("Pan",), "container": ("Bowl",),
    "cabbage": ("Lettuce",), "trophy": ("Statue",), "figurine": ("Statue",), "computer": ("Laptop",),
    "disc": ("CD",), "tv": ("Television",), "salt shaker": ("SaltShaker",), "shaker": ("PepperShaker", "SaltShaker"),
    "toilet paper roll": ("ToiletPaper",), "toilet paper holder": ("ToiletPaperHanger",),
    "cushion": ("Pillow",), "racket": ("TennisRacket",), "bat": ("BaseballBat",), "card": ("CreditCard",),
    "bottle": ("SoapBottle", "SprayBottle", "WineBottle", "Glassbottle"), "pencil": ("Pencil",),
    "disk": ("CD",), "dvd": ("CD",), "candlestick": ("Candle",), "grinder": ("PepperShaker",),
    "pepper grinder": ("PepperShaker",), "spray": ("SprayBottle",), "cleaner": ("SprayBottle",),
    "lotion": ("SoapBottle",), "soap dispenser": ("SoapBottle",), "soap container": ("SoapBottle",),
    "dispenser": ("SoapBottle",), "toilet paper dispenser": ("ToiletPaperHanger",), "tube": ("ToiletPaper",),
    "news paper": ("Newspaper",), "loveseat": ("Sofa",), "vault": ("Safe",), "foot stool": ("Ottoman",),
    "footstool": ("Ottoman",), "rack": ("Cart", "Shelf"), "metal rack": ("Cart",), "wire rack": ("Cart",),
    "bedside table": ("SideTable",), "large spoon": ("Ladle",),
    "towel": ("HandTowel", "Towel", "Cloth"),
    # session 29, counted the same way: a knife by the look of ALFRED's Knife, a spoon by its Ladle's; the TV
    # stand is mostly a Dresser in ALFRED's rooms (70 of 109), the kitchen island a DiningTable (67 of 106)
    "yellow knife": ("Knife",), "metal knife": ("Knife",), "large knife": ("Knife",), "big knife": ("Knife",),
    "sharp knife": ("Knife",), "golden spoon": ("Ladle",), "gold spoon": ("Ladle",), "serving spoon": ("Ladle",),
    "big spoon": ("Ladle",), "soup spoon": ("Ladle",), "large metal spoon": ("Ladle",), "table lamp": ("DeskLamp",),
    "tv stand": ("Dresser", "CoffeeTable", "TVStand"), "television stand": ("Dresser", "CoffeeTable", "TVStand"),
    "island": ("DiningTable", "CounterTop"), "kitchen island": ("DiningTable", "CounterTop"),
}
_LONGEST = 4  # words in the longest phrase matched
_CAMEL_WORD = re.compile(r"[A-Z]+(?![a-z])|[A-Z][a-z]*|[a-z]+|\d+")
_INSTANCE_SUFFIX = re.compile(r" \d+$")


@functools.cache
def alfred_types() -> tuple[str, ...]:
    """ALFRED's object and receptacle types (CamelCase), from the ``alfworld`` wheel when installed; else
    the types ``ALIASES`` names (the grounding then also knows the subgraph's own names)."""
    try:
        from alfworld.gen import constants  # a plain-data module: no simulator, no torch

        return tuple(constants.OBJECTS_WSLICED)
    except (ImportError, AttributeError):
        return tuple(sorted({t for types in ALIASES.values() for t in types}))


# ALFRED's receptacles that are never picked up (``alfworld`` wheel, ``gen/constants.py``
# ``STATIC_RECEPTACLES``), and its lamps: what a goal's object can never be.
_STATIC_RECEPTACLES = (
    "ArmChair", "Bathtub", "BathtubBasin", "Bed", "Cabinet", "Cart", "CoffeeMachine", "CoffeeTable", "CounterTop",
    "Desk", "DiningTable", "Drawer", "Dresser", "Fridge", "GarbageCan", "HandTowelHolder", "LaundryHamper",
    "Microwave", "Ottoman", "PaintingHanger", "Safe", "Shelf", "SideTable", "Sink", "SinkBasin", "Sofa",
    "StoveBurner", "Toaster", "Toilet", "ToiletPaperHanger", "TowelHolder", "TVStand",
)
LAMPS = ("DeskLamp", "FloorLamp")
# the receptacles that are carried too (``MOVABLE_RECEPTACLES``)
MOVABLE_RECEPTACLES = ("Bowl", "Box", "Cup", "Mug", "Pan", "Plate", "Pot")


@functools.cache
def static_receptacles() -> frozenset[str]:
    """The receptacle types no goal picks up (CamelCase), the wheel's list when installed."""
    try:
        from alfworld.gen import constants

        return frozenset(constants.STATIC_RECEPTACLES)
    except (ImportError, AttributeError):
        return frozenset(_STATIC_RECEPTACLES)


def named_objects(task: str) -> list[str]:
    """The types ``task`` names that a goal could have the agent carry (no static receptacle, no lamp), in
    the order it names them: ``Move a tomato from the table to the fridge`` -> [Tomato]."""
    fixed = static_receptacles() | set(LAMPS)
    return [t for t in ground_task(task) if t not in fixed]


def task_words(text: str) -> list[str]:
    """``text``'s words, lower case, punctuation dropped."""
    return re.sub(r"[^a-z0-9]+", " ", text.lower()).split()


def _forms(camel: str) -> set[tuple[str, ...]]:
    """``AlarmClock`` -> {(alarmclock,), (alarmclocks,), (alarm, clock), (alarm, clocks)}."""
    words = [w.lower() for w in _CAMEL_WORD.findall(camel)] or [camel.lower()]
    joined = "".join(words)
    forms = {(joined,), tuple(words)}
    for form in list(forms):
        last = form[-1]
        forms |= {(*form[:-1], last + "s"), (*form[:-1], last + "es")}
    return forms


@functools.cache
def _phrase_table(types: tuple[str, ...]) -> dict[tuple[str, ...], tuple[str, ...]]:
    table: dict[tuple[str, ...], tuple[str, ...]] = {}
    for camel in types:
        for form in _forms(camel):
            table[form] = (*table.get(form, ()), camel) if camel not in table.get(form, ()) else table[form]
    for words, candidates in ALIASES.items():
        key = tuple(words.split())  # an everyday word wins over a type of the same spelling (sink -> SinkBasin)
        table[key] = table[(*key[:-1], key[-1] + "s")] = table[(*key[:-1], key[-1] + "es")] = candidates
    return table


def ground_task(task: str, present: Iterable[str] = ()) -> list[str]:
    """The types ``task`` names, in the order it names them (longest phrase first at each word).

    ``present``: KG node names (types or ``Type N`` instances) that resolve an ambiguous word: its
    candidates the subgraph holds come first and, if any is held, alone.
    """
    out: list[str] = []
    for _, _, candidates in ground_phrases(task, present):
        out += [c for c in candidates if c not in out]
    return out


def ground_phrases(task: str, present: Iterable[str] = ()) -> list[tuple[int, int, tuple[str, ...]]]:
    """Each phrase of ``task`` that names types: (the index of its first word in ``task_words(task)``,
    the index after its last, the types it may name), in order; ``present`` as in ``ground_task``."""
    held = {_INSTANCE_SUFFIX.sub("", name) for name in present}
    types = tuple(sorted(set(alfred_types()) | {h for h in held if h[:1].isupper() and " " not in h}))
    table = _phrase_table(types)
    words, out, i = task_words(task), [], 0
    while i < len(words):
        for n in range(min(_LONGEST, len(words) - i), 0, -1):
            candidates = table.get(tuple(words[i : i + n]))
            if candidates:
                if len(candidates) > 1 and any(c in held for c in candidates):
                    candidates = tuple(c for c in candidates if c in held)
                out.append((i, i + n, candidates))
                i += n
                break
        else:
            i += 1
    return out


def grounded_task(task: str, present: Sequence[str] = ()) -> str:
    """``task`` followed by the types it names: ``put the keys on the couch objects: KeyChain Sofa``."""
    return f"{task.strip()} objects: {' '.join(ground_task(task, present))}".rstrip()


def reasoner_input(task: str, subgraph: str, ground: bool = False) -> str:
    """Encoder text of Φ_R for one step (``deder_msgs_py.prompts.reasoner_input``).

    ``ground``: the task is followed by the KG types its words name (``grounded_task``, the subgraph's
    names resolving ambiguous words): ``task: put the keys on the couch objects: KeyChain Sofa``.
    """
    if ground:
        task = grounded_task(task, sorted(prompts.subgraph_entities(subgraph)))
    return prompts.reasoner_input(task, subgraph)


def iterative_reasoner_input(task: str, subgraph: str, query: str, previous: Sequence[str], ground: bool = False) -> str:
    """Encoder text for the ``Iterative`` variant (``deder_msgs_py.prompts.iterative_reasoner_input``), its
    task grounded as in ``reasoner_input`` when ``ground``."""
    if ground:
        task = grounded_task(task, sorted(prompts.subgraph_entities(subgraph)))
    return prompts.iterative_reasoner_input(task, subgraph, query, previous)
