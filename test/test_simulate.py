"""Tests of the simulator: determinism, the native layout, and the paper's hard properties."""

from pathlib import Path

from gaze_object_detector.cli import main as cli
from gaze_object_detector.core.errors import SimulationError
from gaze_object_detector.data.recording import read_dataset, write_recording
from gaze_object_detector.data.simulate.camera import PUPIL_INVISIBLE
from gaze_object_detector.data.simulate.compare_real import compare, ivt
from gaze_object_detector.data.simulate.dataset import (simulate_dataset, simulate_many,
                                                        simulate_recordings)
from gaze_object_detector.data.simulate.scenarios.walk import KINDS
from gaze_object_detector.data.simulate.simulation import simulate, simulate_recording
from gaze_object_detector.data.simulate.subjects import subject_profile
import numpy as np
import pytest
from scipy import stats

REAL = Path(__file__).resolve().parent / 'data' / 'pupil_invisible_example'

# The paper's box table (Weber et al. 2022), pixels.
PAPER_BOXES = {'width': (16, 1056, 177, 154), 'height': (18, 955, 227, 185)}


@pytest.fixture(scope='module')
def paper():
    """Simulate the paper-sized default: 15 recordings x 5 min, 5 subjects, seed 0 (~5 s)."""
    return simulate_many(15, 5.0, 5, seed=0)


def same(a, b):
    return (a.recording_id == b.recording_id and a.subject == b.subject
            and np.array_equal(a.gaze_t, b.gaze_t)
            and np.array_equal(a.gaze_xyz, b.gaze_xyz, equal_nan=True)
            and np.array_equal(a.frame_t, b.frame_t) and np.array_equal(a.box_t, b.box_t)
            and np.array_equal(a.boxes, b.boxes) and a.box_labels == b.box_labels
            and a.meta == b.meta)


def test_deterministic_for_a_seed():
    a = simulate_recording('r', 's0', 3, minutes=0.5)
    b = simulate_recording('r', 's0', 3, minutes=0.5)
    c = simulate_recording('r', 's0', 4, minutes=0.5)
    assert same(a, b)
    assert not np.array_equal(a.gaze_xyz, c.gaze_xyz, equal_nan=True)
    assert not np.array_equal(a.boxes, c.boxes) or len(a.boxes) != len(c.boxes)


def test_recording_k_does_not_depend_on_n():
    two = simulate_recordings(2, 0.3, subjects=2, seed=5)
    three = simulate_recordings(3, 0.3, subjects=2, seed=5)
    assert [r.recording_id for r in three] == ['rec00', 'rec01', 'rec02']
    assert [r.subject for r in three] == ['s0', 's1', 's0']
    assert same(two[0], three[0]) and same(two[1], three[1])
    assert not np.array_equal(three[0].gaze_xyz, three[2].gaze_xyz, equal_nan=True)


def test_dataset_reads_back_equal(tmp_path):
    out = tmp_path / 'ds'
    paths = simulate_dataset(out, recordings=2, minutes=0.3, subjects=2, seed=1,
                             progress=False)
    assert [p.name for p in paths] == ['rec00', 'rec01']
    back = read_dataset(out)
    for a, b in zip(back, simulate_recordings(2, 0.3, subjects=2, seed=1)):
        assert same(a, b)
    assert np.isnan(back[0].gaze_xyz).any()   # NaN rows survive the CSV round trip
    assert sorted(p.name for p in tmp_path.iterdir()) == ['ds']   # no temp folder left


def test_refuses_to_overwrite_without_force(tmp_path):
    out = tmp_path / 'ds'
    simulate_dataset(out, recordings=2, minutes=0.2, seed=1, progress=False)
    with pytest.raises(SimulationError, match='not empty'):
        simulate_dataset(out, recordings=1, minutes=0.2, seed=2, progress=False)
    assert sorted(p.name for p in out.iterdir()) == ['rec00', 'rec01']
    simulate_dataset(out, recordings=1, minutes=0.2, seed=2, force=True, progress=False)
    assert sorted(p.name for p in out.iterdir()) == ['rec00']   # replaced as a whole
    assert same(read_dataset(out)[0], simulate_recordings(1, 0.2, seed=2)[0])
    (out / 'notes.txt').write_text('mine')
    with pytest.raises(SimulationError, match='notes.txt'):
        simulate_dataset(out, recordings=1, minutes=0.2, force=True, progress=False)
    assert (out / 'notes.txt').read_text() == 'mine'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['ds']


