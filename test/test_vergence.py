"""core/vergence.py and import neon-recording on the real Neon recording, and on geometry."""

from __future__ import annotations

import math
from pathlib import Path

from gaze_object_detector.cli import main as cli
from gaze_object_detector.core.errors import RecordingError
from gaze_object_detector.core.vergence import (horizontal_vergence_deg, KAPPA_DEG, vergence_z,
                                                vergence_z_one)
from gaze_object_detector.data.importers.neon_recording import read_neon_recording
from gaze_object_detector.data.recording import read_dataset
import numpy as np
import pytest

nr = pytest.importorskip('pupil_labs.neon_recording')

FOLDER = Path(__file__).parent / 'data' / 'neon_demo_recording'


@pytest.fixture(scope='module')
def eye():
    """Give the real recording's eye state, as the library reads it."""
    return nr.open(FOLDER).eyeball


def _args(eye):
    return (np.asarray(eye.center_left, np.float64), np.asarray(eye.optical_axis_left, np.float64),
            np.asarray(eye.center_right, np.float64),
            np.asarray(eye.optical_axis_right, np.float64))


def _yaw(deg: float) -> np.ndarray:
    """Rotation matrix about the camera's y axis (+deg turns +z towards +x)."""
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def least_squares_z(cl, al, cr, ar, kappa=KAPPA_DEG) -> np.ndarray:
    """Return the z of the point nearest to both visual-axis lines, by least squares.

    Minimises the summed squared distance to the two lines: sum_i (I - d_i d_i^T) (X - p_i)
    = 0; for two lines that is the midpoint of their common perpendicular. Returns its z in
    metres (NaN unless in front of both eyes).
    """
    out = np.full(len(cl), np.nan)
    for k in range(len(cl)):
        d1 = _yaw(kappa) @ al[k]
        d2 = _yaw(-kappa) @ ar[k]
        d1, d2 = d1 / np.linalg.norm(d1), d2 / np.linalg.norm(d2)
        m1, m2 = np.eye(3) - np.outer(d1, d1), np.eye(3) - np.outer(d2, d2)
        x = np.linalg.solve(m1 + m2, m1 @ cl[k] + m2 @ cr[k])
        if (x - cl[k]) @ d1 > 0 and (x - cr[k]) @ d2 > 0:
            out[k] = x[2] / 1000.0
    return out


def test_depth_equals_least_squares_on_the_real_recording(eye):
    """Both formulations agree within 1 mm on every sample of the real eye state."""
    args = _args(eye)
    z = vergence_z(*args)
    ref = least_squares_z(*args)
    assert np.isfinite(z).mean() > 0.95
    assert (np.isfinite(z) == np.isfinite(ref)).all()
    ok = np.isfinite(z)
    assert np.abs(z[ok] - ref[ok]).max() < 1e-3


def test_per_sample_path_equals_the_batch(eye):
    """vergence_z_one (math only, the bridge's) = vergence_z within 1 micrometre."""
    args = _args(eye)
    z = vergence_z(*args)
    one = np.array([vergence_z_one(*(tuple(float(v) for v in a[k]) for a in args))
                    for k in range(len(z))])
    assert (np.isnan(one) == np.isnan(z)).all()
    ok = np.isfinite(z)
    assert np.abs(one[ok] - z[ok]).max() < 1e-6


def test_median_depth_within_fixations_is_a_seated_distance(eye):
    """The median vergence depth inside Neon's own fixations lies in 0.4-1.5 m."""
    rec = nr.open(FOLDER)
    z = vergence_z(*_args(eye))
    t = np.asarray(eye.time)
    inside = np.zeros(len(t), bool)
    for lo, hi in zip(rec.fixations.start_time, rec.fixations.stop_time):
        inside |= (t >= lo) & (t <= hi)
    assert 0.4 < np.nanmedian(z[inside]) < 1.5
    # The optical axes themselves diverge (kappa 0): most samples have no depth.
    assert np.isnan(vergence_z(*_args(eye), kappa_deg=0.0)).mean() > 0.9
    assert np.median(horizontal_vergence_deg(*_args(eye)[1::2], kappa_deg=0.0)) < 0


