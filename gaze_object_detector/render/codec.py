"""Scene images: ``sensor_msgs`` pixel layouts <-> RGB arrays <-> JPEG, with Pillow.

An image here is a C-contiguous ``uint8`` array of shape (height, width, 3) in RGB order.
"""

from __future__ import annotations

import io

from gaze_object_detector.core.errors import GazeDetectorError
from gaze_object_detector.core.ranges import SCENE_PIXELS
import numpy as np

try:
    from PIL import Image
except ImportError:   # the detector never needs it; the overlay and scene video do
    Image = None  # type: ignore[assignment]  # require_pillow() before first use

#: ``sensor_msgs/Image`` encodings read and written: bytes per pixel.
ENCODINGS = {'bgr8': 3, 'rgb8': 3, 'mono8': 1}


class ImageError(GazeDetectorError):
    """A scene image cannot be read or written (bad layout, corrupt JPEG, no Pillow)."""


def require_pillow() -> object:
    """Return PIL.Image, or raise :class:`ImageError` saying how to install Pillow."""
    if Image is None:
        raise ImageError('scene images need Pillow: pip install -r requirements.txt (or apt '
                         'install python3-pil)')
    return Image


def to_rgb(data: bytes | bytearray | memoryview, width: int, height: int, step: int,
           encoding: str) -> np.ndarray:
    """Read raw pixels (``sensor_msgs/Image`` fields) into an RGB array.

    Raises:
        ImageError: An encoding other than bgr8, rgb8 or mono8, or a size that does not
            fit the data.
    """
    if encoding not in ENCODINGS:
        raise ImageError(f'image encoding {encoding!r} is not supported (use one of '
                         f'{", ".join(ENCODINGS)})')
    channels = ENCODINGS[encoding]
    if width < 1 or height < 1 or step < width * channels:
        raise ImageError(f'image {width}x{height} {encoding}: step {step} is below '
                         f'{width * channels} bytes')
    if len(data) < step * height:
        raise ImageError(f'image {width}x{height} {encoding}: {len(data)} bytes of data, '
                         f'{step * height} expected (step {step})')
    rows = np.frombuffer(data, np.uint8, count=step * height).reshape(height, step)
    pixels = rows[:, :width * channels].reshape(height, width, channels)
    if encoding == 'mono8':
        return np.ascontiguousarray(np.repeat(pixels, 3, axis=2))
    if encoding == 'bgr8':
        pixels = pixels[:, :, ::-1]
    return np.ascontiguousarray(pixels)


#: Most pixels of a compressed image that is decoded (``core.ranges.SCENE_PIXELS``); a
#: larger header is refused before any pixel is decoded.
MAX_DECODE_PIXELS = int(SCENE_PIXELS.hi)


def decode_jpeg(data: bytes | bytearray | memoryview) -> np.ndarray:
    """Decode a JPEG (or PNG) into an RGB array: the one decode guard of every image.

    Raises:
        ImageError: Not an image Pillow can read (whatever Pillow raises for it: OSError,
            SyntaxError for a broken PNG, DecompressionBombError, ...), more than
            :data:`MAX_DECODE_PIXELS` pixels, or Pillow is missing.
    """
    pil = require_pillow()
    try:
        with pil.open(io.BytesIO(bytes(data))) as img:   # type: ignore[attr-defined]
            width, height = img.size
            if width * height > MAX_DECODE_PIXELS:
                raise ImageError(f'compressed image of {len(data)} bytes is {width}x{height} '
                                 f'pixels: more than {MAX_DECODE_PIXELS:_} are not decoded')
            return np.asarray(img.convert('RGB'))
    except ImageError:
        raise
    except Exception as err:  # noqa: B902 - a decoder's every failure is a bad image
        raise ImageError(f'compressed image of {len(data)} bytes cannot be decoded: '
                         f'{type(err).__name__}: {err}') from None


def encode_jpeg(rgb: np.ndarray, quality: int = 85) -> bytes:
    """Encode an RGB (or (h, w) grey) array as JPEG bytes."""
    pil = require_pillow()
    out = io.BytesIO()
    pil.fromarray(np.ascontiguousarray(rgb, np.uint8)).save(   # type: ignore[attr-defined]
        out, format='JPEG', quality=int(quality))
    return out.getvalue()
