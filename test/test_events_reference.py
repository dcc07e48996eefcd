"""The online I-VT and I-DT fixations against pymovements' ``ivt`` / ``idt`` on real gaze.

The real Pupil Invisible example in ``test/data`` (about 17 s at 200 Hz, Pupil Cloud export)
is read with the package's importer, converted to angles with the Invisible's intrinsics
(``EventConfig.for_camera``) and pushed sample by sample through ``SampleLabeller`` (the
per-sample stage of ``SlidingEvents`` in ``OnlineDetector``). pymovements (a test dependency
only) gets the very same (smoothed) angles and velocities. Its ``idt`` counts its minimum
duration in samples of a constant interval, so it is given sample indices as time; the
online I-DT counts samples too (``idt_min_samples``), so both see the same input.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from gaze_object_detector.core.event_windows import label_stream
from gaze_object_detector.core.events import EventConfig, SampleLabeller
from gaze_object_detector.data.importers.pupil_cloud import import_pupil_cloud
import numpy as np
import pytest

pm_events = pytest.importorskip('pymovements.events')

REAL = Path(__file__).resolve().parent / 'data' / 'pupil_invisible_example'


@pytest.fixture(scope='module')
def stream() -> dict:
    rec = import_pupil_cloud(REAL)
    valid = np.isfinite(rec.gaze_xyz[:, :2]).all(axis=1)
    t, xy = rec.gaze_t[valid], rec.gaze_xyz[valid, :2]
    assert len(t) > 3000
    config = EventConfig.for_camera(rec.width, rec.height)
    return {'t': t, 'xy': xy, 'config': config}


def _online(t: np.ndarray, xy: np.ndarray, config: EventConfig) -> dict:
    """Push every sample through the online stage; return labels, I-DT ages and closings."""
    lab = SampleLabeller(config)
    labels, idt_ages, closed = [], [], []
    for ti, (x, y) in zip(t.tolist(), xy.tolist()):
        rec = lab.step(ti, x, y)
        labels.append(rec[4])
        idt_ages.append(rec[10])
        if lab.closed is not None:
            closed.append((lab.closed[0], lab.closed[2]))
    return {'label': np.array(labels), 'idt_age': np.array(idt_ages), 'closed': closed}


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index of each run of True."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
    return list(zip(edges[::2].tolist(), (edges[1::2] - 1).tolist()))


@pytest.mark.parametrize('fixation_deg_s', [20.0, 30.0, 50.0])
def test_online_ivt_fixations_equal_pymovements(stream, fixation_deg_s):
    config = dataclasses.replace(stream['config'], fixation_deg_s=fixation_deg_s,
                                 saccade_off_deg_s=max(60.0, fixation_deg_s))
    t, xy = stream['t'], stream['xy']
    online = _online(t, xy, config)
    offline = label_stream(t, xy, config)
    assert np.array_equal(online['label'], offline['label'])
    # Our fixations: runs of fixation samples lasting >= fixation_min_s (first to last).
    min_ns = int(round(config.fixation_min_s * 1e9))
    rel = (t - t[0]).tolist()   # pymovements' event frame goes through float64: small times
    ours = [(rel[a], rel[b]) for a, b in _runs(online['label'] == 0) if t[b] - t[a] >= min_ns]
    # pymovements on the same velocities (a sample without one, the first after a gap, is
    # NaN there and breaks a fixation as it does ours).
    v = offline['v'].copy()
    v[offline['label'] < 0] = np.nan
    ref = pm_events.ivt(np.c_[v, np.zeros_like(v)], timesteps=t - t[0],
                        minimum_duration=min_ns, velocity_threshold=fixation_deg_s).frame
    theirs = list(zip(ref['onset'].to_list(), ref['offset'].to_list()))
    assert len(ours) > 10
    assert ours == theirs


@pytest.mark.parametrize('dispersion,min_samples', [(1.0, 20), (1.5, 20), (2.5, 40)])
def test_online_idt_fixations_equal_pymovements(stream, dispersion, min_samples):
    config = dataclasses.replace(stream['config'], idt_dispersion_deg=dispersion,
                                 idt_min_samples=min_samples)
    t, xy = stream['t'], stream['xy']
    online = _online(t, xy, config)
    n = len(t)
    s = label_stream(t, xy, config)
    ab = np.c_[s['a'], s['b']]   # the (smoothed) angles the online I-DT works on
    ref = pm_events.idt(ab, timesteps=np.arange(n), minimum_duration=min_samples,
                        dispersion_threshold=dispersion).frame
    theirs = list(zip(ref['onset'].to_list(), ref['offset'].to_list()))
    # Ours: each closed fixation ends at its closing sample (onset: its first sample); one
    # still holding at the last sample is closed by the end of the data, as pymovements does.
    assert len(np.unique(t)) == n   # times are unique here, so a time names its sample
    ours = [(int(np.searchsorted(t, onset)), k) for onset, k in online['closed']]
    if online['idt_age'][-1] >= 0:
        ours.append((int(np.searchsorted(t, t[-1] - online['idt_age'][-1])), n - 1))
    assert len(ours) > 5
    assert ours == theirs
