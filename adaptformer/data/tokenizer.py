"""Mission tokenizer: a fixed word vocabulary for BabyAI / MiniGrid missions.

The vocabulary is fixed (not learned from data) so that a model trained on one level
can read the missions of another; it is saved with every dataset (``to_dict``) and
restored from it (``from_dict``), so ids never drift between data and checkpoints.
"""

from __future__ import annotations

import re
from typing import Iterable

import numpy as np

PAD_ID = 0
UNK_ID = 1
PAD_TOKEN = "<pad>"
UNK_TOKEN = "<unk>"

VOCAB_FORMAT = 1

# Every word that a BabyAI or MiniGrid mission generator can emit (minigrid 3.x), grouped
# for readability. The order is part of the format: never reorder, only append.
_WORDS: tuple[str, ...] = (
    # colours (minigrid.core.constants.COLOR_NAMES)
    "red", "green", "blue", "purple", "yellow", "grey",
    # object types
    "ball", "box", "key", "door", "goal", "wall", "floor", "lava", "object", "square",
    # BabyAI instruction verbs and glue
    "go", "to", "the", "a", "pick", "up", "open", "put", "next", "near",
    "and", "then", "after", "you", "before", "first",
    # BabyAI locations ("on your left", "in front of you", "behind you")
    "on", "your", "left", "right", "in", "front", "of", "behind",
    # MiniGrid levels: MultiRoom, KeyCorridor, DoorKey, LavaGap, Crossing, Fetch, LockedRoom,
    # Memory, FourRooms, RedBlueDoors, ObstructedMaze, Unlock(Pickup), GoToDoor, PutNear
    "get", "use", "traverse", "rooms", "room", "avoid", "find", "opening", "reach",
    "fetch", "must", "unlock", "from", "matching", "at", "end", "hallway", "drop",
    "toggle", "move", "agent",
)

_CLAUSE_SEQ = re.compile(r",\s*then\s+|\s+and\s+then\s+|\s+then\s+")
_CLAUSE_AFTER = re.compile(r"\s+after\s+you\s+")
_CLAUSE_AND = re.compile(r"\s+and\s+|\s*,\s*")
_WORD = re.compile(r"[a-z]+")


def split_clauses(mission: str) -> list[str]:
    """Split a mission into its GoTo/Open/Pickup/Put clauses, in execution order.

    ``"A and B"`` -> ``[A, B]``; ``"A, then B"`` / ``"A then B"`` -> ``[A, B]``;
    ``"A after you B"`` -> ``[B, A]`` (B is done first). Sequence words are dropped,
    the clause words are kept.
    """
    text = " ".join(mission.lower().strip().split())
    if not text:
        return []
    if _CLAUSE_SEQ.search(text):
        parts = _CLAUSE_SEQ.split(text)
    elif _CLAUSE_AFTER.search(text):
        parts = _CLAUSE_AFTER.split(text)[::-1]
    else:
        parts = [text]
    clauses: list[str] = []
    for part in parts:
        for clause in _CLAUSE_AND.split(part):
            clause = clause.strip(" ,.")
            if clause:
                clauses.append(clause)
    return clauses


class MissionTokenizer:
    """Word-level tokenizer over a fixed vocabulary; ``PAD=0``, ``UNK=1``."""

    def __init__(self, words: Iterable[str] | None = None):
        words = list(_WORDS if words is None else words)
        if len(set(words)) != len(words):
            raise ValueError("MissionTokenizer: duplicate words in the vocabulary")
        self.itos: list[str] = [PAD_TOKEN, UNK_TOKEN] + [w for w in words if w not in (PAD_TOKEN, UNK_TOKEN)]
        self.stoi: dict[str, int] = {w: i for i, w in enumerate(self.itos)}
        self.pad_id = PAD_ID
        self.unk_id = UNK_ID

    @property
    def vocab_size(self) -> int:
        """Number of ids, PAD and UNK included (embedding table size)."""
        return len(self.itos)

    def tokenize(self, mission: str) -> list[str]:
        """Lower-case words of a mission; punctuation is dropped."""
        return _WORD.findall(mission.lower())

    def ids(self, mission: str) -> list[int]:
        """Token ids of a mission, unpadded and untruncated."""
        return [self.stoi.get(w, UNK_ID) for w in self.tokenize(mission)]

    def encode(self, mission: str, max_len: int) -> np.ndarray:
        """``(max_len,)`` int64 ids, truncated or right-padded with ``PAD=0``."""
        out = np.zeros(max_len, dtype=np.int64)
        ids = self.ids(mission)[:max_len]
        out[: len(ids)] = ids
        return out

    def encode_clauses(self, mission: str, max_clauses: int, max_len: int) -> np.ndarray:
        """``(max_clauses, max_len)`` int64: one row per clause (see ``split_clauses``), PAD rows after."""
        out = np.zeros((max_clauses, max_len), dtype=np.int64)
        for c, clause in enumerate(split_clauses(mission)[:max_clauses]):
            out[c] = self.encode(clause, max_len)
        return out

    def decode(self, ids: Iterable[int]) -> str:
        """Words of the non-PAD ids joined by spaces (UNK shows as ``<unk>``)."""
        return " ".join(self.itos[int(i)] if 0 <= int(i) < len(self.itos) else UNK_TOKEN for i in ids if int(i) != PAD_ID)

    def count_clauses(self, mission: str) -> int:
        return len(split_clauses(mission))

    def to_dict(self) -> dict:
        """Plain JSON-able description (saved inside every dataset)."""
        return {"format": VOCAB_FORMAT, "pad_id": PAD_ID, "unk_id": UNK_ID, "itos": list(self.itos)}

    @classmethod
    def from_dict(cls, d: dict) -> "MissionTokenizer":
        if d.get("format") != VOCAB_FORMAT or "itos" not in d:
            raise ValueError(f"MissionTokenizer.from_dict: unsupported vocabulary format {d.get('format')!r}")
        itos = list(d["itos"])
        if itos[:2] != [PAD_TOKEN, UNK_TOKEN]:
            raise ValueError("MissionTokenizer.from_dict: ids 0 and 1 must be <pad> and <unk>")
        return cls(itos[2:])

    def __eq__(self, other: object) -> bool:
        return isinstance(other, MissionTokenizer) and self.itos == other.itos

    def __repr__(self) -> str:
        return f"MissionTokenizer(vocab_size={self.vocab_size})"
