"""The short-range controller's activation area (LR §IV-A): where the SRC may act.

LR hand control to the SRC while the object's hand-image point lies in a square around the image
centre, ``max_i |ι_i^H| ≤ 0.9`` (normalised image, [−1, 1] per axis): near the border the
object would leave the view after a step or two. This module is the one owner of that test;
the environment's start poses, the SRC's start poses, the LRC's hand-over target and the
combined system's mode choice all ask it.
"""

from __future__ import annotations

import numpy as np

from course_lib.core import validate

ACTIVATION = 0.9  # LR §IV-A: the SRC acts while max_i |ι_i^H| ≤ 0.9


def hand_distance(hand: np.ndarray | None) -> float:
    """max_i |ι_i^H| (LR §VII, Fig. 6); ``inf`` when the hand camera does not see the object."""
    if hand is None:
        return float("inf")
    return float(np.max(np.abs(validate.array(hand, "hand (ι_x, ι_y), or None", (2,)))))


def inside(distances: np.ndarray, limit: float = ACTIVATION) -> np.ndarray:
    """Elementwise :func:`in_activation_area` of hand distances (max_i |ι_i^H|; inf: unseen)."""
    validate.real(limit, "limit", low=0.0, open_low=True)
    return validate.array(distances, "distances", finite=False) <= limit


def in_activation_area(hand: np.ndarray | None, limit: float = ACTIVATION) -> bool:
    """True if the object is seen with max_i |ι_i^H| ≤ ``limit`` on both axes (LR §IV-A)."""
    validate.real(limit, "limit", low=0.0, open_low=True)
    return hand_distance(hand) <= limit