def test_cli_simulate_and_refusal(tmp_path, capsys):
    out = tmp_path / 'cli'
    args = ['simulate', '--out', str(out), '--recordings', '2', '--minutes', '0.2',
            '--subjects', '2', '--seed', '3', '--no-protocol']
    assert cli.main(args) == 0
    assert '2 simulated recordings' in capsys.readouterr().out
    recs = read_dataset(out)
    assert all(r.meta['protocol'] == {} for r in recs)
    assert {r.meta['depth_model'] for r in recs} == {'none'}   # the Invisible's: no depth
    assert same(recs[1], simulate_recordings(2, 0.2, 2, seed=3, protocol=False,
                                             depth_model='camera')[1])
    assert cli.main(args) == 1
    assert 'not empty' in capsys.readouterr().err
    assert cli.main([*args, '--force', '--object-share', '0.95']) == 0


@pytest.mark.parametrize('kwargs, match', [
    ({'seed': -1}, 'seed'), ({'object_share': 1.5}, 'object_share'),
    ({'minutes': 0.0}, 'minutes'), ({'colour': 'red'}, 'unknown'),
    ({'object_share': 0.9}, 'no-protocol'), ({'population_seed': 1.5}, 'population_seed'),
])
def test_bad_parameters_are_refused(kwargs, match):
    args = {'recording_id': 'r', 'subject': 's0', 'seed': 0, 'minutes': 0.5, **kwargs}
    with pytest.raises(SimulationError, match=match):
        simulate_recording(**args)


def test_bad_dataset_parameters_touch_no_file(tmp_path):
    with pytest.raises(SimulationError, match='recordings'):
        simulate_dataset(tmp_path / 'a', recordings=0, progress=False)
    with pytest.raises(SimulationError, match='object_share'):
        simulate_dataset(tmp_path / 'a', recordings=1, object_share=-0.1, progress=False)
    assert list(tmp_path.iterdir()) == []


def box_sizes(recordings):
    boxes = np.concatenate([r.boxes for r in recordings])
    return boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1]


def test_box_statistics_match_the_paper(paper):
    recs = [s.recording for s in paper]
    width, height = box_sizes(recs)
    for name, values in (('width', width), ('height', height)):
        lo, hi, mean, sd = PAPER_BOXES[name]
        assert abs(values.mean() / mean - 1) < 0.15, (name, values.mean())
        assert abs(values.std() / sd - 1) < 0.15, (name, values.std())
        assert 10 <= values.min() <= 3 * lo and 0.75 * hi <= values.max() <= 1088
    share = sum(len(r.box_t) for r in recs) / sum(len(r.frame_t) for r in recs)
    assert 0.20 <= share <= 0.35
    assert all(np.isin(r.box_t, r.frame_t).all() for r in recs)
    # large objects are seen in part: their boxes touch the image border
    touching = (np.concatenate([r.boxes for r in recs])[:, [0, 1]] <= 0).any(axis=1) | (
        np.concatenate([r.boxes for r in recs])[:, 2] >= 1088)
    assert 0.01 < touching.mean() < 0.5


def test_object_share_is_configurable():
    low = simulate_recordings(3, 2.0, seed=2, object_share=0.1)
    share = sum(len(r.box_t) for r in low) / sum(len(r.frame_t) for r in low)
    assert 0.06 < share < 0.14
    none = simulate_recording('r', 's0', 1, minutes=0.5, object_share=0.0)
    assert len(none.box_t) == 0 and len(none.gaze_t) > 0


def test_rates_and_frame(paper):
    rec = paper[0].recording
    assert (rec.width, rec.height) == (1088, 1080)
    rate = (len(rec.gaze_t) - 1) / rec.duration_s
    assert abs(rate - 200) < 1
    dt = np.diff(rec.gaze_t) / 1e6
    assert np.std(dt) > 0.1                                    # jitter
    assert 0.2 < np.mean(np.abs(dt - 8) < 1) < 0.3              # the 4-4-4-8 ms pattern
    assert abs(1e9 / np.diff(rec.frame_t).mean() - 30) < 0.3
    assert rec.frame_t[0] >= rec.gaze_t[0] and rec.frame_t[-1] <= rec.gaze_t[-1]
    z = rec.gaze_xyz[rec.valid, 2]
    assert np.isfinite(z).all() and 0.2 < z.min() and np.median(z) < 10   # metres


def test_invalid_runs_exist(paper):
    for sim in paper[:5]:
        invalid = ~sim.recording.valid
        edges = np.diff(np.concatenate([[0], invalid.astype(int), [0]]))
        lengths = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
        assert 0.01 < invalid.mean() < 0.2
        assert (lengths >= 10).sum() >= 5                       # blinks and drop-outs
        assert np.isnan(sim.recording.gaze_xyz[invalid]).all()   # kept as NaN rows


