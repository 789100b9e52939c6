"""What a human instruction's words say about its goal: the state asked for, the receptacle the object
goes to, a count of two, a slice. Plain logic over ``grounding``'s words, no model.

Φ_R translates an instruction into one of ALFWorld's goal templates (``goal_templates``), and a small Φ_R gets
the slots of that template wrong more often than the words themselves leave any doubt about:
``Put a cold egg in the microwave`` written as ``put a hot egg in microwave``. These readers give each slot
only when the words are plain about it and None otherwise, so ``goal_grounding.ground_goal`` corrects Φ_R's
goal where they speak and keeps it where they do not (not in the paper; our extension).

The word lists were chosen by counting, over the human annotations of ALFRED's train trials, the words
that occur for one goal kind and rarely for any other (``heated``, ``cooked``, ``warm``, ``microwaved`` for
a hot goal; ``chilled``, ``cold`` for a cool one; ``rinsed``, ``washed``, ``wet`` for a clean one, and
``water``, ``fill``, ``soak``: ALFRED's clean is often filling with water), with their other inflections.
"""

from __future__ import annotations

from deder_task.grounding import ALIASES, MOVABLE_RECEPTACLES, ground_phrases, static_receptacles, task_words

STATE_WORDS: dict[str, frozenset[str]] = {
    "hot": frozenset({"heat", "heated", "heating", "heats", "hot", "warm", "warmed", "warming", "cook", "cooked",
                      "cooking", "microwaved", "microwaving"}),
    "cool": frozenset({"cool", "cooled", "cooling", "cold", "chill", "chilled", "chilling", "frozen", "freeze",
                       "refrigerated", "refrigerate"}),
    "clean": frozenset({"clean", "cleaned", "wash", "washed", "washing", "rinse", "rinsed", "rinsing",
                        "wet", "scrub", "scrubbed", "water", "fill", "filled", "filling", "soak", "soaked",
                        "soaking"}),
}
# the names ``water`` begins in ALFRED's train annotations (``a water bottle``, ``the toilet's water tank``):
# read as clean, 16 annotations of other goals had a state; no clean goal's reading changes without them
_WATER_NOUNS = frozenset({"tank", "tanks", "closet", "spout", "spouts", "can", "cans", "bottle", "bottles", "pot",
                          "pots"})
# where each state is made: a receptacle named only for that is not where the object goes
STATIONS: dict[str, frozenset[str]] = {"hot": frozenset({"Microwave"}), "cool": frozenset({"Fridge"}),
                                       "clean": frozenset({"SinkBasin", "Sink"})}
SLICE_WORDS = frozenset({"slice", "sliced", "slices", "slicing", "cut", "piece", "pieces", "chopped", "chop",
                         "wedge", "half"})
TWO_WORDS = frozenset({"two", "2", "both", "pair"})
_ONE = frozenset({"a", "an", "one", "the"})  # the determiners of one thing
_FROM = frozenset({"from", "off"})
# verbs whose place is the garbage can when the words name none (ALFRED train: 226 of 231 for ``throw``)
_THROW = frozenset({"throw", "throws", "throwing", "threw", "thrown", "discard", "discarded", "toss", "tossed"})
# the words between two receptacle phrases when the second only says where the first is
_WHERE = frozenset({"of", "under", "below", "beneath", "underneath", "above", "by", "near", "beside", "next",
                    "behind", "left", "right", "front", "side", "the", "a", "an", "that", "is"})


def said_states(task: str) -> frozenset[str]:
    """The states the words name: ``hot``, ``cool``, ``clean`` (``Heat and chill a potato``: two).
    ``water`` as the first word of a thing's name names no state (``the toilet's water tank``)."""
    words = task_words(task)
    said = {w for i, w in enumerate(words) if not (w == "water" and words[i + 1:i + 2] and words[i + 1] in _WATER_NOUNS)}
    return frozenset(state for state, vocabulary in STATE_WORDS.items() if said & vocabulary)


def said_state(task: str) -> str | None:
    """``hot``, ``cool`` or ``clean`` when the words name that state and no other, else None
    (``Heat and chill a potato`` names two)."""
    said = said_states(task)
    return next(iter(said)) if len(said) == 1 else None


def station_state(task: str, carried: str | None = None) -> str | None:
    """The state a stop on the way implies when the words name none: ``hot``, ``cool`` or ``clean`` when
    one of the places the object goes to is that state's station (``STATIONS``) and another place, not a
    station, comes after it (``Put the plate inside the refrigerator, and then store it in the cabinet``:
    cool); None otherwise, and for a station that is the only place (``Put a tomato in the microwave``)."""
    phrases = destinations(task, carried)
    for i, candidates in enumerate(phrases):
        states = [state for state, station in STATIONS.items() if set(candidates) <= station]
        later = [c for c in phrases[i + 1:] if not any(set(c) <= station for station in STATIONS.values())]
        if len(states) == 1 and later:
            return states[0]
    return None


def says_slice(task: str) -> bool:
    """Whether the words ask for a slice (``a slice of apple``, ``cut bread``)."""
    return bool(set(task_words(task)) & SLICE_WORDS)


