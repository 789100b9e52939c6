"""What Φ_P is shown of Φ_R's rationale set at run time: the paper's Figure 4 as evaluation-time switches
(``deder compare``'s figure-4 rows). A rationale left out is blanked in its slot, so the others keep the
positions Φ_P was trained on.

- ``RationaleView()``: the whole set (DeDer);
- ``RationaleView(omit=i)``: every rationale but the i-th (Figure 4a, "rationale omission");
- ``RationaleView(first=k)``: the rationales of the first k queries only (Figure 4b, "incomplete").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from deder_msgs_py.prompts import M_RATIONALES, QUERY_NAMES


@dataclass(frozen=True)
class RationaleView:
    """Which slots of the rationale set reach Φ_P (None: all of them)."""

    omit: int | None = None
    first: int | None = None

    def __post_init__(self) -> None:
        if self.omit is not None and self.first is not None:
            raise ValueError("RationaleView: omit one slot or keep the first k, not both")
        if self.omit is not None and not 0 <= self.omit < M_RATIONALES:
            raise ValueError(f"RationaleView.omit must be a slot in [0, {M_RATIONALES}), got {self.omit}")
        if self.first is not None and not 1 <= self.first <= M_RATIONALES:
            raise ValueError(f"RationaleView.first must be in [1, {M_RATIONALES}], got {self.first}")

    @property
    def whole(self) -> bool:
        return self.omit is None and self.first is None

    def __call__(self, rationales: Sequence[str]) -> list[str]:
        """The set as Φ_P sees it: left-out slots blanked."""
        return [r if self.keeps(i) else "" for i, r in enumerate(rationales)]

    def keeps(self, slot: int) -> bool:
        if self.omit is not None:
            return slot != self.omit
        return self.first is None or slot < self.first

    @property
    def name(self) -> str:
        """``all``, ``omit:<query name>`` or ``first:<k>`` (parse's input)."""
        if self.omit is not None:
            return f"omit:{QUERY_NAMES[self.omit]}"
        return "all" if self.first is None else f"first:{self.first}"

    @classmethod
    def parse(cls, text: str) -> RationaleView:
        """``all``, ``omit:<query name or slot>`` or ``first:<k>``; a bad spelling is a ValueError."""
        kind, _, value = text.partition(":")
        if kind == "all" and not value:
            return cls()
        if kind == "omit" and value:
            slot = QUERY_NAMES.index(value) if value in QUERY_NAMES else int(value) if value.isdigit() else -1
            return cls(omit=slot)
        if kind == "first" and value.isdigit():
            return cls(first=int(value))
        raise ValueError(f"rationale view {text!r}: expected all, omit:<{'|'.join(QUERY_NAMES)}> or first:<1..{M_RATIONALES}>")
