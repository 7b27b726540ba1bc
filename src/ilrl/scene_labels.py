"""Labels with leader lines on a picture of a scene, placed where they hide nothing that matters.

A task's env renders its scene as :class:`SceneLayers`: the picture, the
pixel position of every reference point and, by name, boolean masks of what
a label must never cover (the object to move, its target, ...), which the
env reads off its renderer's segmentation. :func:`place_labels` then tries
candidate positions around each point and keeps, per point, the one with
the shortest leader line whose box overlaps none of those pixels, no other
label and no other point's marker: overlap is counted in pixels (a summed
area table of the masks), not guessed from geometry. :func:`draw_labels`
draws the leader lines, the markers and the labels into the picture, and
:func:`label_scene` does both. The placed :class:`Label` boxes are pixel
rectangles, so a test can intersect them with masks it computes itself.

Everything here is generic: the names on the labels are the task's own
reference points, as its env gives them. Drawing needs Pillow (which the
``web`` and ``plot`` extras bring).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "Label",
    "SceneLayers",
    "check_size",
    "draw_labels",
    "draw_outline",
    "label_scene",
    "overlap",
    "place_labels",
]

#: Pixels kept free around what a label must not cover, so that a label never touches it.
MARGIN = 2
#: Radius (px) of a point's marker; no label covers another point's marker, nor its own.
MARKER = 3
#: Font size (px) of the labels' text.
FONT_SIZE = 12
#: Padding (px) between a label's text and its box, horizontally and vertically.
PAD = (4, 2)

# Leader lengths (px) and directions tried, nearest first: a short leader
# reads best, a long one only where nothing nearer is free.
_RADII = (10, 18, 28, 40, 54, 70, 90, 115, 145)
_DIRECTIONS = 24


@dataclass(frozen=True)
class Label:
    """A placed label.

    Attributes:
        name: The reference point it names.
        point: The point's (column, row) in the picture, in pixels.
        box: The label's box ``(x0, y0, x1, y1)`` in pixels, half open: it
            covers the columns ``x0 .. x1 - 1`` and the rows ``y0 .. y1 - 1``
            (``mask[y0:y1, x0:x1]`` is what it hides).
        text: The text drawn in the box.
    """

    name: str
    point: tuple[float, float]
    box: tuple[int, int, int, int]
    text: str


@dataclass(frozen=True)
class SceneLayers:
    """A rendered scene with what its labels need.

    Attributes:
        image: ``height x width x 3`` ``uint8`` RGB.
        points: Reference-point name to its (column, row) in pixels.
        keep_clear: Name to a ``height x width`` boolean mask of pixels no
            label may cover (e.g. the object to move and its target).
        texts: Reference-point name to its label's text, where it is not
            the name itself.
    """

    image: np.ndarray
    points: Mapping[str, tuple[float, float]]
    keep_clear: Mapping[str, np.ndarray] = field(default_factory=dict)
    texts: Mapping[str, str] = field(default_factory=dict)


def check_size(size: Sequence[int] | None) -> None:
    """Refuse a picture size that is not ``(width, height)`` in 16..2048 pixels (``None``: any).

    Raises:
        ValueError: Naming the size given.
    """
    if size is not None and not (
        len(size) == 2 and all(isinstance(v, int) and 16 <= v <= 2048 for v in size)
    ):
        raise ValueError(f"size must be (width, height) in 16..2048 pixels, got {size!r}")


def overlap(box: Sequence[int], mask: np.ndarray) -> int:
    """How many pixels of ``mask`` the half-open ``box`` ``(x0, y0, x1, y1)`` covers."""
    x0, y0, x1, y1 = (int(v) for v in box)
    h, w = mask.shape
    x0, x1 = max(x0, 0), min(x1, w)
    y0, y1 = max(y0, 0), min(y1, h)
    if x0 >= x1 or y0 >= y1:
        return 0
    return int(np.count_nonzero(mask[y0:y1, x0:x1]))


@functools.lru_cache(maxsize=4)
def _font(size: int) -> Any:
    try:
        from PIL import ImageFont
    except ImportError as error:  # pragma: no cover - depends on the installation
        raise ImportError(
            "labelling a scene needs Pillow; install it with `pip install ilrl[web]`"
        ) from error
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # pragma: no cover - Pillow < 10.1 has only its bitmap font
        return ImageFont.load_default()


def _text_size(text: str, size: int) -> tuple[int, int]:
    x0, y0, x1, y1 = _font(size).getbbox(text)
    return math.ceil(x1 - min(x0, 0)), math.ceil(y1 - min(y0, 0))


def _dilate(mask: np.ndarray, r: int) -> np.ndarray:
    """``mask`` grown by ``r`` pixels (a square structuring element), with numpy alone."""
    out = mask.copy()
    for _ in range(r):
        grown = out.copy()
        grown[1:] |= out[:-1]
        grown[:-1] |= out[1:]
        grown[:, 1:] |= out[:, :-1]
        grown[:, :-1] |= out[:, 1:]
        out = grown
    return out


def _summed(mask: np.ndarray) -> np.ndarray:
    table = np.zeros((mask.shape[0] + 1, mask.shape[1] + 1), dtype=np.int64)
    table[1:, 1:] = np.cumsum(np.cumsum(mask, axis=0, dtype=np.int64), axis=1)
    return table


def _count(table: np.ndarray, x0: int, y0: int, x1: int, y1: int) -> int:
    return int(table[y1, x1] - table[y0, x1] - table[y1, x0] + table[y0, x0])


def _boxes_meet(a: Sequence[int], b: Sequence[int], gap: int) -> bool:
    return not (
        a[2] + gap <= b[0] or b[2] + gap <= a[0] or a[3] + gap <= b[1] or b[3] + gap <= a[1]
    )


def _anchor(point: tuple[float, float], box: Sequence[int]) -> tuple[float, float]:
    """Where a leader line from ``point`` meets ``box``: its nearest point on the box."""
    x = min(max(point[0], box[0]), box[2] - 1)
    y = min(max(point[1], box[1]), box[3] - 1)
    return float(x), float(y)


def _segments_cross(
    p: Sequence[float], q: Sequence[float], r: Sequence[float], s: Sequence[float]
) -> bool:
    def side(a: Sequence[float], b: Sequence[float], c: Sequence[float]) -> float:
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])

    d1, d2 = side(r, s, p), side(r, s, q)
    d3, d4 = side(p, q, r), side(p, q, s)
    return d1 * d2 < 0 and d3 * d4 < 0


def _segment_hits_box(p: Sequence[float], q: Sequence[float], box: Sequence[int]) -> bool:
    """Whether the segment ``p q`` runs through the inside of ``box`` (Liang-Barsky clipping)."""
    t0, t1 = 0.0, 1.0
    dx, dy = q[0] - p[0], q[1] - p[1]
    # Shrunk by half a pixel: a leader that ends on a box's edge does not run through it.
    lo_x, hi_x = box[0] + 0.5, box[2] - 1.5
    lo_y, hi_y = box[1] + 0.5, box[3] - 1.5
    for d, lo, hi, start in ((dx, lo_x, hi_x, p[0]), (dy, lo_y, hi_y, p[1])):
        if abs(d) < 1e-12:
            if not lo <= start <= hi:
                return False
            continue
        ta, tb = (lo - start) / d, (hi - start) / d
        if ta > tb:
            ta, tb = tb, ta
        t0, t1 = max(t0, ta), min(t1, tb)
        if t0 > t1:
            return False
    return True


def place_labels(
    points: Mapping[str, tuple[float, float]],
    keep_clear: Mapping[str, np.ndarray] | np.ndarray,
    size: tuple[int, int],
    texts: Mapping[str, str] | None = None,
    font_size: int = FONT_SIZE,
) -> tuple[Label, ...]:
    """A label per point, each with zero pixels of overlap with ``keep_clear`` and the others.

    Points are placed most constrained first (the one with the fewest free
    candidate positions), each at its cheapest free candidate: the leader's
    length (sideways leaders cheaper than steep ones), plus a penalty where
    the leader crosses another leader or runs through a placed label, or a
    placed leader runs through the new box. Candidates lie up to about 145
    pixels from their point. A point with no free candidate gets the one
    that covers the fewest pixels, so its overlap is there to be measured.

    Args:
        points: Name to (column, row) in pixels; points outside the picture get no label.
        keep_clear: Boolean masks (``height x width``) that labels must not cover.
        size: The picture's (width, height).
        texts: Per name, the label's text (default: the name).
        font_size: The text's size in pixels.

    Returns:
        The labels, in the order of ``points``.
    """
    width, height = int(size[0]), int(size[1])
    masks = list(keep_clear.values()) if isinstance(keep_clear, Mapping) else [keep_clear]
    blocked = np.zeros((height, width), dtype=bool)
    for mask in masks:
        if mask.shape != (height, width):
            raise ValueError(f"a mask of shape {mask.shape} for a {width} x {height} picture")
        blocked |= mask.astype(bool)
    table = _summed(_dilate(blocked, MARGIN))
    texts = dict(texts or {})
    shown = {
        n: (float(p[0]), float(p[1]))
        for n, p in points.items()
        if 0 <= p[0] < width and 0 <= p[1] < height
    }
    reach = MARKER + MARGIN
    markers = np.zeros((height, width), dtype=bool)
    for qx, qy in shown.values():
        markers[
            max(int(qy) - reach, 0) : int(qy) + reach + 1,
            max(int(qx) - reach, 0) : int(qx) + reach + 1,
        ] = True
    marker_table = _summed(markers)

    def candidates(name: str) -> list[tuple[float, tuple[int, int, int, int]]]:
        px, py = shown[name]
        w, h = _text_size(texts.get(name, name), font_size)
        w, h = w + 2 * PAD[0], h + 2 * PAD[1]
        out = []
        for radius in _RADII:
            for k in range(_DIRECTIONS):
                a = 2 * math.pi * k / _DIRECTIONS
                dx, dy = math.cos(a), math.sin(a)
                cx = px + dx * (radius + 0.5 * w * abs(dx) ** 0.5)
                cy = py + dy * (radius + 0.5 * h * abs(dy) ** 0.5)
                x0, y0 = round(cx - 0.5 * w), round(cy - 0.5 * h)
                box = (x0, y0, x0 + w, y0 + h)
                if box[0] < 1 or box[1] < 1 or box[2] > width - 1 or box[3] > height - 1:
                    continue
                if _count(marker_table, *box):
                    continue
                # Leaders that run mostly sideways read as belonging to their point.
                out.append((radius * (1.0 + 0.35 * abs(dy)), box))
        return out

    options = {n: candidates(n) for n in shown}
    static = {n: sorted((c, b, _count(table, *b)) for c, b in opts) for n, opts in options.items()}
    order = sorted(shown, key=lambda n: (sum(1 for *_, o in static[n] if o == 0), n))
    placed: dict[str, Label] = {}
    leaders: list[tuple[tuple[float, float], tuple[float, float]]] = []
    for name in order:
        point = shown[name]
        best: tuple[float, tuple[int, int, int, int]] | None = None
        fallback: tuple[int, float, tuple[int, int, int, int]] | None = None
        for cost, box, covered in static[name]:
            if best is not None and cost >= best[0]:
                break  # the penalties only add: no later candidate can do better
            clash = sum(1 for other in placed.values() if _boxes_meet(box, other.box, 2))
            if covered or clash:
                score = covered + 1000 * clash
                if fallback is None or (score, cost) < fallback[:2]:
                    fallback = (score, cost, box)
                continue
            end = _anchor(point, box)
            total = cost
            total += 60 * sum(1 for a, b in leaders if _segments_cross(point, end, a, b))
            total += 200 * sum(1 for o in placed.values() if _segment_hits_box(point, end, o.box))
            total += 200 * sum(1 for a, b in leaders if _segment_hits_box(a, b, box))
            if best is None or total < best[0]:
                best = (total, box)
        if best is not None:
            box = best[1]
        elif fallback is not None:
            box = fallback[2]
        else:  # the picture is smaller than the label: put it in the corner
            w, h = _text_size(texts.get(name, name), font_size)
            box = (0, 0, w + 2 * PAD[0], h + 2 * PAD[1])
        placed[name] = Label(name, point, box, texts.get(name, name))
        leaders.append((point, _anchor(point, box)))
    return tuple(placed[n] for n in shown)


def draw_outline(
    image: np.ndarray, mask: np.ndarray, color: Sequence[int], width: int = 2
) -> tuple[np.ndarray, np.ndarray]:
    """``image`` with a ``width``-pixel band of ``color`` just outside ``mask``, and the band.

    Returns:
        The new image and the band's boolean mask (what it painted).
    """
    band = _dilate(mask, width) & ~mask
    out = image.copy()
    out[band] = np.asarray(color, dtype=np.uint8)[:3]
    return out, band


def draw_labels(
    image: np.ndarray, labels: Sequence[Label], font_size: int = FONT_SIZE
) -> np.ndarray:
    """``image`` with every label's leader line, its point's marker and its box drawn in."""
    from PIL import Image, ImageDraw

    canvas = Image.fromarray(np.ascontiguousarray(image[..., :3], dtype=np.uint8))
    draw = ImageDraw.Draw(canvas)
    font = _font(font_size)
    for label in labels:
        draw.line([label.point, _anchor(label.point, label.box)], fill=(35, 38, 46), width=1)
    for label in labels:
        x, y = label.point
        draw.ellipse(
            (x - MARKER, y - MARKER, x + MARKER, y + MARKER),
            fill=(255, 255, 255),
            outline=(20, 20, 24),
        )
    for label in labels:
        x0, y0, x1, y1 = label.box
        # PIL's rectangles include their last row and column; the box is half open.
        draw.rounded_rectangle(
            (x0, y0, x1 - 1, y1 - 1), radius=3, fill=(255, 255, 255), outline=(90, 96, 110)
        )
        tx0, ty0, _, _ = font.getbbox(label.text)
        draw.text((x0 + PAD[0] - tx0, y0 + PAD[1] - ty0), label.text, fill=(16, 18, 24), font=font)
    return np.asarray(canvas)


def label_scene(
    layers: SceneLayers, font_size: int = FONT_SIZE
) -> tuple[np.ndarray, tuple[Label, ...]]:
    """The picture of ``layers`` with its points labelled (:func:`place_labels`), and the labels."""
    h, w = layers.image.shape[:2]
    labels = place_labels(layers.points, layers.keep_clear, (w, h), layers.texts, font_size)
    return draw_labels(layers.image, labels, font_size), labels
