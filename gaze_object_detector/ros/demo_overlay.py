"""``demo --overlay FILE.gif|.mp4|.png``: the demo's published detections on a synthetic scene.

What is drawn is what the demo received from the node over DDS (:class:`DemoResult`: the
stamped evaluations, flags, boxes and scores) with the gaze of the replayed bag, paired by
stamp with :class:`~..render.pairing.OverlayPairing` and drawn by
:func:`~..render.overlay.draw_overlay`, the code of the ``scene_overlay`` node. The
background is :func:`~..data.simulate.scene.render_scene` of each frame's ground-truth box
(the sample bags hold simulated recordings: there is no camera image). GIF is written with
Pillow; MP4 with PyAV (``av``, pinned in requirements-neon.txt). A PNG is one still: the
first frame of the span that shows all four elements (the gaze trail, the gaze point, a
published box and the ground-truth object), the figure docs/overlay.md shows.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import IO

from gaze_object_detector._fs import output_handle
from gaze_object_detector.core.errors import OutputError
from gaze_object_detector.data.simulate.scene import render_scene
from gaze_object_detector.render import codec
from gaze_object_detector.render.overlay import draw_overlay
from gaze_object_detector.render.pairing import OverlayPairing
from gaze_object_detector.ros.demo_result import DemoResult
import numpy as np

SUFFIXES = ('.gif', '.mp4', '.png')


def overlay_frames(result: DemoResult, bag_index: int = 0, seconds: float = 10.0,
                   fps: float = 10.0, scale: float = 0.5,
                   first_complete: bool = False) -> list[tuple[int, np.ndarray]]:
    """Draw ``seconds`` of bag ``bag_index`` from its first evaluation, ``fps`` frames a second.

    ``first_complete`` returns only the first frame that shows the gaze trail, the gaze
    point, a published box and the ground-truth object (none if there is no such frame).

    Returns:
        ``(frame stamp ns, RGB array scaled by scale)`` per frame.
    """
    from gaze_object_detector.bags.format import read_bag_recording

    rec = read_bag_recording(result.bags[bag_index])
    pairing = OverlayPairing()
    ev = np.flatnonzero(result.eval_recording == bag_index)
    if not len(ev):
        raise OutputError(f'demo --overlay: no evaluation of {result.bags[bag_index]} was '
                          'received, nothing to draw')
    score = np.asarray(result.eval_score, np.float64)
    for i in ev.tolist():
        box = tuple(result.eval_box[i].tolist()) if result.eval_detected[i] else None
        pairing.add_detection(int(result.eval_stamp[i]), bool(result.eval_detected[i]),
                              float(score[i]) if i < len(score) else math.nan, box)
    for t, (x, y, _) in zip(rec.gaze_t.tolist(), rec.gaze_xyz.tolist()):
        pairing.add_gaze(t, x, y)
    fr = np.flatnonzero(result.gt_recording == bag_index)
    t0 = int(result.eval_stamp[ev[0]])
    fr = fr[result.gt_t[fr] >= t0]
    if math.isfinite(seconds):
        fr = fr[result.gt_t[fr] <= t0 + int(seconds * 1e9)]
    frames, next_t = [], t0
    size = (max(int(rec.width * scale), 1), max(int(rec.height * scale), 1))
    pil = codec.require_pillow()
    for j in fr.tolist():
        t = int(result.gt_t[j])
        if t < next_t:
            continue
        next_t = t + int(1e9 / fps)
        gt = result.gt_box[j]
        has_object = bool(np.isfinite(gt).all())
        content = pairing.content_at(t)
        if first_complete and not (has_object and content.box is not None
                                   and content.gaze is not None and len(content.trail) > 1):
            continue
        scene = render_scene(rec.width, rec.height, tuple(gt.tolist()) if has_object else None)
        drawn = draw_overlay(scene, content)
        frames.append((t, np.asarray(pil.fromarray(drawn).resize(size))))   # type: ignore
        if first_complete:
            break
    return frames


def check_overlay_path(path: Path | str) -> object | None:
    """Check the file name before the demo runs; return PyAV for an MP4, else None.

    Raises:
        OutputError: A suffix other than .gif / .mp4 / .png, MP4 without PyAV, or no Pillow.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise OutputError(f'demo --overlay {path}: the file must end in .gif, .mp4 or .png')
    codec.require_pillow()
    if suffix in ('.gif', '.png'):
        return None
    try:
        import av
    except ImportError:
        raise OutputError(f'demo --overlay {path}: MP4 needs PyAV (pip install -r '
                          'requirements-neon.txt); or write a .gif') from None
    return av


def write_overlay(result: DemoResult, path: Path | str, seconds: float = 10.0,
                  fps: float = 10.0, scale: float = 0.5, out: IO[bytes] | None = None) -> Path:
    """Write the overlay of the demo's first bag as a GIF, an MP4 or a PNG still; return the path.

    The still is the first complete frame of the whole bag (``seconds`` is for GIF and MP4).
    ``out``: write into this open file instead (``_fs.atomic_files``); ``path`` names it.

    Raises:
        OutputError: Another suffix, nothing to draw, or MP4 without PyAV.
    """
    path = Path(path)
    av = check_overlay_path(path)
    still = path.suffix.lower() == '.png'
    span = math.inf if still else seconds
    frames = [rgb for _, rgb in overlay_frames(result, 0, span, fps, scale,
                                               first_complete=still)]
    if not frames:
        what = (' with the gaze, a published box and the object in view' if still
                else f' in the first {seconds:g} s')
        raise OutputError(f'demo --overlay {path}: no scene frame{what} to draw in '
                          f'{result.bags[0]}')
    if still:
        pil = codec.require_pillow()
        with output_handle(path if out is None else out) as fh:
            pil.fromarray(frames[0]).save(fh, format='PNG')   # type: ignore[attr-defined]
        return path
    if av is None:
        pil = codec.require_pillow()
        images = [pil.fromarray(f) for f in frames]   # type: ignore[attr-defined]
        with output_handle(path if out is None else out) as fh:
            images[0].save(fh, format='GIF', save_all=True, append_images=images[1:],
                           duration=int(round(1000 / fps)), loop=0)
        return path
    with output_handle(path if out is None else out) as fh:
        _write_mp4(av, fh, frames, fps)
    return path


def _write_mp4(av: object, fh: object, frames: list[np.ndarray], fps: float) -> None:
    from fractions import Fraction

    with av.open(fh, mode='w', format='mp4') as container:   # type: ignore[attr-defined]
        stream = container.add_stream('mpeg4', rate=Fraction(fps).limit_denominator(1000))
        height, width = frames[0].shape[:2]
        stream.width, stream.height = width - width % 2, height - height % 2
        stream.pix_fmt = 'yuv420p'
        for rgb in frames:
            frame = av.VideoFrame.from_ndarray(   # type: ignore[attr-defined]
                np.ascontiguousarray(rgb[:stream.height, :stream.width]), format='rgb24')
            for packet in stream.encode(frame):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
