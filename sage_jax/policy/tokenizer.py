"""Instruction text -> token ids over a small fixed vocabulary (the VLA stand-in's language)."""

from __future__ import annotations

import re

import numpy as np

PAD, UNK = 0, 1
VOCABULARY = (
    "<pad>", "<unk>", "open", "close", "turn", "rotate", "lift", "push", "pull", "swing", "up",
    "the", "a", "drawer", "door", "microwave", "laptop", "lid", "faucet", "lever", "pot",
    "kitchen", "bucket", "handle", "cabinet", "storage", "furniture", "upper", "lower",
    "middle", "top", "bottom", "left", "right", "first", "second", "third", "part",
    "raise", "window", "sash", "kettle",
)
_INDEX = {w: i for i, w in enumerate(VOCABULARY)}


def tokenize(text: str, length: int = 8) -> np.ndarray:
    """Lower-cased words -> ids [length] (unknown words UNK, padded with PAD, cut at length)."""
    words = re.findall(r"[a-z]+", text.lower())
    ids = [_INDEX.get(w, UNK) for w in words][:length]
    return np.asarray(ids + [PAD] * (length - len(ids)), np.int32)


def tokenize_all(texts: tuple[str, ...], length: int = 8) -> np.ndarray:
    """Each text's token ids (`tokenize`), stacked: [len(texts), length]."""
    return np.stack([tokenize(text, length) for text in texts])
