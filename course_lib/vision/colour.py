"""Colour segmentation: the object's centre of gravity in a camera image (LR §III, §VI-A).

LR detect the bowl by simple colour segmentation and feed the centre of gravity of the coloured
region, scaled to [−1, 1], to the controllers. Here OpenCV thresholds the image in HSV space and
:func:`cv2.moments` gives the centre of gravity. An object that is not in view is reported as
``None`` (and ``Detection.visible`` is False), never as a number.

Image convention: pixel (u, v) is column u, row v, its centre at (u + 0.5, v + 0.5); the
normalised coordinates are ι_x = 2(u + 0.5)/W − 1 (−1 the left edge, +1 the right edge) and
ι_y = 2(v + 0.5)/H − 1 (−1 the top edge, +1 the bottom edge).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike

from course_lib.core import validate


@dataclass(frozen=True)
class ColourRange:
    """An HSV colour class in OpenCV's units (hue 0–179, saturation and value 0–255).

    A hue interval with ``hue[0] > hue[1]`` wraps around red (e.g. (170, 12)).
    """

    hue: tuple[int, int] = (170, 14)  # the cell's red-orange bowl (hue ≈ 5)
    saturation_min: int = 120
    value_min: int = 50
    min_pixels: int = 4  # fewer matching pixels than this: "not visible"

    def __post_init__(self):
        validate.counts(self.hue, "hue (OpenCV's 0..179)", 2, high=179)
        validate.count(self.saturation_min, "saturation_min", high=255)
        validate.count(self.value_min, "value_min", high=255)
        validate.count(self.min_pixels, "min_pixels", low=1)


BOWL = ColourRange()


@dataclass(frozen=True)
class Detection:
    """What segmentation found: ``centre`` is (ι_x, ι_y) in [−1, 1]², None if not visible."""

    centre: np.ndarray | None
    pixel: np.ndarray | None  # centre of gravity (u, v) in pixels
    area: int  # matching pixels

    @property
    def visible(self) -> bool:
        return self.centre is not None


def _check_image(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(
            f"image must be an RGB uint8 array of shape (H, W, 3), got {image.dtype} {image.shape}"
        )
    return image


def mask(image: np.ndarray, colour: ColourRange = BOWL) -> np.ndarray:
    """Binary mask (uint8, 0 or 255) of the pixels of an RGB image that fall in ``colour``."""
    hsv = cv2.cvtColor(_check_image(image), cv2.COLOR_RGB2HSV)
    lo, hi = colour.hue
    s, v = colour.saturation_min, colour.value_min
    if lo <= hi:
        return cv2.inRange(hsv, (lo, s, v), (hi, 255, 255))
    return cv2.bitwise_or(
        cv2.inRange(hsv, (lo, s, v), (179, 255, 255)), cv2.inRange(hsv, (0, s, v), (hi, 255, 255))
    )


def normalise(pixel: ArrayLike, width: int, height: int) -> np.ndarray:
    """Pixel coordinates (u, v) → (ι_x, ι_y) in [−1, 1] (pixel centres at u + 0.5)."""
    if width < 1 or height < 1:
        raise ValueError(f"width and height must be positive, got {width} x {height}")
    u, v = np.asarray(pixel, dtype=float)
    return np.array([2.0 * (u + 0.5) / width - 1.0, 2.0 * (v + 0.5) / height - 1.0])


def centre_of_gravity(binary: np.ndarray, min_pixels: int = 1) -> np.ndarray | None:
    """Centre of gravity (u, v) of a binary mask in pixels, None if under ``min_pixels`` are set."""
    binary = np.asarray(binary)
    if binary.ndim != 2:
        raise ValueError(f"mask must be 2-D, got shape {binary.shape}")
    validate.count(min_pixels, "min_pixels", low=1)
    m = cv2.moments((binary > 0).astype(np.uint8), binaryImage=True)
    if m["m00"] < min_pixels:
        return None
    return np.array([m["m10"] / m["m00"], m["m01"] / m["m00"]])


def detect(image: np.ndarray, colour: ColourRange = BOWL) -> Detection:
    """Segment ``colour`` in an RGB image and return its normalised centre of gravity."""
    binary = mask(image, colour)
    area = int(cv2.countNonZero(binary))
    pixel = centre_of_gravity(binary, colour.min_pixels)
    if pixel is None:
        return Detection(None, None, area)
    h, w = binary.shape
    return Detection(normalise(pixel, w, h), pixel, area)


def draw(image: np.ndarray, detection: Detection, radius: int = 3) -> np.ndarray:
    """A copy of ``image`` with the detected centre of gravity marked (a cross in green)."""
    out = _check_image(image).copy()
    if detection.visible and detection.pixel is not None:
        u, v = np.round(detection.pixel).astype(int)
        cv2.drawMarker(out, (int(u), int(v)), (0, 255, 0), cv2.MARKER_CROSS, 2 * radius + 1, 1)
    return out
