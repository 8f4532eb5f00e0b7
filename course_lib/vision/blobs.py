"""Dark-blob centroids with sub-pixel precision (WH §III, Fig. 4), with OpenCV.

The image features of WH §III are the centres of gravity of two black blobs on the object. Here:

1. threshold the grey image (``cv2.threshold``): dark pixels are blob candidates;
2. label the connected components (``cv2.connectedComponentsWithStats``) and keep those of a
   plausible size that do not touch the image border (a blob cut by the border is not whole);
3. the centre of gravity of each blob is the first moment of its *darkness* ``w = max(0, b − I)``
   (``cv2.moments``) over a window around the component, where ``b`` is the surrounding
   brightness: anti-aliased edge pixels count in proportion to their coverage, which is what
   gives sub-pixel precision;
4. order the blobs left to right (by x), so blob k is the same physical blob in every image.

A reading is *faulty* when a blob is lost (fewer components than blobs, or one at the border),
when two blobs merged into one component (too elongated for one disc seen at an angle: two
touching discs have a principal-axis ratio of about 2.2, a disc seen 40° off its axis 1.3), or
when there are more dark components than blobs (spurious). The result says which, instead of
returning garbage.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from course_lib.core import validate

OK, LOST, MERGED, SPURIOUS = "ok", "lost", "merged", "spurious"


@dataclass(frozen=True)
class BlobConfig:
    """Detector settings for dark blobs on a bright face."""

    count: int = 2  # blobs to find (WH §III: two black blobs)
    threshold: float = 100.0  # grey level (0-255): darker pixels are blob candidates
    min_area: int = 6  # px: smaller dark specks are ignored
    max_elongation: float = 1.7  # principal-axis ratio above which a region is merged blobs
    margin: int = 2  # px of surrounding face included in the centroid window

    def __post_init__(self) -> None:
        validate.count(self.count, "count", low=1)
        validate.real(
            self.threshold, "threshold (grey level)", low=0, high=255, open_low=True, open_high=True
        )
        validate.count(self.min_area, "min_area (px)", low=1)
        validate.real(self.max_elongation, "max_elongation", low=1.0, open_low=True)
        validate.count(self.margin, "margin (px)", low=1)


@dataclass(frozen=True)
class Blobs:
    """Detected blobs: ``points[k] = (x, y)`` in pixels (NaN where missing), left to right."""

    points: np.ndarray  # (count, 2): x to the right, y down, pixel centres at integers
    areas: np.ndarray  # (count,) thresholded area in pixels (0 where missing)
    status: str  # ok, lost, merged or spurious
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.status == OK


def as_gray(image: np.ndarray) -> np.ndarray:
    """uint8 grey image from an (h, w) grey or (h, w, 3) RGB array."""
    a = np.asarray(image)
    if a.ndim == 3 and a.shape[2] == 3:
        a = cv2.cvtColor(np.ascontiguousarray(a, dtype=np.uint8), cv2.COLOR_RGB2GRAY)
    if a.ndim != 2 or a.size == 0:
        raise ValueError(f"image must be (h, w) grey or (h, w, 3) RGB, got shape {a.shape}")
    return np.ascontiguousarray(a, dtype=np.uint8)


def centroid(
    gray: np.ndarray, labels: np.ndarray, label: int, box: tuple[int, int, int, int], margin: int
) -> tuple[float, float]:
    """Centre of gravity of the darkness of component ``label`` and its edge, sub-pixel.

    ``box`` = (x, y, width, height) of the component. The weight is ``max(0, b − I)`` on the
    component grown by one pixel (its anti-aliased edge), with ``b`` the median brightness of a
    ring ``margin`` pixels wide around that.
    """
    x, y, bw, bh = box
    h, w = gray.shape
    pad = margin + 1
    y0, y1 = max(y - pad, 0), min(y + bh + pad, h)
    x0, x1 = max(x - pad, 0), min(x + bw + pad, w)
    window = gray[y0:y1, x0:x1].astype(np.float32)
    inside = (labels[y0:y1, x0:x1] == label).astype(np.uint8)
    kernel = np.ones((3, 3), np.uint8)
    support = cv2.dilate(inside, kernel).astype(bool)
    ring = cv2.dilate(inside, kernel, iterations=pad).astype(bool) & ~support
    bright = float(np.median(window[ring])) if ring.any() else float(window.max())
    weight = np.where(support, np.clip(bright - window, 0.0, None), 0.0).astype(np.float32)
    m = cv2.moments(weight)
    return x0 + m["m10"] / m["m00"], y0 + m["m01"] / m["m00"]


def elongation(labels: np.ndarray, label: int, box: tuple[int, int, int, int]) -> float:
    """Ratio of the principal axes of a component (1 for a disc), from its second moments."""
    x, y, bw, bh = box
    m = cv2.moments((labels[y : y + bh, x : x + bw] == label).astype(np.uint8), binaryImage=True)
    a, b, c = m["mu20"], m["mu11"], m["mu02"]
    root = math.hypot(a - c, 2 * b)
    small = (a + c - root) / 2
    return math.inf if small <= 0 else math.sqrt((a + c + root) / 2 / small)


def detect(image: np.ndarray, config: BlobConfig = BlobConfig()) -> Blobs:
    """Find ``config.count`` dark blobs; ``status`` says whether the reading is usable."""
    gray = as_gray(image)
    _, dark = cv2.threshold(gray, config.threshold, 255, cv2.THRESH_BINARY_INV)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(dark, connectivity=8)
    h, w = gray.shape
    found, cut, merged = [], 0, 0
    for i in range(1, n):
        x, y, bw, bh, area = stats[i]
        if area < config.min_area:
            continue
        if x == 0 or y == 0 or x + bw == w or y + bh == h:
            cut += 1
            continue
        box = (int(x), int(y), int(bw), int(bh))
        if elongation(labels, i, box) > config.max_elongation:
            merged += 1
            continue
        found.append((i, box, int(area)))
    points = np.full((config.count, 2), np.nan)
    areas = np.zeros(config.count)
    usable = [(centroid(gray, labels, i, box, config.margin), a) for i, box, a in found]
    usable.sort(key=lambda pa: pa[0][0])  # left to right
    for k, (p, a) in enumerate(usable[: config.count]):
        points[k], areas[k] = p, a
    if len(usable) > config.count:
        return Blobs(points, areas, SPURIOUS, f"{len(usable)} dark blobs, expected {config.count}")
    if len(usable) == config.count:
        return Blobs(points, areas, OK)
    if merged:
        return Blobs(points, areas, MERGED, "blobs merged into one region")
    where = " (at the image border)" if cut else ""
    return Blobs(points, areas, LOST, f"{config.count - len(usable)} blob(s) lost{where}")


def fill_missing(blobs: Blobs, shape: tuple[int, int]) -> np.ndarray:
    """What a tracker *without* a fault guard reports: missing points copy a found one.

    With no blob at all it reports the image centre. Used only to show what an unguarded
    servo does with such readings (Chapter 04); a guarded servo stops instead.
    """
    points = blobs.points.copy()
    found = points[~np.isnan(points[:, 0])]
    fallback = found[-1] if len(found) else np.array([(shape[1] - 1) / 2, (shape[0] - 1) / 2])
    points[np.isnan(points[:, 0])] = fallback
    return points
