"""Tests of the native layout, its atomic writer, and the importers (on a real export)."""

import json
import os
from pathlib import Path
import shutil

from gaze_object_detector.core.errors import RecordingError
from gaze_object_detector.data.importers.box_csv import read_box_annotations, with_boxes
from gaze_object_detector.data.importers.pupil_cloud import import_pupil_cloud
from gaze_object_detector.data.importers.pupil_core import import_pupil_core
from gaze_object_detector.data.recording import (list_recordings, read_dataset, read_recording,
                                                 Recording, write_recording)
import numpy as np
import pytest

REAL = Path(__file__).resolve().parent / 'data' / 'pupil_invisible_example'


def make_recording(rid='rec_a', n=500):
    rng = np.random.default_rng(0)
    t = 1_000_000_000 + np.arange(n, dtype=np.int64) * 5_000_000
    xyz = np.column_stack([rng.uniform(0, 1088, n), rng.uniform(0, 1080, n),
                           rng.uniform(0.5, 5, n)])
    xyz[10:20] = np.nan
    xyz[30, 2] = np.nan
    frames = t[0] + np.arange(0, n * 5_000_000, 33_333_333, dtype=np.int64)
    box_t = frames[5:15]
    boxes = np.tile([100.5, 200.25, 300.125, 400.0], (10, 1)) + np.arange(10)[:, None]
    return Recording(rid, 1088, 1080, 'subj1', t, xyz, frames, box_t, boxes,
                     tuple(f'cup {i}' for i in range(10)), meta={'note': 'x'})


def test_write_read_round_trip_is_exact(tmp_path):
    rec = make_recording()
    folder = write_recording(rec, tmp_path / 'ds')
    assert folder == tmp_path / 'ds' / 'rec_a'
    names = sorted(p.name for p in folder.iterdir())
    assert names == ['boxes.csv', 'gaze.csv', 'recording.json']
    back = read_recording(folder)
    assert np.array_equal(back.gaze_t, rec.gaze_t)
    assert np.array_equal(back.gaze_xyz, rec.gaze_xyz, equal_nan=True)
    assert np.array_equal(back.frame_t, rec.frame_t)
    assert np.array_equal(back.box_t, rec.box_t) and np.array_equal(back.boxes, rec.boxes)
    assert back.box_labels == rec.box_labels and back.subject == 'subj1'
    assert back.meta['note'] == 'x'
    assert [r.recording_id for r in read_dataset(tmp_path / 'ds')] == ['rec_a']


def test_write_refuses_to_overwrite_and_replaces_with_overwrite(tmp_path):
    rec = make_recording()
    write_recording(rec, tmp_path)
    with pytest.raises(RecordingError, match='already exists'):
        write_recording(rec, tmp_path)
    write_recording(with_boxes(rec, rec.box_t[:2], rec.boxes[:2], rec.box_labels[:2]),
                    tmp_path, overwrite=True)
    assert len(read_recording(tmp_path / 'rec_a').box_t) == 2
    assert [p.name for p in tmp_path.iterdir()] == ['rec_a']


