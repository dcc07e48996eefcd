"""A plain synthetic scene image: the annotated box as a filled shape on grey (NumPy only).

The simulator models gaze and boxes, not appearance, so this picture shows only what the
ground truth knows: where the object is. It gives ``replay --scene-video`` and ``demo
--overlay`` a background to draw the overlay on; it is not a rendering of the scenario and
no model ever sees it.
"""

from __future__ import annotations

import math
import numbers

from gaze_object_detector.core.errors import GazeDetectorError
from gaze_object_detector.core.ranges import SCENE_PIXELS
import numpy as np

#: Background grey and the object's fill and edge (RGB).
BACKGROUND = (128, 128, 128)
OBJECT_FILL = (70, 110, 170)
OBJECT_EDGE = (40, 60, 100)


def check_scene_size(width: object, height: object) -> None:
    """Raise GazeDetectorError unless ``width`` x ``height`` is a scene image we can hold."""
    if not (isinstance(width, numbers.Integral) and isinstance(height, numbers.Integral)
            and not isinstance(width, bool) and not isinstance(height, bool)
            and int(width) > 0 and int(height) > 0):
        raise GazeDetectorError(f'scene image {str(width)[:20]} x {str(height)[:20]}: the '
                                'sides must be positive integers')
    SCENE_PIXELS.check(int(width) * int(height), f'scene image {width} x {height} pixels')


def render_scene(width: int, height: int,
                 box: tuple[float, float, float, float] | None = None) -> np.ndarray:
    """Return an RGB ``uint8`` image (height, width, 3): grey, with ``box`` filled if given.

    The box (x1, y1, x2, y2, pixels) is clipped to the image; a box that is not finite or
    lies outside is not drawn.

    Raises:
        GazeDetectorError: ``width`` x ``height`` outside ``core.ranges.SCENE_PIXELS``.
    """
    check_scene_size(width, height)
    img = np.empty((int(height), int(width), 3), np.uint8)
    img[:] = BACKGROUND
    if box is None or not all(math.isfinite(v) for v in box):
        return img
    x1, y1, x2, y2 = box
    c1, c2 = sorted((int(round(x1)), int(round(x2))))
    r1, r2 = sorted((int(round(y1)), int(round(y2))))
    c1, c2 = max(c1, 0), min(c2, img.shape[1])
    r1, r2 = max(r1, 0), min(r2, img.shape[0])
    if c1 >= c2 or r1 >= r2:
        return img
    edge = max(min(img.shape[:2]) // 200, 1)
    img[r1:r2, c1:c2] = OBJECT_EDGE
    img[r1 + edge:r2 - edge, c1 + edge:c2 - edge] = OBJECT_FILL
    return img
