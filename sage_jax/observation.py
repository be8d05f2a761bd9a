"""The observation contract between the env and its readers (policy, concept expert): the
observation's keys, the index of each privileged entry, the segmentation labels, the action
size and the instruction vocabulary.

Observation of one env (sim/env.py builds it):
- proprio [14]: TCP position, TCP rotation (first two columns), gripper opening, TCP velocity,
  elapsed fraction of the episode;
- privileged [11]: nearest grasp of G_set − TCP, P_k as a fraction of the range, ΔP_k as a
  fraction of the range, axis direction, axis origin − TCP;
- instruction [] int32: index into the task's instructions;
- with the camera: depth [H, W], seg [H, W] (labels below), object_points [N, 3] (the target
  part's points in the episode's first frame); with the wrist camera also wrist_depth, wrist_seg.
"""

from __future__ import annotations

import re

import numpy as np

STATE_KEYS = ("proprio", "privileged")
ACTION_SIZE = 7  # TCP Δposition [3], Δrotation axis-angle [3], gripper (> 0 closes)

# obs["privileged"] layout.
GRASP_OFFSET = slice(0, 3)
PK_FRACTION = 3  # the simulator's P_k^t as a fraction of the joint range
DPK_FRACTION = 4
AXIS_DIR = slice(5, 8)
AXIS_ORIGIN_OFFSET = slice(8, 11)

# Segmentation labels of obs["seg"].
BACKGROUND, FLOOR, CARCASS, PART, HANDLE, GRIPPER = range(6)
LABEL_NAMES = ("background", "floor", "carcass", "part", "handle", "gripper")
TARGET_LABELS = (PART, HANDLE)

# Instructions are read as ids over this vocabulary. It only grows at its end, so a word table
# saved with a shorter one still loads (expert/structural.py pads it).
PAD, UNK = 0, 1
VOCABULARY = (
    "<pad>", "<unk>", "open", "close", "turn", "rotate", "lift", "push", "pull", "swing", "up",
    "the", "a", "drawer", "door", "microwave", "laptop", "lid", "faucet", "lever", "pot",
    "kitchen", "bucket", "handle", "cabinet", "storage", "furniture", "upper", "lower",
    "middle", "top", "bottom", "left", "right", "first", "second", "third", "part",
    "raise", "window", "sash", "kettle", "pick", "can", "cube", "move", "near", "place",
    "put", "into", "on", "bowl", "stapler", "green", "small", "large", "stack", "and", "it",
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
