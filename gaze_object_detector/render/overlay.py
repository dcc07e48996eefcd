"""The overlay: gaze trail, gaze point, box, flag and score drawn on a scene image (Pillow).

Colours are fixed so that a viewer (and a test reading pixels back) knows what is what:
the trail is yellow, the current gaze point a red ring with a filled red centre, the box
green when the detector reports an object, and the text white on black in the top-left
corner. Line widths and sizes grow with the image (``scale``: the shorter side / 360).
"""

from __future__ import annotations

import dataclasses
import math

from gaze_object_detector.render.codec import require_pillow
import numpy as np

try:
    from PIL import Image, ImageDraw, ImageFont
except ImportError:   # codec's ImageError says how to install it
    Image = ImageDraw = ImageFont = None  # type: ignore[assignment]  # require_pillow() first

TRAIL = (255, 220, 0)
GAZE = (230, 30, 30)
BOX = (40, 230, 60)
TEXT = (255, 255, 255)
TEXT_BACK = (0, 0, 0)

Box = tuple[float, float, float, float]


@dataclasses.dataclass(frozen=True)
class OverlayContent:
    """What one overlay frame shows.

    Attributes:
        trail: (n, 2) gaze x, y in pixels, oldest first (rows with NaN break the line).
        gaze: The current gaze point, or None (no valid sample in the trail).
        box: The detected box x1, y1, x2, y2 in pixels, or None.
        detected: The detector's flag, or None when no detection is paired with the frame.
        score: The classifier's score (NaN: unknown).
    """

    trail: np.ndarray
    gaze: tuple[float, float] | None
    box: Box | None
    detected: bool | None
    score: float = math.nan

    def label(self) -> str:
        """Return the text line: the flag and the score."""
        if self.detected is None:
            return 'no detection yet'
        flag = 'object' if self.detected else 'no object'
        score = f'  score {self.score:.2f}' if math.isfinite(self.score) else ''
        return flag + score


def _font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    try:
        return ImageFont.load_default(size=size)
    except TypeError:   # Pillow without FreeType: the fixed bitmap font
        return ImageFont.load_default()


Bounds = tuple[float, float, float, float]


def _clip(p: tuple[float, float], q: tuple[float, float], bounds: Bounds
          ) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """Return the part of segment ``p``-``q`` inside ``bounds`` (Liang-Barsky), or None."""
    (x0, y0), (x1, y1) = p, q
    dx, dy = x1 - x0, y1 - y0
    lo, hi = 0.0, 1.0
    for step, room in ((-dx, x0 - bounds[0]), (dx, bounds[2] - x0),
                       (-dy, y0 - bounds[1]), (dy, bounds[3] - y0)):
        if step == 0:
            if room < 0:
                return None
            continue
        t = room / step
        if step < 0:
            lo = max(lo, t)
        else:
            hi = min(hi, t)
        if lo > hi:
            return None
    return (x0 + lo * dx, y0 + lo * dy), (x0 + hi * dx, y0 + hi * dy)


def trail_runs(trail: np.ndarray, bounds: Bounds) -> list[list[tuple[float, float]]]:
    """Split the trail into runs of at least two points: at invalid samples, and at ``bounds``.

    Every segment is clipped to ``bounds`` (the image and a margin), so a sample far outside
    (1e9 px) costs what one on the image costs; what shows on the image is unchanged.
    """
    runs: list[list[tuple[float, float]]] = [[]]
    last: tuple[float, float] | None = None
    for x, y in np.asarray(trail, np.float64).reshape(-1, 2).tolist():
        if not (math.isfinite(x) and math.isfinite(y)):
            last = None
            continue
        if last is not None:
            part = _clip(last, (x, y), bounds)
            if part is not None:
                if not runs[-1] or runs[-1][-1] != part[0]:
                    runs.append([part[0]])
                runs[-1].append(part[1])
        last = (x, y)
    return [run for run in runs if len(run) >= 2]


def draw_overlay(rgb: np.ndarray, content: OverlayContent) -> np.ndarray:
    """Return a copy of the RGB image ``rgb`` with ``content`` drawn on it.

    Raises:
        ImageError: Pillow is not installed.
    """
    require_pillow()
    height, width = rgb.shape[:2]
    scale = max(min(width, height) / 360.0, 0.5)
    line = max(int(round(2 * scale)), 1)
    img = Image.fromarray(np.ascontiguousarray(rgb, np.uint8))
    draw = ImageDraw.Draw(img)
    draw.fontmode = '1'   # crisp text: every glyph pixel is TEXT
    ring, dot = 8 * scale, max(3 * scale, 2.0)
    # Everything is drawn clipped to the image and a margin wider than any stroke or ring:
    # a coordinate far outside (1e9 px) draws nothing visible, and costs nothing either.
    edge = 2 * ring + 4 * line
    bounds = (-edge, -edge, width + edge, height + edge)
    for run in trail_runs(content.trail, bounds):
        draw.line(run, fill=TRAIL, width=line, joint='curve')
    if content.box is not None and content.detected is not False \
            and all(math.isfinite(v) for v in content.box):
        x1, y1, x2, y2 = (min(max(v, lo), hi) for v, lo, hi in zip(
            content.box, bounds[:2] * 2, bounds[2:] * 2))
        draw.rectangle((min(x1, x2), min(y1, y2), max(x1, x2), max(y1, y2)), outline=BOX,
                       width=max(line, 2))
    if content.gaze is not None and bounds[0] <= content.gaze[0] <= bounds[2] \
            and bounds[1] <= content.gaze[1] <= bounds[3]:
        x, y = content.gaze
        draw.ellipse((x - ring, y - ring, x + ring, y + ring), outline=GAZE, width=line)
        draw.ellipse((x - dot, y - dot, x + dot, y + dot), fill=GAZE)
    font = _font(max(int(round(12 * scale)), 10))
    text = content.label()
    margin = int(round(4 * scale))
    left, top, right, bottom = draw.textbbox((2 * margin, 2 * margin), text, font=font)
    draw.rectangle((left - margin, top - margin, right + margin, bottom + margin),
                   fill=TEXT_BACK)
    draw.text((2 * margin, 2 * margin), text, fill=TEXT, font=font)
    return np.asarray(img)