def test_interrupted_write_leaves_nothing(tmp_path):
    class Exploding(np.ndarray):

        def tolist(self):
            raise KeyboardInterrupt

    rec = make_recording()
    object.__setattr__(rec, 'gaze_xyz', rec.gaze_xyz.view(Exploding))
    with pytest.raises(KeyboardInterrupt):
        write_recording(rec, tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_scene_rate_generates_frames(tmp_path):
    write_recording(make_recording(), tmp_path)
    meta_path = tmp_path / 'rec_a' / 'recording.json'
    meta = json.loads(meta_path.read_text())
    del meta['scene_frames_ns']
    meta['scene_rate_hz'] = 30
    meta_path.write_text(json.dumps(meta))
    # the boxes were stamped with the listed frames, which the 30 Hz rate does not hit
    with pytest.raises(RecordingError, match='10 of 10 boxes are at times with no scene frame'):
        read_recording(tmp_path / 'rec_a')
    (tmp_path / 'rec_a' / 'boxes.csv').unlink()
    rec = read_recording(tmp_path / 'rec_a')
    assert np.allclose(np.diff(rec.frame_t), 1e9 / 30, atol=1)


def _corrupt(tmp_path, name, old, new):
    write_recording(make_recording(), tmp_path)
    path = tmp_path / 'rec_a' / name
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize('name, old, new, match', [
    ('gaze.csv', 'timestamp_ns,x,y,z', 'time,x,y,z', r'gaze.csv:1: missing column\(s\)'),
    ('gaze.csv', '1000000000,', 'abc,', r"gaze.csv:2: column 'timestamp_ns'"),
    ('gaze.csv', '1005000000,', '1005000000,north,',
     r"gaze.csv:3: 5 fields, more than the header's 4"),
    ('gaze.csv', '1005000000,', '1005000000,north', r"gaze.csv:3: column 'x': 'north"),
    ('gaze.csv', '1010000000,', '900000000,', r'gaze.csv:4: timestamp_ns goes backwards'),
    ('boxes.csv', ',100.5,', ',1000.5,', r'boxes.csv:2: box .* has x2 < x1'),
    ('boxes.csv', ',200.25,', ',900.25,', r'boxes.csv:2: box .* has x2 < x1 or y2 < y1'),
    ('boxes.csv', ',200.25,', ',,', r'boxes.csv:2: box .* has a missing'),
    ('recording.json', '"width": 1088', '"width": "wide"',
     r"'width' must be an integer in \[1, 65536\]"),
    ('recording.json', '{', '[', r'recording.json:2: invalid JSON'),
])
def test_bad_input_names_file_line_and_problem(tmp_path, name, old, new, match):
    path = _corrupt(tmp_path, name, old, new)
    with pytest.raises(RecordingError, match=match) as info:
        read_recording(path.parent)
    assert str(path) in str(info.value)


def test_missing_folder_and_files(tmp_path):
    with pytest.raises(RecordingError, match='dataset folder not found'):
        list_recordings(tmp_path / 'nope')
    with pytest.raises(RecordingError, match='no recordings'):
        list_recordings(tmp_path)
    write_recording(make_recording(), tmp_path)
    (tmp_path / 'rec_a' / 'gaze.csv').unlink()
    with pytest.raises(RecordingError, match=r'gaze.csv: file not found'):
        read_recording(tmp_path / 'rec_a')
    with pytest.raises(RecordingError, match=r"no recording\(s\) \['zzz'\]"):
        read_dataset(tmp_path, ['zzz'])


def test_nan_rows_are_invalid_samples_not_errors(tmp_path):
    rec = make_recording()
    write_recording(rec, tmp_path)
    text = (tmp_path / 'rec_a' / 'gaze.csv').read_text().splitlines()
    assert text[11].endswith(',,,')          # sample 10 is NaN: written as empty fields
    text[40] = text[40].split(',')[0] + ',nan,nan,'
    (tmp_path / 'rec_a' / 'gaze.csv').write_text('\n'.join(text) + '\n')
    back = read_recording(tmp_path / 'rec_a')
    assert not back.valid[39] and not back.valid[10] and back.valid.sum() == 500 - 11


def test_bad_recording_id_rejected():
    rec = make_recording()
    with pytest.raises(RecordingError, match='invalid recording id'):
        Recording('../evil', 10, 10, 's', rec.gaze_t, rec.gaze_xyz, rec.frame_t,
                  rec.box_t, rec.boxes, rec.box_labels)


@pytest.mark.skipif(not REAL.is_dir(), reason='real Pupil Invisible export not present')
def test_import_real_pupil_invisible_export(tmp_path):
    rec = import_pupil_cloud(REAL)
    gaze_rows = sum(1 for _ in (REAL / 'gaze.csv').open()) - 1
    frame_rows = sum(1 for _ in (REAL / 'world_timestamps.csv').open()) - 1
    assert len(rec.gaze_t) == gaze_rows == 3385 and len(rec.frame_t) == frame_rows == 516
    assert (rec.width, rec.height) == (1088, 1080)
    assert rec.subject == 'mn' and rec.recording_id.startswith('b2345e8e')
    assert rec.gaze_t[0] == 1685088813175076015
    assert rec.gaze_xyz[0, :2].tolist() == [629.146, 647.936]
    assert np.isnan(rec.gaze_xyz[:, 2]).all()          # Pupil Invisible gives no depth
    rate = (len(rec.gaze_t) - 1) / rec.duration_s
    assert 190 < rate < 210
    back = read_recording(write_recording(rec, tmp_path))
    assert np.array_equal(back.gaze_xyz, rec.gaze_xyz, equal_nan=True)


@pytest.mark.skipif(not REAL.is_dir(), reason='real Pupil Invisible export not present')
def test_import_real_export_errors_name_file_and_line(tmp_path):
    export = tmp_path / 'export'
    shutil.copytree(REAL, export)
    lines = (export / 'gaze.csv').read_text().splitlines()
    cols = lines[5].split(',')
    cols[3] = 'oops'
    lines[5] = ','.join(cols)
    (export / 'gaze.csv').write_text('\n'.join(lines) + '\n')
    with pytest.raises(RecordingError, match=r"gaze.csv:6: column 'gaze x \[px\]': 'oops'"):
        import_pupil_cloud(export)
    (export / 'world_timestamps.csv').unlink()
    shutil.copy(REAL / 'gaze.csv', export / 'gaze.csv')
    with pytest.raises(RecordingError, match='world_timestamps.csv: file not found'):
        import_pupil_cloud(export)


def test_import_pupil_core(tmp_path):
    path = tmp_path / 'exports' / 'gaze_positions.csv'
    path.parent.mkdir()
    path.write_text('gaze_timestamp,world_index,confidence,norm_pos_x,norm_pos_y,'
                    'gaze_point_3d_z\n'
                    '10.000,0,0.99,0.25,0.75,1500\n'
                    '10.005,0,0.30,0.50,0.50,1500\n'
                    '10.010,0,0.95,1.00,0.00,\n')
    rec = import_pupil_core(path, (1000, 800))
    assert rec.gaze_t.tolist() == [10_000_000_000, 10_005_000_000, 10_010_000_000]
    assert rec.gaze_xyz[0].tolist() == [250.0, 200.0, 1.5]   # origin flipped to top-left
    assert np.isnan(rec.gaze_xyz[1, :2]).all()                 # low confidence -> invalid
    assert rec.gaze_xyz[2, :2].tolist() == [1000.0, 800.0] and np.isnan(rec.gaze_xyz[2, 2])
    path.write_text('gaze_timestamp,norm_pos_x,norm_pos_y\n2.0,0.1,0.1\n1.0,0.1,0.1\n')
    with pytest.raises(RecordingError, match=r'gaze_positions.csv:3: gaze_timestamp goes back'):
        import_pupil_core(path, (1000, 800))


def test_box_annotations_darklabel_and_time_columns(tmp_path):
    frames = np.arange(10, dtype=np.int64) * 33_333_333
    path = tmp_path / 'boxes.csv'
    path.write_text('frame,label,id,x1,y1,x2,y2\n3,cup,0,10,20,30,40\n1,mug,1,1,2,3,4\n'
                    '3,cup,2,50,50,60,60\n')
    t, boxes, labels = read_box_annotations(path, frames)
    assert t.tolist() == [frames[1], frames[3]] and labels == ('mug', 'cup')
    assert boxes.tolist() == [[1, 2, 3, 4], [10, 20, 30, 40]]
    path.write_text('t,x,y,w,h\n5,10,10,5,5\n')
    t, boxes, labels = read_box_annotations(path, frames, frame_col=None, time_col='t',
                                            coords=('x', 'y', 'w', 'h'), label_col=None,
                                            xywh=True)
    assert t.tolist() == [0] and boxes.tolist() == [[10, 10, 15, 15]] and labels == ('',)
    path.write_text('frame,label,id,x1,y1,x2,y2\n12,cup,0,10,20,30,40\n')
    with pytest.raises(RecordingError, match=r'boxes.csv:2: frame 12 is out of range'):
        read_box_annotations(path, frames)
    path.write_text('frame,label,id,x1,y1,x2,y2\n2,cup,0,10,20,5,40\n')
    with pytest.raises(RecordingError, match=r'boxes.csv:2: box .* has x2 < x1'):
        read_box_annotations(path, frames)


# ---------------------------------------------------------------------------- hardening
# (issue 10 items 4, 6, 11, 12): each case was a traceback, a silent skip or a wrong message.


def _written(tmp_path):
    write_recording(make_recording(), tmp_path)
    return tmp_path / 'rec_a'


def test_folder_without_recording_json_is_named(tmp_path):
    _written(tmp_path)
    (tmp_path / '.rec_b.x.rec.tmp').mkdir()               # hidden: a writer's temporary
    assert list_recordings(tmp_path) == ['rec_a']
    lost = tmp_path / 'rec_c'
    lost.mkdir()
    shutil.copy(tmp_path / 'rec_a' / 'gaze.csv', lost / 'gaze.csv')
    with pytest.raises(RecordingError, match=r'rec_c: has gaze.csv but no recording.json'):
        list_recordings(tmp_path)
    (lost / 'gaze.csv').unlink()
    with pytest.raises(RecordingError, match=r'rec_c: holds no recording.json'):
        read_dataset(tmp_path)


def _huge_field(folder):
    text = (folder / 'gaze.csv').read_text().splitlines()
    text[3] = text[3] + 'x' * 200_000
    (folder / 'gaze.csv').write_text('\n'.join(text) + '\n')


def _latin1(folder):
    head, first, rest = (folder / 'boxes.csv').read_bytes().split(b'\n', 2)
    (folder / 'boxes.csv').write_bytes(b'\n'.join([head, first + b'caf\xe9', rest]))


def _line(folder, name, k, new):
    lines = (folder / name).read_text().splitlines()
    lines[k] = new(lines[k])
    (folder / name).write_text('\n'.join(lines) + '\n')


def _rate(**kw):
    def edit(folder):
        path = folder / 'recording.json'
        meta = json.loads(path.read_text())
        del meta['scene_frames_ns']
        (folder / 'boxes.csv').write_text('timestamp_ns,x1,y1,x2,y2,label\n')
        meta.update(kw)
        text = json.dumps(meta).replace('"INF"', 'Infinity')
        path.write_text(text)
    return edit


def _first_time(value):
    return lambda f: _line(f, 'gaze.csv', 1, lambda s: value + s[s.index(','):])


@pytest.mark.parametrize('corrupt, match', [
    (_huge_field, r'gaze.csv:4: bad CSV: field larger than field limit'),
    (_latin1, r'boxes.csv:2: not UTF-8 text \(byte 0xe9'),
    (_first_time(str(2**63)), r"gaze.csv:2: column 'timestamp_ns': timestamp 9223372036854775808"
                              r' is outside \[0, 2\*\*62\)'),
    (_first_time('1e308'), r"gaze.csv:2: column 'timestamp_ns': timestamp 1e308 is outside"),
    (_rate(scene_rate_hz='INF'), r'recording.json: invalid JSON: Infinity is not standard JSON'),
    (_rate(scene_rate_hz=30, scene_start_ns='soon'), r'scene_start_ns must be an integer'),
    (lambda f: (f / 'recording.json').write_text('[' * 100_000 + ']' * 100_000),
     r'recording.json: invalid JSON: nested deeper than 64 levels'),
    (lambda f: (_rate(scene_rate_hz=30, scene_start_ns=0)(f), (f / 'gaze.csv').write_text(
        'timestamp_ns,x,y,z\n1600000000000000000,1,1,\n1600000000005000000,1,1,\n')),
     r'implies 48000000\d+ scene frames; at most 10000000 are allowed'),
    (_rate(scene_rate_hz=1e-300), r'"scene_rate_hz" \(a number in \[0.01, 10000\]\), got 1e-300'),
    (lambda f: _line(f, 'boxes.csv', 1, lambda s: s.replace('100.5', '-1e308')),
     r'boxes.csv:2: box .* has a coordinate outside x in \[-1088, 2176\]'),
    (lambda f: _line(f, 'boxes.csv', 1, lambda s: s.replace('300.125', '90000')),
     r'boxes.csv:2: box .* has a coordinate outside'),
    (lambda f: _line(f, 'gaze.csv', 2, lambda s: s.rsplit(',', 1)[0]),
     r"gaze.csv:3: 3 fields, fewer than the header's 4"),
    (lambda f: _line(f, 'gaze.csv', 2, lambda s: '1000000000' + s[s.index(','):]),
     r'gaze.csv:3: timestamp_ns 1000000000 repeats the previous row \(1 row\(s\) repeat'),
    (lambda f: (f / 'gaze.csv').write_text('timestamp_ns,x,y,z\n' + '5,1,1,1\n' * 9),
     r'gaze.csv:3: .*all 9 rows have the same timestamp'),
    (lambda f: _line(f, 'boxes.csv', 1, lambda s: '1000000001' + s[s.index(','):]),
     r'1 of 10 boxes are at times with no scene frame'),
    (lambda f: (f / 'gaze.csv').write_text('timestamp_ns,x,y,z\n5,1,1,1\n'),
     r'gaze.csv: 1 gaze sample\(s\); a recording needs at least 2'),
])
def test_corrupt_native_files_give_one_recording_error(tmp_path, corrupt, match):
    folder = _written(tmp_path)
    corrupt(folder)
    with pytest.raises(RecordingError, match=match):
        read_recording(folder)


@pytest.mark.parametrize('make, what', [
    (lambda p: os.mkfifo(p), r'is a FIFO \(named pipe\), not a file'),
    (lambda p: p.mkdir(), r'is a folder, not a file'),
    (lambda p: (p.symlink_to(p.parent / 'loop2'), (p.parent / 'loop2').symlink_to(p)),
     r'symbolic link loop, not a file'),
    (lambda p: p.symlink_to(p.parent / 'gone'), r'broken symbolic link'),
])
def test_gaze_csv_that_is_not_a_file_says_what_it_is(tmp_path, make, what):
    folder = _written(tmp_path)
    (folder / 'gaze.csv').unlink()
    make(folder / 'gaze.csv')
    with pytest.raises(RecordingError, match=r'gaze.csv: ' + what):
        read_recording(folder)


def test_write_recording_removes_its_stale_temporaries(tmp_path, caplog):
    stale = tmp_path / '.rec_a.k1ll3d.rec.tmp'
    stale.mkdir(parents=True)
    (stale / 'gaze.csv').write_text('half')
    other = tmp_path / '.rec_b.k1ll3d.rec.tmp'                  # another recording's: kept
    other.mkdir()
    with caplog.at_level('WARNING'):
        write_recording(make_recording(), tmp_path)
    assert not stale.exists() and other.exists()
    assert f'warning: removed {stale}, left by an interrupted earlier run' in caplog.text
    assert sorted(p.name for p in tmp_path.iterdir()) == ['.rec_b.k1ll3d.rec.tmp', 'rec_a']


def test_written_boxes_must_lie_near_the_image(tmp_path):
    rec = make_recording()
    with pytest.raises(RecordingError, match=r'box 0: box \[5000.0, .* has a coordinate outside'):
        with_boxes(rec, rec.box_t[:1], np.array([[5000.0, 0, 6000, 10]]), ('x',))
