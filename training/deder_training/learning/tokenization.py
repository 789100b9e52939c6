"""The domain tokenizer of the tiny models: word level, trained with `tokenizers` on the step texts.

Why word level: task text, triples, rationales and plans use a closed vocabulary of a few hundred words
(ALFRED object types, relations, plan verbs), so one token per word keeps every sequence short, which is
what makes CPU decoding fast, and lets the plan grammar be enforced token by token. Punctuation is split
off (``countertop;`` -> ``▁countertop`` ``;``) and Metaspace markers make decoding restore the spacing.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping, Sequence
from typing import Any

from deder_msgs_py.prompts import PLAN_MARKER, QUERIES, RATIONALE_SEP, planner_input
from deder_task.grounding import reasoner_input
from tokenizers import Regex, Tokenizer, decoders, models, pre_tokenizers, trainers
from transformers import PreTrainedTokenizerFast

PAD, EOS, UNK = "<pad>", "</s>", "<unk>"
# T5's convention (pad 0, eos 1, unk 2) so the decoder start token (= pad) needs no special casing.
SPECIAL_TOKENS = (PAD, EOS, UNK)
# The plan verbs of Table A.6 are always in the vocabulary, whatever the data holds.
PLAN_VERBS = (
    "GotoLocation", "OpenObject", "CloseObject", "PickupObject", "PutObject", "ToggleObject",
    "SliceObject", "HeatObject", "CoolObject", "CleanObject", "End",
)  # fmt: skip


def record_texts(record: Mapping[str, Any], ground: bool = False) -> Iterator[str]:
    """Every model-facing text of one D_Rtn row: encoder input (its task grounded when ``ground``, as
    ReasonerConfig.ground_task), rationales, planner input and plan."""
    rationales = list(record.get("rationales", []))
    yield reasoner_input(str(record.get("task", "")), str(record.get("subgraph", "")), ground)
    yield from rationales
    if rationales:
        yield planner_input(rationales)
    yield str(record.get("plan", ""))


def train_domain_tokenizer(
    texts: Iterable[str], extra_words: Sequence[str] = (), min_frequency: int = 1
) -> PreTrainedTokenizerFast:
    """Train a word-level tokenizer over ``texts`` (+ queries, plan verbs, ``extra_words``).

    Args:
        texts: task text, subgraph text, rationales and plans (see record_texts).
        extra_words: words that must be in the vocabulary even if unseen (e.g. every ALFRED type).
        min_frequency: words rarer than this map to <unk>.
    """
    tokenizer = Tokenizer(models.WordLevel(unk_token=UNK))
    # Split on spaces (Metaspace keeps the space as ▁), then isolate punctuation with its leading ▁.
    tokenizer.pre_tokenizer = pre_tokenizers.Sequence(
        [pre_tokenizers.Metaspace(), pre_tokenizers.Split(Regex(r"▁?[^\w▁]+"), behavior="isolated")]
    )
    tokenizer.decoder = decoders.Metaspace()
    trainer = trainers.WordLevelTrainer(special_tokens=list(SPECIAL_TOKENS), min_frequency=min_frequency)
    fixed = [*QUERIES, " ".join(PLAN_VERBS), " ".join(extra_words), RATIONALE_SEP + "x" + PLAN_MARKER]
    # The fixed words are repeated so min_frequency never drops them.
    corpus = (t for source in (list(texts), fixed * max(1, min_frequency)) for t in source)
    tokenizer.train_from_iterator(corpus, trainer=trainer)
    return PreTrainedTokenizerFast(tokenizer_object=tokenizer, pad_token=PAD, eos_token=EOS, unk_token=UNK)


def tokenizer_from_records(
    records: Iterable[Mapping[str, Any]], extra_words: Sequence[str] = (), min_frequency: int = 1,
    ground: bool = False,
) -> PreTrainedTokenizerFast:
    """train_domain_tokenizer over every text of a set of D_Rtn rows (``ground``: see record_texts)."""
    return train_domain_tokenizer(
        (text for record in records for text in record_texts(record, ground)), extra_words, min_frequency
    )