def gaze_in_boxes(rec):
    """Check valid gaze samples on annotated frames: inside the box? and the box size."""
    frame = np.searchsorted(rec.frame_t, rec.gaze_t, side='right') - 1
    ok = (frame >= 0) & rec.valid
    k = np.searchsorted(rec.box_t, rec.frame_t[np.clip(frame, 0, None)])
    k = np.clip(k, 0, max(len(rec.box_t) - 1, 0))
    ok &= rec.box_t[k] == rec.frame_t[np.clip(frame, 0, None)]
    box, gaze = rec.boxes[k[ok]], rec.gaze_xyz[ok]
    inside = ((gaze[:, 0] >= box[:, 0]) & (gaze[:, 0] <= box[:, 2])
              & (gaze[:, 1] >= box[:, 1]) & (gaze[:, 1] <= box[:, 3]))
    return inside, np.sqrt((box[:, 2] - box[:, 0]) * (box[:, 3] - box[:, 1]))


def test_gaze_mostly_inside_the_box_worse_for_small_objects(paper):
    results = [gaze_in_boxes(s.recording) for s in paper[:6]]
    inside = np.concatenate([r[0] for r in results])
    size = np.concatenate([r[1] for r in results])
    assert 0.6 < inside.mean() < 0.97
    assert inside[size < 60].mean() < inside[size > 200].mean() - 0.15


def test_boxes_move_and_gaze_follows(paper):
    travel, ratio = [], []
    for sim in paper[:6]:
        rec = sim.recording
        frame = np.searchsorted(rec.frame_t, rec.gaze_t, side='right') - 1
        for ep in sim.episodes[sim.episodes['kind'] == KINDS.index('object')]:
            on = (rec.box_t >= ep['start_ns']) & (rec.box_t < ep['end_ns'])
            if on.sum() < 30:
                continue
            centre = (rec.boxes[on, :2] + rec.boxes[on, 2:]) / 2
            travel.append(np.hypot(*(centre[-1] - centre[0])))
            if travel[-1] < 60:
                continue
            take = (rec.gaze_t >= rec.box_t[on][0]) & (rec.gaze_t < ep['end_ns']) & rec.valid
            k = np.searchsorted(rec.box_t[on], rec.frame_t[frame[take]])
            gaze = rec.gaze_xyz[take, :2]
            # the gaze trajectory is mostly the box's: gaze relative to the box varies less
            # than the gaze itself, and than gaze relative to the box played backwards
            k = np.clip(k, 0, len(centre) - 1)
            spread = gaze.var(axis=0).sum()
            ratio.append([(gaze - centre[k]).var(axis=0).sum() / spread,
                          (gaze - centre[::-1][k]).var(axis=0).sum() / spread])
    ratio = np.array(ratio)
    assert len(travel) > 30 and np.median(travel) > 20     # boxes translate and scale
    assert len(ratio) > 10 and np.median(ratio[:, 0]) < 0.75 < 1 < np.median(ratio[:, 1])


def test_depth_consistent_with_size(paper):
    sizes, inverse = [], []
    for sim in paper[:6]:
        rec = sim.recording
        i = np.clip(np.searchsorted(rec.gaze_t, rec.box_t), 0, len(rec.gaze_t) - 1)
        z = rec.gaze_xyz[i, 2]
        ok = np.isfinite(z)
        b = rec.boxes[ok]
        sizes.append(np.sqrt((b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])))
        inverse.append(1 / z[ok])
    assert np.corrcoef(np.concatenate(sizes), np.concatenate(inverse))[0, 1] > 0.3
    # the generated objects obey size_px = focal * physical / distance (before clipping)
    fix = paper[0].fixations
    assert PUPIL_INVISIBLE.focal_px == pytest.approx(758, abs=1) and np.all(fix['depth'] > 0.2)


def test_protocol_phases_at_start_and_end(paper):
    rec = paper[0].recording
    cal, val = rec.meta['protocol']['calibration'], rec.meta['protocol']['validation']
    assert abs(cal[0] - rec.gaze_t[0]) < 0.01e9 and cal[1] - cal[0] > 5e9
    assert abs(val[1] - rec.gaze_t[-1]) < 0.1e9
    in_phase = ((rec.box_t >= cal[0]) & (rec.box_t < cal[1])) | (rec.box_t >= val[0])
    assert not in_phase.any()                           # the marker is not annotated
    during = (rec.gaze_t >= cal[0]) & (rec.gaze_t < cal[1]) & rec.valid
    xy, z = rec.gaze_xyz[during, :2], rec.gaze_xyz[during, 2]
    assert np.all(np.abs(np.median(xy, axis=0) - (544, 540)) < 100)   # at the centre
    assert np.median(z[-200:]) > np.median(z[:200]) + 1           # walking backwards