def test_geometry_of_a_known_target():
    """Optical axes made from a known target and kappa give back its depth; bad cases NaN."""
    cl, cr = np.array([-31.5, 12.0, -36.0]), np.array([31.5, 14.0, -37.0])
    for target in ([0.0, 0.0, 400.0], [150.0, -80.0, 900.0], [-300.0, 40.0, 2500.0]):
        p = np.array(target)
        vl = (p - cl) / np.linalg.norm(p - cl)
        vr = (p - cr) / np.linalg.norm(p - cr)
        al, ar = _yaw(-KAPPA_DEG) @ vl, _yaw(KAPPA_DEG) @ vr     # optical = visual - kappa
        z = vergence_z(cl[None], al[None], cr[None], ar[None])[0]
        assert z == pytest.approx(p[2] / 1000.0, abs=1e-9)
        assert vergence_z_one(tuple(cl), tuple(al), tuple(cr), tuple(ar)) == \
            pytest.approx(p[2] / 1000.0, abs=1e-9)
        assert vergence_z(cl[None], vl[None], cr[None], vr[None], kappa_deg=0.0)[0] == \
            pytest.approx(p[2] / 1000.0, abs=1e-9)      # per-eye gaze: kappa 0
    ahead = np.array([0.0, 0.0, 1.0])
    bad = [(cl, ahead, cr, ahead, 0.0),                         # parallel
           (cl, _yaw(-3) @ ahead, cr, _yaw(3) @ ahead, 0.0),     # diverging: behind the eyes
           (cl * np.nan, ahead, cr, ahead, KAPPA_DEG),           # not finite
           (cl, ahead * 0.0, cr, ahead, KAPPA_DEG),              # no length
           (cl, np.array([0.0, 0.0, np.inf]), cr, ahead, KAPPA_DEG)]
    for c1, a1, c2, a2, kappa in bad:
        assert np.isnan(vergence_z(c1[None], a1[None], c2[None], a2[None], kappa)[0])
        assert math.isnan(vergence_z_one(tuple(c1), tuple(a1), tuple(c2), tuple(a2), kappa))


def test_importer_reads_the_real_recording(eye, tmp_path, capsys):
    """Depth from the eye state (= vergence_z within 1 mm), blinks invalid, no boxes."""
    result = read_neon_recording(FOLDER)
    rec = result.recordings[0]
    assert (rec.width, rec.height, rec.subject) == (1600, 1200, 'dom')
    assert len(rec.gaze_t) == 1788 and len(rec.frame_t) == 292 and len(rec.boxes) == 0
    z = vergence_z(*_args(eye))
    valid = np.isfinite(rec.gaze_xyz[:, 0])
    assert (~valid).sum() == 100 and any('2 blink(s)' in line for line in result.dropped)
    both = valid & np.isfinite(z)
    assert np.abs(rec.gaze_xyz[both, 2] - z[both]).max() < 1e-3
    assert np.isnan(rec.gaze_xyz[~valid]).all()
    out = tmp_path / 'ds'
    assert cli.main(['import', 'neon-recording', str(FOLDER), '--out', str(out),
                     '--id', 'neon1']) == 0
    back = read_dataset(out)[0]
    assert back.recording_id == 'neon1'
    assert np.allclose(back.gaze_xyz, rec.gaze_xyz, equal_nan=True, atol=1e-9)
    assert 'blink' in capsys.readouterr().err


def test_importer_errors_name_the_folder(tmp_path):
    """Not a folder, or a folder that is no Neon recording: one RecordingError naming it."""
    with pytest.raises(RecordingError, match='recording folder not found'):
        read_neon_recording(tmp_path / 'missing')
    (tmp_path / 'info.json').write_text('{}')
    with pytest.raises(RecordingError, match=str(tmp_path)):
        read_neon_recording(tmp_path)
