"""``demo --overlay``: the demo's published detections drawn on the synthetic scene (GIF, MP4)."""

from __future__ import annotations

import os

from gaze_object_detector.bags import format as bag
from gaze_object_detector.cli.main import main
from gaze_object_detector.data.simulate.scene import OBJECT_FILL
from gaze_object_detector.data.simulate.simulation import simulate_recording
from gaze_object_detector.render.overlay import BOX, GAZE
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
    assert frames and frames[0].shape == (rec.height, rec.width, 3)
    # A box is drawn exactly on the frames whose paired evaluation detected an object.
    ev = np.flatnonzero(result.eval_recording == 0)
    drawn = [bool(_near(f, BOX, 0).sum() > 50) for f in frames]
    if result.eval_detected[ev].any():
        assert any(drawn)
    else:
        assert not any(drawn)
    mp4 = write_overlay(result, tmp_path / 'overlay.mp4', seconds=2.0)
    av = pytest.importorskip('av')
    with av.open(str(mp4)) as container:
        n = sum(1 for _ in container.decode(video=0))
    assert 15 <= n <= 21


def test_demo_overlay_bad_name_fails_before_the_run(tmp_path, capsys) -> None:
    code = main(['demo', '--bag', str(tmp_path / 'missing'), '--overlay',
                 str(tmp_path / 'x.avi')])
    err = capsys.readouterr().err
    assert code == 1 and 'must end in .gif or .mp4' in err and 'Traceback' not in err
    assert not (tmp_path / 'x.avi').exists()
