"""Tests of the tabletop scenario, the camera table, and that walk did not change."""

import dataclasses
import json
from pathlib import Path
import sys

from gaze_object_detector.cli import main as cli
from gaze_object_detector.core.errors import SimulationError
from gaze_object_detector.data.compare import recording_differences
from gaze_object_detector.data.recording import read_dataset, Recording, write_recording
from gaze_object_detector.data.simulate.camera import CAMERAS
from gaze_object_detector.data.simulate.dataset import simulate_many
from gaze_object_detector.data.simulate.scenarios.tabletop import ANNOTATED, KINDS
from gaze_object_detector.data.simulate.simulation import simulate
from gaze_object_detector.data.stats import dataset_stats, format_stats
import numpy as np
import pytest

#: simulate_many(3, 0.5, 2, seed=7) (walk, Pupil Invisible) as made on the commit before
#: scenarios and cameras were added (46a0b3c): walk must stay the same run, compared within
#: the tolerances of ``data.compare`` (never by its bits, which depend on the CPU's BLAS and
#: vector-math kernels). Rewrite it only when walk is meant to change:
#: ``.venv/bin/python test/test_simulate_tabletop.py --write-walk-reference``.
WALK_REFERENCE = Path(__file__).parent / 'data' / 'walk_reference.npz'
WALK_ARGS = (3, 0.5, 2)
WALK_SEED = 7


@pytest.fixture(scope='module')
def tables():
    """Four 3-minute tabletop recordings per camera, the same seeds."""
    return {name: simulate_many(4, 3.0, 2, seed=21, scenario='tabletop', camera=name)
            for name in CAMERAS}


def _walk_recordings():
    return [sim.recording for sim in simulate_many(*WALK_ARGS, seed=WALK_SEED)]


def write_walk_reference(path=WALK_REFERENCE):
    """Store the walk recordings' arrays and headers (the pinned run) in one ``.npz``."""
    arrays = {}
    for i, rec in enumerate(_walk_recordings()):
        for name in ('gaze_t', 'gaze_xyz', 'frame_t', 'box_t', 'boxes'):
            arrays[f'{i}/{name}'] = getattr(rec, name)
        header = {'recording_id': rec.recording_id, 'width': rec.width, 'height': rec.height,
                  'subject': rec.subject, 'box_labels': list(rec.box_labels), 'meta': rec.meta}
        arrays[f'{i}/header'] = np.frombuffer(json.dumps(header).encode(), np.uint8)
    np.savez_compressed(path, **arrays)


def read_walk_reference(path=WALK_REFERENCE):
    """Read the pinned walk recordings as :class:`Recording` objects."""
    with np.load(path) as data:
        count = len({key.split('/')[0] for key in data.files})
        out = []
        for i in range(count):
            header = json.loads(data[f'{i}/header'].tobytes())
            out.append(Recording(
                recording_id=header['recording_id'], width=header['width'],
                height=header['height'], subject=header['subject'],
                box_labels=tuple(header['box_labels']), meta=header['meta'],
                **{name: data[f'{i}/{name}']
                   for name in ('gaze_t', 'gaze_xyz', 'frame_t', 'box_t', 'boxes')}))
    return out


def test_walk_is_unchanged():
    """The library's default depth model, ``clean``, is the pinned run's depth to the bit.

    The reference was made before depth models existed: its ``recording.json`` names none,
    which means ``clean`` (``learning.prior.LEGACY_DEPTH_MODEL``); that one key is added.
    """
    fresh = _walk_recordings()
    pinned = [dataclasses.replace(rec, meta={**rec.meta, 'depth_model': 'clean'})
              for rec in read_walk_reference()]
    assert all('depth_model' not in rec.meta for rec in read_walk_reference())
    assert len(fresh) == len(pinned) == WALK_ARGS[0]
    for rec in fresh:
        assert (rec.meta['scenario'], rec.meta['camera']) == ('walk', 'pupil-invisible')
    problems = [p for a, b in zip(fresh, pinned) for p in recording_differences(a, b)]
    assert not problems, problems