def says_two(task: str, carried: str | None = None) -> bool:
    """Whether the words count two things (``two``, ``2``, ``both``, ``a pair``), or name the ``carried``
    type (compared case-blind) in the plural (``Put the pencils in a drawer``, ``move remote's to the
    chair``), but not as one of many (``Heat one of the apples``). Over ALFRED's train annotations, the
    plural alone reads 540 of the 884 two-object goals, and 3 of the 3,890 others."""
    words = task_words(task)
    if set(words) & TWO_WORDS:
        return True
    if carried is None:
        return False
    return any(carried.lower() in {c.lower() for c in candidates} and _plural(words, start, end)
               for start, end, candidates in ground_phrases(task))


def says_one(task: str, carried: str) -> bool:
    """Whether the words name the ``carried`` type (compared case-blind) as one thing: ``a``, ``an``,
    ``one`` or ``the`` just before it or one word before it (``Put an alarm clock on the desk``, ``the
    yellow disc``), and count two nowhere. Over ALFRED's train annotations that name the object so, 96 of
    12,330 are two-object goals."""
    words = task_words(task)
    if says_two(task, carried):
        return False
    for start, end, candidates in ground_phrases(task):
        if carried.lower() in {c.lower() for c in candidates}:
            last = words[end - 1]
            plural_like = last.endswith("s") and not last.endswith("ss")  # ``the keys``: one key chain, or two
            return not plural_like and bool(set(words[max(0, start - 2):start]) & _ONE)
    return False


def _plural(words: list[str], start: int, end: int) -> bool:
    """Whether the phrase ``words[start:end]`` is plural: its last word ends in ``s`` (not ``ss``, and not
    a word that names one thing, ``keys`` for a key chain) or an apostrophe ``s`` follows it; not after
    ``one of``."""
    last = words[end - 1]
    plural = (end < len(words) and words[end] == "s") or (
        last.endswith("s") and not last.endswith("ss") and last not in ALIASES)
    return plural and not {"one", "of"} <= set(words[max(0, start - 3):start])


def said_target(task: str, state: str | None = None, carried: str | None = None) -> tuple[str, ...] | None:
    """The receptacle types the object goes to: the last receptacle phrase not introduced by ``from``
    (``Move a tomato from the table to the fridge`` -> (Fridge,)), passing over the station of
    ``state`` when another is named (``heat a mug, put it in the cabinet``) and the ``carried`` type
    itself; every candidate of an ambiguous word (``table``); None when the words name no receptacle."""
    phrases = destinations(task, carried)
    if not phrases and set(task_words(task)) & _THROW:
        return ("GarbageCan",)
    skip: frozenset[str] = STATIONS.get(state or "", frozenset())
    phrases = [c for c in phrases if not set(c) <= skip] or phrases
    return phrases[-1] if phrases else None


def destinations(task: str, carried: str | None = None) -> list[tuple[str, ...]]:
    """The receptacle phrases of ``task`` the object may go to, each as the types it may name: not one
    introduced by ``from``, nor one that only says where the one before it is (``the drawer of the desk``,
    ``the cabinet under the sink``); a carried receptacle (``the plate``) counts, a phrase that may name
    the ``carried`` type (compared case-blind) does not."""
    words = task_words(task)
    places = static_receptacles() | set(MOVABLE_RECEPTACLES)
    out, last_end, last_kept = [], None, False
    for start, end, candidates in ground_phrases(task):
        kept = tuple(c for c in candidates if c in places)
        if not kept or (carried or "").lower() in {c.lower() for c in candidates}:
            continue
        if start == last_end:  # a compound (``the sink counter``): the last word names it, as the first went
            if last_kept:
                out[-1] = kept
            last_end = end
            continue
        modifier = last_end is not None and (
            (0 < start - last_end <= 4 and set(words[last_end:start]) <= _WHERE)
            or "between" in words[max(0, start - 5):start])  # ``the cabinet between the microwave and the sink``
        last_kept = not modifier and not _after_from(words, start)
        if last_kept:
            out.append(_beside_sink(words, start, kept))
        last_end = end
    return out


def _beside_sink(words: list[str], i: int, kept: tuple[str, ...]) -> tuple[str, ...]:
    """Where an object put "by" the sink goes: the counter for ``in front of`` / ``next to`` / ``by`` /
    ``near`` / ``beside`` the sink (ALFRED train: CounterTop in 86 of 113 annotations), a cabinet
    ``under`` it (99 of 126); ``kept`` itself for any other phrase."""
    if not set(kept) <= STATIONS["clean"]:
        return kept
    before = set(words[max(0, i - 3):i])
    if before & {"under", "beneath", "underneath", "below"}:
        return ("Cabinet",)
    if before & {"front", "next", "by", "near", "nearer", "beside", "close", "closer"}:
        return ("CounterTop",)
    return kept


def _after_from(words: list[str], i: int) -> bool:
    """Whether the phrase at word ``i`` is introduced by ``from`` (``from the table``, ``off a shelf``,
    ``off of the dresser``)."""
    j = i - 1
    while j >= max(0, i - 3) and words[j] in ("the", "a", "an", "that", "this", "of"):
        j -= 1
    return j >= 0 and j >= i - 3 and words[j] in _FROM
