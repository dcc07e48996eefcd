"""``demo --overlay``: the demo's published detections drawn on the synthetic scene (GIF, MP4)."""

from __future__ import annotations

import dataclasses
import math
import os

from gaze_object_detector.bags import format as bag
from gaze_object_detector.cli.main import main
from gaze_object_detector.core.errors import OutputError
from gaze_object_detector.data.simulate.scene import OBJECT_FILL
from gaze_object_detector.data.simulate.simulation import simulate_recording
from gaze_object_detector.render.overlay import BOX, GAZE, TRAIL
from gaze_object_detector.ros import demo
from gaze_object_detector.ros.demo_overlay import overlay_frames, write_overlay
import numpy as np
import pytest

PIL = pytest.importorskip('PIL.Image')
DOMAIN_ID = 1 + (os.getpid() + 61) % 100


def _near(img: np.ndarray, colour: tuple[int, int, int], tol: int) -> np.ndarray:
    return np.abs(img.astype(int) - colour).max(axis=2) <= tol


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('overlay_demo')
    rec = simulate_recording('ov0', 's9', seed=501, minutes=0.25)
    bag.convert_recordings([rec], tmp / 'bags', progress=False)
    return tmp / 'bags', rec


def test_demo_overlay_gif_from_the_cli(bags, tmp_path, capsys) -> None:
    folder, rec = bags
    gif = tmp_path / 'out' / 'overlay.gif'
    code = main(['demo', '--bag', str(folder), '--rate', '5', '--domain-id', str(DOMAIN_ID),
                 '--quiet', '--overlay', str(gif)])
    assert code == 0 and f'overlay: {gif}' in capsys.readouterr().out
    with PIL.open(gif) as img:
        assert img.n_frames >= 50 and img.size == (rec.width // 2, rec.height // 2)
        frames = []
        for k in range(img.n_frames):
            img.seek(k)
            frames.append(np.asarray(img.convert('RGB')))
    # The gaze point is drawn on most frames, the object (ground truth) on some.
    assert sum(_near(f, GAZE, 40).sum() > 10 for f in frames) >= 0.5 * len(frames)
    assert any(_near(f, OBJECT_FILL, 20).sum() > 100 for f in frames)


def test_demo_overlay_frames_follow_the_published_detections(bags, tmp_path) -> None:
    folder, rec = bags
    result = demo.run_demo(bags=folder, rate=5.0, domain_id=DOMAIN_ID, progress=False)
    frames = overlay_frames(result, seconds=10.0, fps=10.0, scale=1.0)
    assert frames and frames[0][1].shape == (rec.height, rec.width, 3)
    # Each frame shows the newest published evaluation stamped at or before it (within
    # 0.5 s): its box outline where it detected an object, no box colour where it did not.
    stamps = result.eval_stamp[result.eval_recording == 0]
    boxes = 0
    for t, rgb in frames:
        i = int(np.searchsorted(stamps, t, side='right')) - 1
        if i < 0 or t - stamps[i] > 500_000_000:
            continue
        if result.eval_detected[i]:
            x1, y1, x2, y2 = result.eval_box[i]
            cx, cy = int(round((x1 + x2) / 2)), int(round((y1 + y2) / 2))
            left, top = int(round(min(x1, x2))), int(round(min(y1, y2)))
            if 0 <= left < rec.width and 0 <= cy < rec.height:
                assert tuple(rgb[cy, left]) in (BOX, GAZE), t   # the gaze is drawn on top
                boxes += 1
            if 0 <= top < rec.height and 0 <= cx < rec.width:
                assert tuple(rgb[top, cx]) in (BOX, GAZE), t
        else:
            assert not _near(rgb, BOX, 0).any(), t
    assert boxes, 'no frame with a detection to check'
    # The PNG still is the first frame showing every element, each checked by its pixels.
    png = write_overlay(result, tmp_path / 'still.png', scale=1.0)
    with PIL.open(png) as img:
        still = np.asarray(img.convert('RGB'))
    assert still.shape == (rec.height, rec.width, 3)
    for colour, tol in ((BOX, 0), (GAZE, 40), (TRAIL, 40), (OBJECT_FILL, 20)):
        assert _near(still, colour, tol).sum() > 10, colour
    (t_still, first), = overlay_frames(result, seconds=math.inf, scale=1.0, first_complete=True)
    assert np.array_equal(first, still)
    # Every frame before it lacks one of the four elements: none shows the published box
    # over the object with the gaze on the image.
    earlier = [rgb for t, rgb in overlay_frames(result, seconds=math.inf, scale=1.0)
               if t < t_still]
    assert not any(_near(f, BOX, 0).sum() > 10 and _near(f, OBJECT_FILL, 20).sum() > 10
                   and _near(f, GAZE, 40).sum() > 10 for f in earlier)
    # With no published box anywhere, no frame is complete: one clear error, no file.
    nothing = dataclasses.replace(result, eval_detected=np.zeros_like(result.eval_detected))
    with pytest.raises(OutputError, match='no scene frame with the gaze, a published box and '
                                          'the object in view to draw in'):
        write_overlay(nothing, tmp_path / 'none.png', scale=1.0)
    assert not list(tmp_path.glob('*none*'))
    mp4 = write_overlay(result, tmp_path / 'overlay.mp4', seconds=2.0)
    av = pytest.importorskip('av')
    with av.open(str(mp4)) as container:
        n = sum(1 for _ in container.decode(video=0))
    assert 15 <= n <= 21


def test_demo_overlay_bad_name_fails_before_the_run(tmp_path, capsys) -> None:
    code = main(['demo', '--bag', str(tmp_path / 'missing'), '--overlay',
                 str(tmp_path / 'x.avi')])
    err = capsys.readouterr().err
    assert code == 1 and 'must end in .gif, .mp4 or .png' in err and 'Traceback' not in err
    assert not (tmp_path / 'x.avi').exists()
