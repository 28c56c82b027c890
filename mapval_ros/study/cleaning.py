"""Data cleaning as in the paper: frames whose ground truth holds the label ``ground`` are dropped.

``ground`` (id 6) is the Cityscapes class for areas cars and pedestrians share
(courtyards, some squares). It is neither road nor not-road, which the whole
method is about, so the paper removes every scene that has any pixel of it.
"""

from __future__ import annotations

import numpy as np

from ..validation.labels import NAME_TO_ID

GROUND = NAME_TO_ID["ground"]
#: The reason a dropped frame gets in ``frames.csv`` (column ``dropped``).
DROPPED_GROUND = "ground"


def ground_pixels(labels: np.ndarray) -> int:
    """How many pixels of a labelIds image are ``ground``; a frame with any is dropped."""
    return int(np.count_nonzero(labels == GROUND))
