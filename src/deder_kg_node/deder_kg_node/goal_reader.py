"""A learned goal reader: a person's instruction -> the slots of ALFWorld's goal template (issue 41).

Six slots, as ALFRED's ``task_type`` and ``pddl_params`` name them: ``kind`` (the 7 task types),
``object`` (``object_target``), ``receptacle`` (``parent_target``), ``mrecep`` (``mrecep_target``, the
movable receptacle), ``lamp`` (``toggle_target``) and ``sliced`` (``object_sliced``); types in ALFRED's
CamelCase (``ButterKnife``, ``CounterTop``), ``""`` for a slot the goal does not have. The model is one
linear softmax head per slot over the frozen all-MiniLM-L6-v2 sentence embedding of the instruction
(``deder_kg_node.embeddings``); inference is one encoder pass and six small matrix products in numpy.

Decoding keeps the slots consistent with the kind read: the object is always a type; the receptacle is
``""`` for a look goal and a type otherwise; the movable receptacle a type only for a movable goal, the lamp
only for a look goal. Each slot's probability is its head's softmax probability of the value read (over
all of that head's labels, ``""`` included), so a head that doubts the kind also doubts its slot.

Calibrated doubt (``settle``): a receptacle slot read with a probability below the reader's ``doubt_threshold``
(chosen on the dev data at training time, config.json) whose value the room has not shown, where the room
has shown another of the head's likely values, takes the likeliest of those; what was settled is returned
for the caller to publish and log.

A reader is a folder: ``config.json`` (format, encoder, labels of each head, the doubt threshold, training
metadata), ``weights.npz`` (``W_<slot>`` (dim, labels), ``b_<slot>`` (labels,)) and, for a reader whose
encoder was fine-tuned with its heads, ``encoder/`` (a MiniLM model folder the sentence encoder loads).
Plain logic, no rclpy; torch only through the encoder.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from deder_task.goal_templates import render_goal

from deder_kg_node.embeddings import Encoder, make_encoder

FORMAT = "deder-goal-reader"
VERSION = 1
CONFIG_FILE = "config.json"
WEIGHTS_FILE = "weights.npz"
ENCODER_DIR = "encoder"
SLOTS = ("kind", "object", "receptacle", "mrecep", "lamp", "sliced")
TYPE_SLOTS = ("object", "receptacle", "mrecep", "lamp")  # the slots whose values are types a room can show
# The slots the room settles: ALFWorld's first observation lists every receptacle of the room, so a receptacle
# not listed is absent; an object, a movable receptacle or a lamp not seen yet may still be found (settling
# them on what was seen so far turned right readings wrong in valid_train's games, session 33).
SETTLED_SLOTS = ("receptacle",)
ALTERNATIVES = 5  # the likeliest values of a type slot a Reading keeps (for settle)
MIN_ALTERNATIVE = 0.01  # below this probability a value is no alternative
# ALFRED task type -> (goal_templates kind, state word)
KINDS: dict[str, tuple[str, str | None]] = {
    "pick_and_place_simple": ("simple", None),
    "pick_two_obj_and_place": ("two", None),
    "look_at_obj_in_light": ("look", None),
    "pick_clean_then_place_in_recep": ("state", "clean"),
    "pick_heat_then_place_in_recep": ("state", "hot"),
    "pick_cool_then_place_in_recep": ("state", "cool"),
    "pick_and_place_with_movable_recep": ("movable", None),
}


def applies(kind: str, slot: str) -> bool:
    """Whether a goal of ALFRED task type ``kind`` has a value in ``slot`` (not ``""``)."""
    if slot == "receptacle":
        return kind != "look_at_obj_in_light"
    if slot == "mrecep":
        return kind == "pick_and_place_with_movable_recep"
    if slot == "lamp":
        return kind == "look_at_obj_in_light"
    return True


def goal_text(slots: dict) -> str:
    """The ALFWorld goal-template text of ``slots`` (``SLOTS``' keys, CamelCase types):
    {kind: pick_heat_then_place_in_recep, object: Egg, receptacle: CounterTop, ...} -> ``put a hot egg in
    countertop`` (``goal_templates.render_goal``; names lower case, run together)."""
    kind, state = KINDS[slots["kind"]]
    low = {k: str(slots.get(k) or "").lower() or None for k in ("object", "receptacle", "mrecep", "lamp")}
    return render_goal(kind, {"o": low["object"], "r": low["receptacle"], "m": low["mrecep"], "l": low["lamp"],
                              "s": state, "sl": "sliced" if slots.get("sliced") else None})


@dataclass(frozen=True)
class Reading:
    """What the reader read from one instruction: each slot's value and its probability."""

    kind: str
    object: str
    receptacle: str
    mrecep: str
    lamp: str
    sliced: bool
    probs: dict[str, float] = field(default_factory=dict)
    alternatives: dict[str, tuple[tuple[str, float], ...]] = field(default_factory=dict)
    """each type slot's likeliest values the kind allows (value, probability), most likely first"""

    def slots(self) -> dict:
        """The slot values by name (``SLOTS``)."""
        return {s: getattr(self, s) for s in SLOTS}

    @property
    def goal(self) -> str:
        """The goal as ALFWorld's template text (``goal_text``)."""
        return goal_text(self.slots())

    @property
    def doubt(self) -> tuple[str, float]:
        """The least sure slot and its probability."""
        slot = min(SLOTS, key=lambda s: self.probs.get(s, 1.0))
        return slot, self.probs.get(slot, 1.0)


@dataclass(frozen=True)
class Settled:
    """One slot the room settled: the value read, its probability, and the value the room has."""

    slot: str
    read: str
    prob: float
    value: str


def settle(reading: Reading, seen_types: Iterable[str], threshold: float) -> tuple[Reading, list[Settled]]:
    """``reading`` with each doubtful slot of ``SETTLED_SLOTS`` settled on the room (the module docstring): a
    slot whose probability is below ``threshold``, whose value is not in ``seen_types`` (CamelCase types),
    takes the likeliest of its alternatives that is. Returns the reading (``reading`` itself when nothing changed) and
    what was settled."""
    seen = set(seen_types)
    values, probs, done = reading.slots(), dict(reading.probs), []
    for slot in SETTLED_SLOTS:
        value, p = values[slot], reading.probs.get(slot, 1.0)
        if not value or p >= threshold or value in seen:
            continue
        choice = next(((v, q) for v, q in reading.alternatives.get(slot, ()) if v in seen), None)
        if choice is not None:
            values[slot], probs[slot] = choice
            done.append(Settled(slot, value, p, choice[0]))
    if not done:
        return reading, []
    return replace(reading, **{s: values[s] for s in TYPE_SLOTS}, probs=probs), done


class EpisodeReading:
    """One episode's reading of its instruction: the goal the reader read, settled on the room's types as
    the episode shows them (``observe``), and what was settled, for kg_node and the in-process policy
    alike (``deder_kg_node.episode.EpisodeKG.goal_reading``)."""

    def __init__(self, reading: Reading, threshold: float, reader: str = "learned") -> None:
        self.reading, self.threshold, self.reader = reading, float(threshold), reader
        self.settled: list[Settled] = []

    @property
    def goal(self) -> str:
        return self.reading.goal

    def observe(self, seen_types: Iterable[str]) -> str | None:
        """The goal settled on ``seen_types`` when a doubtful slot changed (None: no change)."""
        reading, done = settle(self.reading, seen_types, self.threshold)
        if not done:
            return None
        self.reading, self.settled = reading, self.settled + done
        return reading.goal

    def summary(self) -> dict:
        """What was decided, as published and logged: the goal, each slot's value and probability, and the
        slots the room settled."""
        return {"reader": self.reader, "goal": self.goal, "slots": self.reading.slots(),
                "probs": {k: round(v, 4) for k, v in self.reading.probs.items()}, "threshold": self.threshold,
                "settled": [{"slot": d.slot, "read": d.read, "prob": round(d.prob, 4), "value": d.value}
                            for d in self.settled]}


RULES = "rules"  # serving.json's goal_reader for the word rules (no learned reader)


def served_reader(policy_dir: str | Path, spec: str) -> GoalReader | None:
    """The goal reader serving.json's ``goal_reader`` names: None for ``rules``, else the reader folder
    ``spec`` (relative to the policy folder ``policy_dir``, or absolute). ValueError: not a reader folder."""
    if spec == RULES:
        return None
    folder = Path(spec) if Path(spec).is_absolute() else Path(policy_dir) / spec
    return GoalReader.load(folder)


def _softmax(logits: np.ndarray) -> np.ndarray:
    z = logits - logits.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)