def test_no_object_periods_include_object_like_fixations(paper):
    kinds = np.concatenate([s.episodes['kind'] for s in paper])
    for name in ('walk', 'scan', 'unlabelled'):
        assert (kinds == KINDS.index(name)).sum() > 50


def test_subjects_differ(paper):
    by_subject = {}
    for sim in paper:
        rec = sim.recording
        found = ivt(rec.gaze_t, rec.gaze_xyz[:, :2])   # from the gaze alone
        by_subject.setdefault(rec.subject, []).append(found.fixation_s)
    groups = [np.concatenate(v) for v in by_subject.values()]
    assert len(groups) == 5
    assert stats.kruskal(*groups).pvalue < 1e-6
    medians = [np.median(g) for g in groups]
    assert max(medians) / min(medians) > 1.15
    offsets = [subject_profile(f's{k}').offset_px for k in range(5)]
    assert len({tuple(np.round(o)) for o in offsets}) == 5


def test_ivt_on_a_known_signal():
    t = np.arange(400, dtype=np.int64) * 5_000_000
    xy = np.zeros((400, 2))
    xy[200:] = (13.2 * 10, 0)                  # a 10 degree jump after 1 s
    xy[205:210] = np.nan
    events = ivt(t, xy, px_per_deg=13.2)
    assert len(events.fixation_s) == 2 and events.fixation_s[0] == pytest.approx(0.99, 0.02)
    assert len(events.saccade_deg) == 0        # the jump touches the gap: not a saccade
    events = ivt(t, np.where(np.isnan(xy), xy[210], xy), px_per_deg=13.2)
    assert events.saccade_deg == pytest.approx([10.0])


def test_simulate_writes_native_layout(tmp_path):
    sim = simulate('one', 's2', 9, minutes=0.2)
    target = write_recording(sim.recording, tmp_path)
    header = (target / 'gaze.csv').read_text().splitlines()[0]
    assert header == 'timestamp_ns,x,y,z'
    assert sim.recording.meta['source'] == 'simulated'
    assert len(sim.saccades) and len(sim.fixations) > len(sim.saccades) - 2


@pytest.mark.skipif(not REAL.is_dir(), reason='real Pupil Invisible export not available')
def test_compare_table_and_figure(tmp_path):
    figure = tmp_path / 'fig.png'
    table = compare(REAL, seed=0, recordings=1, minutes=0.5, figure=figure)
    for row in ('fixation duration', 'saccade amplitude', 'blink', 'speed', 'interval'):
        assert row in table
    assert '(n=17)' in table                   # the export's 17 fixations
    assert figure.stat().st_size > 10_000 and figure.read_bytes()[:4] == b'\x89PNG'


def test_simulate_removes_its_stale_temporaries_and_keeps_others(tmp_path, caplog):
    stale = tmp_path / '.ds.k1ll3d.sim.tmp'            # a SIGKILLed simulate of the same --out
    (stale / 'rec00').mkdir(parents=True)
    foreign = tmp_path / '.other.k1ll3d.sim.tmp'       # another --out's: not ours to remove
    foreign.mkdir()
    with caplog.at_level('WARNING'):
        simulate_dataset(tmp_path / 'ds', recordings=1, minutes=0.2, progress=False)
    assert not stale.exists() and foreign.exists()
    assert f'warning: removed {stale}' in caplog.text
    assert sorted(p.name for p in tmp_path.iterdir()) == ['.other.k1ll3d.sim.tmp', 'ds']


def test_force_replaces_only_simulated_recordings(tmp_path):
    out = tmp_path / 'ds'
    rec = simulate_recordings(1, 0.2, seed=4)[0]
    write_recording(rec, out)
    real = simulate_recordings(1, 0.2, seed=5)[0]
    write_recording(type(real)(**{**real.__dict__, 'recording_id': 'mine',
                                  'meta': {'source': 'pupil_cloud'}}), out)
    with pytest.raises(SimulationError, match=r"holds 'mine' \(a recording that was not "
                                              r'simulated\)'):
        simulate_dataset(out, recordings=1, minutes=0.2, force=True, progress=False)
    assert sorted(p.name for p in out.iterdir()) == ['mine', 'rec00']


def test_compare_default_real_is_the_shipped_example(capsys):
    assert REAL.is_dir() and (REAL / 'LICENSE').is_file()
    assert cli.main(['simulate-compare', '--recordings', '1', '--minutes', '0.5']) == 0
    assert 'Real: 16.9 s, 3385 samples' in capsys.readouterr().out