def test_walk_reference_check_catches_a_changed_run():
    """The comparison is not vacuous: one depth moved by a millimetre is a difference."""
    pinned = read_walk_reference()[0]
    moved = pinned.gaze_xyz.copy()
    moved[np.flatnonzero(np.isfinite(moved[:, 2]))[100], 2] += 1e-3
    changed = dataclasses.replace(pinned, gaze_xyz=moved)
    problems = recording_differences(changed, pinned)
    assert len(problems) == 1 and 'gaze_xyz: 1 of' in problems[0], problems
    late = dataclasses.replace(pinned, frame_t=pinned.frame_t + 2000,
                               box_t=pinned.box_t + 2000)
    assert [p.split(': ')[1] for p in recording_differences(late, pinned)] == \
        ['frame_t', 'box_t']
    assert not recording_differences(
        dataclasses.replace(pinned, frame_t=pinned.frame_t + 999, box_t=pinned.box_t + 999),
        pinned)


def test_tabletop_is_deterministic():
    a = simulate('r', 's0', 5, minutes=0.5, scenario='tabletop').recording
    b = simulate('r', 's0', 5, minutes=0.5, scenario='tabletop').recording
    c = simulate('r', 's0', 6, minutes=0.5, scenario='tabletop').recording
    assert np.array_equal(a.gaze_xyz, b.gaze_xyz, equal_nan=True)
    assert np.array_equal(a.boxes, b.boxes) and a.box_labels == b.box_labels
    assert a.meta == b.meta and a.meta['scenario'] == 'tabletop'
    assert not np.array_equal(a.gaze_xyz, c.gaze_xyz, equal_nan=True)


def test_objects_are_within_reach(tables):
    for sim in tables['pupil-invisible']:
        kinds = np.array(KINDS)[sim.episodes['kind'][sim.fixations['episode']]]
        depth = sim.fixations['depth'][np.isin(kinds, ANNOTATED)]
        assert len(depth) > 20
        assert depth.min() >= 0.3 and depth.max() <= 1.5


def _sizes(rec, lo, hi):
    inside = (rec.box_t >= lo) & (rec.box_t < hi)
    b = rec.boxes[inside]
    return np.sqrt((b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]))


def test_handovers_grow_and_shrink(tables):
    grow = shrink = 0
    for sim in tables['pupil-invisible']:
        rec = sim.recording
        for ep in sim.episodes[sim.episodes['kind'] == KINDS.index('handover')]:
            size = _sizes(rec, ep['start_ns'], ep['end_ns'])
            if len(size) < 10:
                continue
            ratio = np.median(size[-5:]) / np.median(size[:5])
            grow += ratio > 1.5
            shrink += ratio < 1 / 1.5
    assert grow >= 1 and shrink >= 1


def test_gripper_face_annotated_reading_not(tables):
    sims = tables['pupil-invisible']
    labels = {label for sim in sims for label in sim.recording.box_labels}
    assert {'robot face', 'robot gripper'} <= labels
    for sim in sims:
        rec = sim.recording
        for ep in sim.episodes[np.isin(sim.episodes['kind'],
                                       [KINDS.index(k) for k in ('reading', 'idle', 'away')])]:
            assert len(_sizes(rec, ep['start_ns'], ep['end_ns'])) == 0


def test_glances_leave_the_image_on_the_narrow_camera(tables):
    def off_or_lost(sims):
        n = hit = 0
        for sim in sims:
            rec = sim.recording
            for ep in sim.episodes[sim.episodes['kind'] == KINDS.index('away')]:
                during = (rec.gaze_t >= ep['start_ns'] + 2e8) & (rec.gaze_t < ep['end_ns'])
                x, y = rec.gaze_xyz[during, 0], rec.gaze_xyz[during, 1]
                off = ~np.isfinite(x) | (x < 0) | (x > rec.width) | (y < 0) | (y > rec.height)
                n, hit = n + len(x), hit + int(off.sum())
        return hit / n

    core, invisible = off_or_lost(tables['pupil-core']), off_or_lost(tables['pupil-invisible'])
    assert core > 0.3 and core > invisible