class GoalReader:
    """Per-slot linear softmax heads over a frozen sentence encoder.

    ``labels[slot]``: the values of head ``slot`` (strings; ``sliced``: false, true), ``kind``'s all among
    ``KINDS``; ``weights[slot]``: (W (dim, labels), b (labels,)). ``encoder``: the sentence encoder, by
    default ``make_encoder(encoder_name)`` made at the first read."""

    def __init__(self, labels: dict[str, Sequence], weights: dict[str, tuple[np.ndarray, np.ndarray]],
                 encoder_name: str = "minilm", encoder: Encoder | None = None, meta: dict | None = None,
                 doubt_threshold: float = 0.0, encoder_dir: str | Path | None = None) -> None:
        missing = [s for s in SLOTS if s not in labels or s not in weights]
        if missing:
            raise ValueError(f"goal reader: no head for slot(s) {', '.join(missing)}")
        if unknown := [k for k in labels["kind"] if k not in KINDS]:
            raise ValueError(f"goal reader: unknown kind label(s) {unknown}")
        if sorted(labels["sliced"]) != [False, True]:
            raise ValueError(f"goal reader: the sliced head's labels must be false and true, got {labels['sliced']}")
        self.labels = {s: list(labels[s]) for s in SLOTS}
        self.weights = {s: (np.asarray(weights[s][0], np.float32), np.asarray(weights[s][1], np.float32)) for s in SLOTS}
        dims = {w.shape[0] for w, _ in self.weights.values()}
        for s, (w, b) in self.weights.items():
            if w.ndim != 2 or b.shape != (w.shape[1],) or w.shape[1] != len(self.labels[s]):
                raise ValueError(f"goal reader: head {s} has weights {w.shape} and bias {b.shape} for "
                                 f"{len(self.labels[s])} labels")
        if len(dims) != 1:
            raise ValueError(f"goal reader: heads of different input sizes {sorted(dims)}")
        self.dim = dims.pop()
        if not 0.0 <= float(doubt_threshold) <= 1.0:
            raise ValueError(f"goal reader: doubt_threshold is a probability, got {doubt_threshold}")
        self.doubt_threshold = float(doubt_threshold)  # settle() below it (0: never)
        self.encoder_name = encoder_name
        self.encoder_dir = Path(encoder_dir) if encoder_dir is not None else None  # a fine-tuned MiniLM
        self._encoder = encoder
        self.meta = dict(meta or {})

    @property
    def encoder(self) -> Encoder:
        if self._encoder is None:
            if self.encoder_dir is not None:
                from deder_kg_node.embeddings import SentenceEncoder

                self._encoder = SentenceEncoder(model_dir=self.encoder_dir)
            else:
                self._encoder = make_encoder(self.encoder_name)
        if self._encoder.dim != self.dim:
            raise ValueError(f"goal reader: encoder {self.encoder_name} gives {self._encoder.dim} dimensions, "
                             f"the heads take {self.dim}")
        return self._encoder

    def probabilities(self, embeddings: np.ndarray) -> dict[str, np.ndarray]:
        """Each head's softmax over its labels, (N, labels), for sentence embeddings (N, dim)."""
        x = np.asarray(embeddings, np.float32)
        return {s: _softmax(x @ w + b) for s, (w, b) in self.weights.items()}

    def read(self, text: str) -> Reading:
        """The goal slots ``text`` reads as."""
        return self.read_many([text])[0]

    def read_many(self, texts: Sequence[str]) -> list[Reading]:
        """``read`` for each of ``texts``, one batched encoder call."""
        if isinstance(texts, str):
            raise TypeError("read_many() takes a sequence of strings; use read() for one text")
        return self.decode(self.encoder.encode(list(texts)))

    def decode(self, embeddings: np.ndarray) -> list[Reading]:
        """The readings of sentence embeddings (N, dim), the slots consistent with the kind read."""
        probs = self.probabilities(embeddings)
        out = []
        for i in range(len(embeddings)):
            k = int(probs["kind"][i].argmax())
            kind = self.labels["kind"][k]
            values, p, alternatives = {"kind": kind}, {"kind": float(probs["kind"][i, k])}, {}
            for slot in TYPE_SLOTS:
                row, names = probs[slot][i], self.labels[slot]
                wanted = sorted((j for j, name in enumerate(names) if bool(name) == applies(kind, slot)),
                                key=lambda j: (-row[j], j))
                j = wanted[0] if wanted else None
                values[slot] = names[j] if j is not None else ""
                p[slot] = float(row[j]) if j is not None else 0.0
                alternatives[slot] = tuple((names[j], float(row[j])) for j in wanted[:ALTERNATIVES]
                                           if names[j] and row[j] >= MIN_ALTERNATIVE)
            row = probs["sliced"][i]
            j = int(row.argmax())
            values["sliced"], p["sliced"] = bool(self.labels["sliced"][j]), float(row[j])
            out.append(Reading(**values, probs=p, alternatives=alternatives))
        return out

    def read_in_room(self, text: str, seen_types: Iterable[str]) -> tuple[Reading, list[Settled]]:
        """``read`` then ``settle`` on ``seen_types`` at the reader's doubt threshold."""
        return settle(self.read(text), seen_types, self.doubt_threshold)

    def episode(self, task: str) -> EpisodeReading | None:
        """An episode's reading of the instruction ``task``; None for a task that is a goal template (it is
        its own goal) or has no words."""
        from deder_task.goal_templates import goal_match

        if not task.strip() or goal_match(task) is not None:
            return None
        return EpisodeReading(self.read(task), self.doubt_threshold, self.meta.get("name", "learned"))

    def save(self, folder: str | Path) -> Path:
        """Write the reader to ``folder`` (created): config.json and weights.npz (and ``encoder/``, the
        fine-tuned encoder, when the reader has one: the encoder's own ``save_pretrained`` writes it)."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        arrays = {f"{p}_{s}": a for s, (w, b) in self.weights.items() for p, a in (("W", w), ("b", b))}
        np.savez(folder / WEIGHTS_FILE, **arrays)
        if self.encoder_dir is not None and self.encoder_dir.resolve() != (folder / ENCODER_DIR).resolve():
            import shutil

            shutil.copytree(self.encoder_dir, folder / ENCODER_DIR, dirs_exist_ok=True)
        config = {"format": FORMAT, "version": VERSION, "encoder": self.encoder_name, "dim": self.dim,
                  "slots": list(SLOTS), "labels": self.labels, "meta": self.meta,
                  "doubt_threshold": self.doubt_threshold,
                  "encoder_dir": ENCODER_DIR if self.encoder_dir is not None else None}
        (folder / CONFIG_FILE).write_text(json.dumps(config, indent=1, sort_keys=True) + "\n")
        return folder

    @classmethod
    def load(cls, folder: str | Path, encoder: Encoder | None = None) -> GoalReader:
        """The reader saved in ``folder``.

        Raises:
            ValueError: ``folder`` is missing, or its config.json or weights.npz is absent or corrupt.
        """
        folder = Path(folder)
        if not folder.is_dir():
            raise ValueError(f"goal reader {folder}: no such folder")
        try:
            config = json.loads((folder / CONFIG_FILE).read_text())
            if not isinstance(config, dict) or config.get("format") != FORMAT:
                raise ValueError(f"{CONFIG_FILE} is not a {FORMAT} config")
            if config.get("version") != VERSION:
                raise ValueError(f"{CONFIG_FILE} has version {config.get('version')!r}, this reader reads {VERSION}")
            with np.load(folder / WEIGHTS_FILE, allow_pickle=False) as npz:
                weights = {s: (npz[f"W_{s}"], npz[f"b_{s}"]) for s in SLOTS}
            encoder_dir = None
            if config.get("encoder_dir"):
                encoder_dir = folder / str(config["encoder_dir"])
                if not (encoder_dir / "config.json").is_file():
                    raise ValueError(f"its fine-tuned encoder {encoder_dir} has no config.json")
            return cls(config["labels"], weights, config.get("encoder", "minilm"), encoder, config.get("meta"),
                       float(config.get("doubt_threshold", 0.0)), encoder_dir)
        except (OSError, KeyError, TypeError, ValueError, zipfile.BadZipFile) as err:
            detail = f"missing {err}" if isinstance(err, KeyError) else str(err)
            raise ValueError(f"goal reader {folder}: not a readable goal reader folder ({detail})") from err
