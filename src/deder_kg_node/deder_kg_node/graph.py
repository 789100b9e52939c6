"""The embodied KG: a capped networkx MultiDiGraph of (subject, relation, object) triples.

One edge per distinct triple (the relation is the edge key). Each edge remembers when it was added
(``seq``, a global insertion counter that gives a stable order), the step it was last confirmed by an
observation (``seen``) and how many times it was asserted (``count``, used for repeated experience).

Eviction rule (bounded memory): when a new triple would exceed ``max_triples``, the triple confirmed
longest ago (smallest ``seen``, then smallest ``seq``) is removed first; the agent's current state
(``Task``, ``At``, ``Holding`` — :data:`PROTECTED_RELATIONS`) is never evicted.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Iterator
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import networkx as nx

from deder_kg_node.names import is_instance, type_of

Triple = tuple[str, str, str]

AGENT = "Agent"
ROOM = "Room"
PROTECTED_RELATIONS = frozenset({"Task", "At", "Holding"})
# Always retrieved (earlier first under top_k): the agent's goal, place and hand, and its plan history
# (the "which plans have been executed" query needs all of it; merged repeats keep it short). Pinning the
# room's receptacle listing ("Has") too was measured and lowered SR at the default budget
# (docs/knowledge_graph.md); KGConfig(pinned=...) turns it on.
DEFAULT_PINNED: tuple[str, ...] = ("Task", "At", "Holding", "Did", "Failed")


#: The KGConfig file of a DederPolicy directory (beside ``reasoner/`` and ``planner/``): written by the
#: pipeline's export, read by kg_node, evaluation and ``deder up``.
KG_CONFIG_FILE = "kg_config.json"


@dataclass(frozen=True)
class KGConfig:
    """Knowledge-graph settings shared by the in-process policy and KgNode (one source, same behaviour)."""

    max_triples: int = 512
    """Cap on stored triples; see the module docstring for the eviction rule."""
    delta: float | None = None
    """Relevance threshold δ of V (S(x, (h, o)) >= δ is retrieved); None: the encoder's default (0.35 / 0.15)."""
    top_k: int = 32
    """At most this many (type-level) triples are retrieved, so prompts stay short."""
    encoder: str = "minilm"
    """Relevance function S: ``minilm`` (all-MiniLM-L6-v2 cosine) or ``lexical`` (word-overlap cosine)."""
    pinned: tuple[str, ...] = DEFAULT_PINNED
    """Relations always retrieved regardless of δ (earlier first under top_k): goal, place, hand, plan
    history (add "Has" for the room's receptacle listing)."""
    level: str = "type"
    """``type``: instance numbers dropped and duplicates merged (``x2``); ``instance``: as stored."""
    reasoner_input: str = "subgraph"
    """What Φ_R reads each step: ``subgraph`` (V's retrieved subgraph of the embodied KG: DeDer) or
    ``history`` (the raw observation history, newest first: the paper's "− KG" ablation; the KG is still
    kept for constrained decoding and the no-progress guard; in-process only, kg_node refuses it)."""
    history_steps: int = 8
    """``history``: the last this many (plan, observation) steps."""

    def __post_init__(self) -> None:
        if not isinstance(self.max_triples, int) or self.max_triples < 8:
            raise ValueError(f"KGConfig.max_triples must be an int >= 8, got {self.max_triples!r}")
        if self.delta is not None and not -1.0 <= self.delta <= 1.0:
            raise ValueError(f"KGConfig.delta must be a cosine threshold in [-1, 1], got {self.delta!r}")
        if not isinstance(self.top_k, int) or self.top_k < 1:
            raise ValueError(f"KGConfig.top_k must be an int >= 1, got {self.top_k!r}")
        if self.encoder not in ("minilm", "lexical"):
            raise ValueError(f"KGConfig.encoder must be 'minilm' or 'lexical', got {self.encoder!r}")
        if self.level not in ("type", "instance"):
            raise ValueError(f"KGConfig.level must be 'type' or 'instance', got {self.level!r}")
        if self.reasoner_input not in ("subgraph", "history"):
            raise ValueError(f"KGConfig.reasoner_input must be 'subgraph' or 'history', got {self.reasoner_input!r}")
        if not isinstance(self.history_steps, int) or self.history_steps < 1:
            raise ValueError(f"KGConfig.history_steps must be an int >= 1, got {self.history_steps!r}")

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (``kg_config.json`` of a policy directory)."""
        data = asdict(self)
        data["pinned"] = list(self.pinned)
        return data

    @classmethod
    def from_dict(cls, data: Any, source: str = "KGConfig") -> KGConfig:
        """Inverse of to_dict; unknown fields and bad values are a ValueError that names ``source``."""
        if not isinstance(data, dict):
            raise ValueError(f"{source}: expected a JSON object of KGConfig fields, got {type(data).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"{source}: unknown KGConfig fields {unknown}; known fields are {sorted(known)}")
        values = dict(data)
        if isinstance(values.get("pinned"), list):
            values["pinned"] = tuple(values["pinned"])
        try:
            return cls(**values)
        except (TypeError, ValueError) as err:  # a wrong type fails a comparison with TypeError
            raise ValueError(f"{source}: invalid KGConfig ({err})") from err

    @classmethod
    def from_json_file(cls, path: str | Path) -> KGConfig:
        """Read a ``kg_config.json``; a missing file is FileNotFoundError, bad JSON or fields a ValueError,
        each naming the file."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path} is missing")
        try:
            data = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise ValueError(f"{path}: corrupt JSON ({err})") from err
        return cls.from_dict(data, str(path))