def test_cameras_set_resolution_and_pixel_geometry(tables):
    ref = tables['pupil-invisible']
    for name, cam in CAMERAS.items():
        for sim, base in zip(tables[name], ref):
            rec = sim.recording
            assert (rec.width, rec.height) == (cam.width, cam.height)
            assert rec.meta['camera'] == name and rec.meta['focal_px'] == cam.focal_px
            b = rec.boxes
            assert len(b) and b.min() >= 0 and np.all(b[:, [0, 2]] <= cam.width)
            assert np.all(b[:, [1, 3]] <= cam.height)
            # the same world, seen through another lens: sizes scale with the focal length
            everything = (0, 2**62)
            ratio = (np.median(_sizes(rec, *everything))
                     / np.median(_sizes(base.recording, *everything)))
            assert ratio == pytest.approx(cam.focal_px / 758.0, rel=0.05)


def test_protocol_intervals_like_walk(tables):
    for sim in tables['neon']:
        rec = sim.recording
        cal, val = rec.meta['protocol']['calibration'], rec.meta['protocol']['validation']
        assert all(isinstance(v, int) for v in cal + val)
        assert abs(cal[0] - rec.gaze_t[0]) < 0.01e9 and 5e9 < cal[1] - cal[0] < 13e9
        assert abs(val[1] - rec.gaze_t[-1]) < 0.1e9 and 5e9 < val[1] - val[0] < 13e9
        in_phase = (rec.box_t < cal[1]) | (rec.box_t >= val[0])
        assert not in_phase.any()
        # the marker moves in the image (head circles), the gaze follows it
        during = (rec.gaze_t >= cal[0] + 1.5e9) & (rec.gaze_t < cal[1]) & rec.valid
        assert np.ptp(rec.gaze_xyz[during, 0]) > 5 * CAMERAS['neon'].px_per_deg
    share = [len(s.recording.box_t) / len(s.recording.frame_t) for s in tables['neon']]
    assert 0.15 < np.mean(share) < 0.4


def test_scenario_and_camera_round_trip_and_inspect(tmp_path):
    out = tmp_path / 'mixed'
    for k, scenario in enumerate(('walk', 'tabletop')):
        rec = simulate(f'{scenario}0', 's0', 3 + k, minutes=0.5, scenario=scenario,
                       camera='pupil-core').recording
        write_recording(rec, out)
    back = {r.recording_id: r for r in read_dataset(out)}
    assert back['tabletop0'].meta['scenario'] == 'tabletop'
    assert back['walk0'].meta['camera'] == 'pupil-core'
    stats = dataset_stats(out, progress=False)
    assert set(stats['by_scenario']) == {'walk', 'tabletop'}
    assert stats['by_scenario']['tabletop']['recordings'] == 1
    assert '| tabletop | 1 |' in format_stats(stats)


def test_cli_scenario_and_camera(tmp_path, capsys):
    out = tmp_path / 'core'
    assert cli.main(['simulate', '--out', str(out), '--recordings', '1', '--minutes', '0.3',
                     '--scenario', 'tabletop', '--camera', 'pupil-core']) == 0
    assert 'tabletop, pupil-core' in capsys.readouterr().out
    rec = read_dataset(out)[0]
    assert (rec.width, rec.height, rec.meta['scenario']) == (1280, 720, 'tabletop')
    with pytest.raises(SystemExit):
        cli.main(['simulate', '--out', str(tmp_path / 'x'), '--camera', 'gopro'])
    with pytest.raises(SimulationError, match='unknown camera'):
        simulate('r', 's0', 1, minutes=0.2, camera='gopro')
    with pytest.raises(SimulationError, match='unknown scenario'):
        simulate('r', 's0', 1, minutes=0.2, scenario='kitchen')


if __name__ == '__main__' and sys.argv[1:] == ['--write-walk-reference']:
    write_walk_reference()
    print(f'wrote {WALK_REFERENCE}')
