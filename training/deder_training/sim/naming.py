"""ALFWorld display names (``desk 1``, ``loc 14``) and ALFRED type-name normalization.

The numbering follows ALFWorld 0.4.2's ``alfworld.agents.utils.misc.Demangler``: the engine's entity ids
(lower-cased by its PDDL parser) are sorted ascending, every id whose first ``_bar_`` splits off a name is
counted, and numbers are handed out with ``list.pop()`` — so the first id in sorted order gets the highest
number. Ids containing ``basin`` get ``basin`` appended (``sink_bar_..._bar_sinkbasin`` -> ``sinkbasin``).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable

_BAR = "_bar_"

# Synonyms a planner (or a language model) may write for an ALFRED type; keys are lower-case.
_TYPE_ALIASES = {"sink": "SinkBasin", "bathtub": "BathtubBasin"}


def _numbered(low: str) -> bool:
    # Engine ids carry "_bar_"; generated ids ("apple_3") carry a "_" after the type.
    return _BAR in low or ("_" in low and low.partition("_")[0].isalpha())


def display_type(entity_id: str) -> str:
    """The lower-case display type of an id: the part before the first ``_bar_`` (+``basin``)."""
    low = entity_id.lower()
    if not _numbered(low):
        return low
    name = low.partition(_BAR)[0] if _BAR in low else low.partition("_")[0]
    if "basin" in low and not name.endswith("basin"):
        name += "basin"
    return name


def display_names(entity_ids: Iterable[str]) -> dict[str, str]:
    """Map each id to its ALFWorld display name (``drawer 11``); ids without ``_bar_`` keep their text."""
    ids = sorted({e.lower(): e for e in entity_ids}.items())
    counts: Counter[str] = Counter(display_type(low) for low, _ in ids if _numbered(low))
    # Numbers are popped from the end of [1..n], so ascending ids get descending numbers.
    remaining = {name: list(range(1, n + 1)) for name, n in counts.items()}
    names: dict[str, str] = {}
    for low, original in ids:
        if not _numbered(low):
            names[original] = low
            continue
        name = display_type(low)
        names[original] = f"{name} {remaining[name].pop()}"
    return names


def mangle_alfred_id(alfred_id: str) -> str:
    """ALFRED's ``Apple|-01.20|+00.71|+03.76`` -> ALFWorld's PDDL id ``Apple_bar__minus_01_dot_20...``."""
    out = alfred_id.replace("|", _BAR).replace("-", "_minus_").replace("+", "_plus_")
    return out.replace(".", "_dot_").replace(",", "_comma_")


def demangle_pddl_id(pddl_id: str) -> str:
    """ALFWorld's PDDL id -> ALFRED's ``Type|x|y|z`` object id (inverse of :func:`mangle_alfred_id`)."""
    out = pddl_id.replace(_BAR, "|").replace("_minus_", "-").replace("_plus_", "+")
    return out.replace("_dot_", ".").replace("_comma_", ",")


class TypeNames:
    """Resolves type names written any way (``sinkbasin``, ``SinkBasin``, ``Sink``) to ALFRED CamelCase."""

    def __init__(self, camel_types: Iterable[str]) -> None:
        self._by_lower = {t.lower(): t for t in camel_types}
        for alias, target in _TYPE_ALIASES.items():
            if target.lower() in self._by_lower:
                self._by_lower[alias] = self._by_lower[target.lower()]

    def resolve(self, name: str) -> str | None:
        """The CamelCase type for ``name`` (case-insensitive, aliases applied), or None if unknown."""
        key = name.strip().lower().replace(" ", "").replace("_", "")
        return self._by_lower.get(key)

    def __contains__(self, name: str) -> bool:
        return self.resolve(name) is not None