class EmbodiedKG:
    """The full embodied KG g_t of one episode; U mutates it, V reads it."""

    def __init__(self, max_triples: int = 512) -> None:
        if max_triples < 8:
            raise ValueError(f"max_triples must be >= 8, got {max_triples}")
        self.max_triples = max_triples
        self.graph = nx.MultiDiGraph()
        self.step = 0
        self._seq = 0
        self._size = 0  # networkx's number_of_edges() walks every node; U asks for the size on each add
        self._triples: list[Triple] | None = None  # triples() until the next add or remove of a triple
        # Counts for diagnostics: parsed / unparsed sentences, evictions, contradictions removed.
        self.stats: Counter[str] = Counter()

    def reset(self) -> None:
        """Forget everything (a new episode); statistics are kept."""
        self.graph.clear()
        self.step = 0
        self._size = 0
        self._triples = None

    def __len__(self) -> int:
        return self._size

    def __contains__(self, triple: object) -> bool:
        if not isinstance(triple, tuple) or len(triple) != 3:
            return False
        s, r, o = triple
        return self.graph.has_edge(s, o, key=r)

    def add(self, subject: str, relation: str, obj: str) -> None:
        """Assert a triple: new ones get the next ``seq``; known ones are re-confirmed at this step."""
        if self.graph.has_edge(subject, obj, key=relation):
            data = self.graph.edges[subject, obj, relation]
            data["seen"] = self.step
            data["count"] += 1
            return
        self._evict_for_one()
        for node in (subject, obj):
            if node not in self.graph:
                self.graph.add_node(node, type=type_of(node), instance=is_instance(node))
        self._seq += 1
        self.graph.add_edge(subject, obj, key=relation, seq=self._seq, seen=self.step, added=self.step, count=1)
        self._size += 1
        self._triples = None

    def remove(self, subject: str, relation: str, obj: str) -> bool:
        """Remove one triple if present; returns whether it was there."""
        if not self.graph.has_edge(subject, obj, key=relation):
            return False
        self.graph.remove_edge(subject, obj, key=relation)
        self._size -= 1
        self._triples = None
        self._drop_isolated(subject, obj)
        return True

    def objects(self, subject: str, relation: str) -> list[str]:
        """Objects o of triples (subject, relation, o), in insertion order."""
        if subject not in self.graph:
            return []
        edges = [(d["seq"], o) for _, o, k, d in self.graph.out_edges(subject, keys=True, data=True) if k == relation]
        return [o for _, o in sorted(edges)]

    def subjects(self, relation: str, obj: str) -> list[str]:
        """Subjects s of triples (s, relation, obj), in insertion order."""
        if obj not in self.graph:
            return []
        edges = [(d["seq"], s) for s, _, k, d in self.graph.in_edges(obj, keys=True, data=True) if k == relation]
        return [s for _, s in sorted(edges)]

    def replace(self, subject: str, relation: str, obj: str) -> None:
        """Make (subject, relation, obj) the only triple with this subject and relation (a functional fact)."""
        for old in self.objects(subject, relation):
            if old != obj:
                self.remove(subject, relation, old)
                self.stats["contradicted"] += 1
        self.add(subject, relation, obj)

    def edges(self) -> Iterator[tuple[Triple, dict]]:
        """Every triple with its edge data, in insertion (``seq``) order: deterministic."""
        rows = [((s, k, o), d) for s, o, k, d in self.graph.edges(keys=True, data=True)]
        rows.sort(key=lambda row: row[1]["seq"])
        return iter(rows)

    def triples(self) -> list[Triple]:
        """All triples in insertion order (a new list; the order is kept between changes, so a step's
        U, V, entities and affordance share one walk of the graph)."""
        if self._triples is None:
            self._triples = [t for t, _ in self.edges()]
        return list(self._triples)

    def _evict_for_one(self) -> None:
        """Make room for one triple by the documented rule (oldest confirmation first, agent state kept)."""
        while len(self) >= self.max_triples:
            candidates = [
                (d["seen"], d["seq"], (s, k, o))
                for s, o, k, d in self.graph.edges(keys=True, data=True)
                if k not in PROTECTED_RELATIONS
            ]
            if not candidates:  # only protected triples remain (cannot happen with max_triples >= 8)
                return
            _, _, (s, r, o) = min(candidates)
            self.remove(s, r, o)
            self.stats["evicted"] += 1

    def _drop_isolated(self, *nodes: str) -> None:
        for node in nodes:
            if node in self.graph and self.graph.degree(node) == 0:
                self.graph.remove_node(node)
