"""Tests of the annotation importers on files written per the documented columns.

No real surface, Marker Mapper, Face Mapper or MOT export was available: every enrichment and
track file here is written by the test from Pupil Labs' (and MOT's) column descriptions. The
Pupil Cloud timeseries used under the Marker/Face Mapper files is the real example export.
"""

import argparse
import csv
from pathlib import Path

from gaze_object_detector.core.errors import RecordingError
from gaze_object_detector.data.importers import box_tracks, IMPORTERS
from gaze_object_detector.data.importers import pupil_cloud_face_mapper as face_mapper
from gaze_object_detector.data.importers import pupil_cloud_marker_mapper as marker_mapper
from gaze_object_detector.data.importers import pupil_player_surface as surface
from gaze_object_detector.data.importers.pupil_cloud import import_pupil_cloud
from gaze_object_detector.data.recording import Recording, write_recording
import numpy as np
import pytest

REAL = Path(__file__).resolve().parent / 'data' / 'pupil_invisible_example'
REAL_ID = 'b2345e8e-d5d9-49fe-a6bc-2a04432a24e5'
W, H = 1280, 720
FRAMES = 30


def iou(a, b):
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union


def homography(src, dst):
    """Solve the direct linear transform: the 3x3 matrix mapping 4 src onto 4 dst points."""
    rows, rhs = [], []
    for (u, v), (x, y) in zip(src, dst):
        rows.append([u, v, 1, 0, 0, 0, -u * x, -v * x])
        rows.append([0, 0, 0, u, v, 1, -u * y, -v * y])
        rhs += [x, y]
    h = np.linalg.solve(np.array(rows, float), np.array(rhs, float))
    return np.append(h, 1.0).reshape(3, 3)


def quad_homography(box, rng):
    """Build a perspective homography whose unit-square image has ``box`` as bounding box.

    One quad corner lies on each side of the box; surface (0, 0) is the bottom-left corner
    (Pupil's surface coordinates), image y points down.
    """
    x1, y1, x2, y2 = box
    a, b, c, d = rng.uniform(0.05, 0.3, 4)
    tl = (x1 + a * (x2 - x1), y1)
    tr = (x2, y1 + b * (y2 - y1))
    br = (x2 - c * (x2 - x1), y2)
    bl = (x1, y2 - d * (y2 - y1))
    return homography([(0, 0), (1, 0), (1, 1), (0, 1)], [bl, br, tr, tl])


def apply(h, u, v):
    x, y, w = h @ np.array([u, v, 1.0])
    return x / w, y / w


def matrix_text(m):
    return str(np.asarray(m))   # numpy's bracketed text, with line breaks, as Pupil writes it


def write_csv(path, header, rows):
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open('w', newline='', encoding='utf-8') as out:
        writer = csv.writer(out)
        if header is not None:
            writer.writerow(header)
        writer.writerows(rows)


class PlayerExport:
    """A synthetic Pupil Player export: frames, gaze per frame, surfaces with homographies.

    The export starts at the recording's frame 100: ``world_index`` counts from the
    recording's first frame, so it is 100 more than the row of ``world_timestamps.csv``.
    """

    def __init__(self, root):
        self.dir = root / 'rec_2026' / 'exports' / '000'
        self.times = [100.0 + i / 30.0 for i in range(FRAMES)]
        self.gaze = {i: [] for i in range(FRAMES)}    # frame -> [(x_px, y_px, confidence)]
        self.surfaces = {}                            # name -> {frame: homography}

    def write(self):
        write_csv(self.dir / 'world_timestamps.csv', ['# timestamps [seconds]', 'pts'],
                  [[f'{t:f}', i * 512] for i, t in enumerate(self.times)])  # Pupil: %f
        rows = []
        for i, samples in self.gaze.items():
            for k, (x, y, conf) in enumerate(samples):
                rows.append([repr(self.times[i] + 0.004 * (k + 1)), i, conf, x / W, 1 - y / H])
        write_csv(self.dir / 'gaze_positions.csv',
                  ['gaze_timestamp', 'world_index', 'confidence', 'norm_pos_x', 'norm_pos_y'],
                  rows)
        for name, frames in self.surfaces.items():
            self._write_surface(name, frames)

    def _write_surface(self, name, frames):
        positions, on_surface = [], []
        for i in sorted(frames):
            m = frames[i]
            inv = np.linalg.inv(m)
            positions.append([i + 100, repr(self.times[i]), matrix_text(inv), matrix_text(m), 4,
                              matrix_text(inv), matrix_text(m)])
            for k, (x, y, conf) in enumerate(self.gaze[i]):
                u, v = apply(inv, x, y)
                on = 0 <= u <= 1 and 0 <= v <= 1
                on_surface.append([repr(self.times[i]), i + 100,
                                   repr(self.times[i] + 0.004 * (k + 1)),
                                   u, v, u * 2, v * 2, on, conf])
        write_csv(self.dir / 'surfaces' / f'surf_positions_{name}.csv',
                  ['world_index', 'world_timestamp', 'img_to_surf_trans', 'surf_to_img_trans',
                   'num_detected_markers', 'dist_img_to_surf_trans', 'surf_to_dist_img_trans'],
                  positions)
        write_csv(self.dir / 'surfaces' / f'gaze_positions_on_surface_{name}.csv',
                  ['world_timestamp', 'world_index', 'gaze_timestamp', 'x_norm', 'y_norm',
                   'x_scaled', 'y_scaled', 'on_surf', 'confidence'], on_surface)


def make_player_export(tmp_path):
    """Surface A on frames 0-24 (looked at on 0-14), surface B inside A on frames 5-9."""
    rng = np.random.default_rng(3)
    export = PlayerExport(tmp_path)
    expected = {}
    export.surfaces = {'A': {}, 'B': {}}
    for i in range(FRAMES):
        x1, y1 = rng.uniform(50, 500), rng.uniform(50, 300)
        box = (x1, y1, x1 + rng.uniform(200, 600), y1 + rng.uniform(150, 350))
        if i == 12:
            box = (-80.0, 400.0, 300.0, 900.0)   # partly outside the image: clipped
        if i < 25:
            export.surfaces['A'][i] = quad_homography(box, rng)
        cx, cy = apply(export.surfaces['A'].get(i, np.eye(3)), 0.5, 0.5)
        if 5 <= i <= 9:    # B: a small surface around A's centre, looked at with A
            small = (cx - 30, cy - 20, cx + 30, cy + 20)
            export.surfaces['B'][i] = quad_homography(small, rng)
            expected[i] = (small, 'B')
        elif i < 15:
            expected[i] = ((max(box[0], 0), max(box[1], 0), min(box[2], W), min(box[3], H)),
                           'A')
        if i < 15:
            export.gaze[i] = [(cx, cy, 0.95), (cx + 2, cy - 1, 0.9), (cx - 1, cy + 2, 0.99)]
        else:
            export.gaze[i] = [(5.0, 5.0, 0.95), (6.0, 5.0, 0.95)]
    export.gaze[3] += [(2.0, 2.0, 0.1)] * 4     # low confidence, off surface: not counted
    half = apply(export.surfaces['A'][20], 0.5, 0.5)
    export.gaze[20] = [(*half, 0.95), (5.0, 5.0, 0.95)]   # half on the surface: not looked at
    export.write()
    return export, expected


def test_the_table_lists_the_four_formats():  # and each adds its options to a parser
    for name in ('pupil-player-surface', 'pupil-cloud-marker-mapper',
                 'pupil-cloud-face-mapper', 'box-tracks'):
        module = IMPORTERS[name]
        assert module.FORMAT == name and module.SUMMARY
        parser = argparse.ArgumentParser()
        module.add_arguments(parser)


def test_surface_export_round_trips_box_for_box(tmp_path):
    export, expected = make_player_export(tmp_path)
    parser = argparse.ArgumentParser()
    surface.add_arguments(parser)
    options = vars(parser.parse_args(['--surface', 'A', '--surface', 'B',
                                      '--resolution', str(W), str(H)]))
    result = surface.load(export.dir, options)
    (rec,) = result.recordings
    assert rec.recording_id == 'rec_2026' and (rec.width, rec.height) == (W, H)
    frame_ns = [int(round(float(f'{t:f}') * 1e9)) for t in export.times]
    assert rec.frame_t.tolist() == frame_ns
    assert rec.box_t.tolist() == [frame_ns[i] for i in sorted(expected)]
    for t, box, label in zip(rec.box_t.tolist(), rec.boxes.tolist(), rec.box_labels):
        want, want_label = expected[frame_ns.index(t)]
        assert label == want_label
        assert iou(box, want) >= 0.99, (t, box, want)
    assert rec.boxes[rec.box_t.tolist().index(frame_ns[12])].tolist() == \
        pytest.approx([0.0, 400.0, 300.0, float(H)])
    assert '5 frames looked at on several surfaces' in ' | '.join(result.dropped)
    low = [line for line in result.dropped if 'below confidence' in line]
    assert low == ['4 rows of gaze_positions_on_surface_A.csv below confidence 0.6: not '
                   'counted in the looked-at vote']
    assert len(rec.gaze_t) == sum(len(g) for g in export.gaze.values())
    assert np.count_nonzero(~rec.valid) == 4     # the low-confidence samples: kept, invalid


def test_surface_needs_a_resolution_and_names_the_option(tmp_path):
    export, _ = make_player_export(tmp_path)
    with pytest.raises(RecordingError, match=r'give --resolution W H'):
        surface.load(export.dir, {'surface': ['A']})
    intrinsics = export.dir.parent.parent / 'world.intrinsics'
    try:
        import msgpack
    except ImportError:
        intrinsics.write_bytes(b'\x81')
        result = surface.load(export.dir, {'surface': ['A'], 'resolution': [W, H]})
        assert any('msgpack package is not installed' in line for line in result.dropped)
    else:
        intrinsics.write_bytes(msgpack.packb(
            {'version': 1, f'({W}, {H})': {'resolution': [W, H]}}))
        result = surface.load(export.dir, {'surface': ['A']})
        assert (result.recordings[0].width, result.recordings[0].height) == (W, H)


def test_surface_bad_files_name_file_line_and_problem(tmp_path):
    export, _ = make_player_export(tmp_path)
    positions = export.dir / 'surfaces' / 'surf_positions_A.csv'
    text = positions.read_text(encoding='utf-8')
    bad = text.replace(matrix_text(export.surfaces['A'][0]), '[[1 2 3] [4 5 6]]', 2)
    positions.write_text(bad, encoding='utf-8')
    with pytest.raises(RecordingError,
                       match=r'surf_positions_A.csv:2: column '
                             r'surf_to_dist_img_trans: expected a 3x3 matrix'):
        surface.load(export.dir, {'surface': ['A'], 'resolution': [W, H]})
    positions.write_text(text, encoding='utf-8')
    on_surface = export.dir / 'surfaces' / 'gaze_positions_on_surface_A.csv'
    lines = on_surface.read_text(encoding='utf-8').splitlines()
    lines[3] = lines[3].replace('True', 'maybe')
    on_surface.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    with pytest.raises(RecordingError, match=r'gaze_positions_on_surface_A.csv:4: column '
                                             r"'on_surf': 'maybe' is not a boolean"):
        surface.load(export.dir, {'surface': ['A'], 'resolution': [W, H]})
    with pytest.raises(RecordingError, match=r'surf_positions_C.csv: file not found'):
        surface.load(export.dir, {'surface': ['C'], 'resolution': [W, H]})


def test_parse_matrix_reads_numpy_text_and_commas():
    m = np.array([[1.5e-3, -2.0, 300.25], [0.0, 1e5, -7.0], [1e-7, 2e-6, 1.0]])
    assert np.array_equal(surface.parse_matrix(str(m), 'x'), m)
    assert np.array_equal(surface.parse_matrix(repr(m.tolist()), 'x'), m)
    with pytest.raises(RecordingError, match=r'here: expected a 3x3 matrix'):
        surface.parse_matrix('[[1, 2, 3], [4, 5, x]]', 'here')


def real_frames():
    rec = import_pupil_cloud(REAL)
    index = np.searchsorted(rec.frame_t, rec.gaze_t, side='right') - 1
    return rec, index


def write_marker_mapper(folder, rec, index, frames_on, corners_of):
    rows = []
    for t, i in zip(rec.gaze_t.tolist(), index.tolist()):
        if 100 <= i < 200:
            rows.append(['sec-1', REAL_ID, t, i in frames_on, 0.5, 0.5, '', ''])
    rows += [['sec-9', 'not-in-timeseries', 5, True, '', '', '', '']] * 3
    write_csv(folder / 'gaze.csv',
              ['section id', 'recording id', 'timestamp [ns]', 'gaze detected on surface',
               'gaze position on surface x [normalized]',
               'gaze position on surface y [normalized]', 'fixation id', 'blink id'], rows)
    positions = []
    for i in range(100, 200):
        corners = corners_of(i)
        positions.append(['sec-1', int(rec.frame_t[i]), '1;2;3',
                          *(['', '', '', '', '', '', '', ''] if corners is None else corners)])
    write_csv(folder / 'surface_positions.csv',
              ['section id', 'timestamp [ns]', 'detected markers', 'tl x [px]', 'tl y [px]',
               'tr x [px]', 'tr y [px]', 'br x [px]', 'br y [px]', 'bl x [px]', 'bl y [px]'],
              positions)


def test_marker_mapper_boxes_from_corners_on_the_real_timeseries(tmp_path):
    rec, index = real_frames()
    frames_on = set(range(110, 150)) | {190}

    def corners_of(i):
        if i == 120:
            return None                      # not localized: a looked-at frame without box
        dx = i - 100
        return [200 + dx, 100, 700 + dx, 120, 720 + dx, 600, 180 + dx, 580]

    write_marker_mapper(tmp_path / 'mm', rec, index, frames_on, corners_of)
    result = marker_mapper.load(tmp_path / 'mm', {'timeseries': REAL})
    (out,) = result.recordings
    want_frames = sorted((frames_on - {120}) & set(np.unique(index).tolist()))
    assert out.box_t.tolist() == [int(rec.frame_t[i]) for i in want_frames]
    for t, box in zip(out.box_t.tolist(), out.boxes.tolist()):
        dx = rec.frame_t.tolist().index(t) - 100
        assert box == [180.0 + dx, 100.0, 720.0 + dx, 600.0]
    dropped = ' | '.join(result.dropped)
    assert "3 enrichment samples of recording 'not-in-timeseries'" in dropped
    assert '1 surface position rows with empty corners' in dropped
    assert '1 looked-at frames without a surface position' in dropped
    assert out.frame_t[0] == rec.frame_t[100] and set(out.box_labels) == {'surface'}


def test_marker_mapper_bad_boolean_names_line(tmp_path):
    rec, index = real_frames()
    write_marker_mapper(tmp_path / 'mm', rec, index, set(), lambda i: None)
    path = tmp_path / 'mm' / 'gaze.csv'
    lines = path.read_text(encoding='utf-8').splitlines()
    lines[5] = lines[5].replace('False', 'nope')
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    with pytest.raises(RecordingError, match=r"gaze.csv:6: column 'gaze detected on surface'"):
        marker_mapper.load(tmp_path / 'mm', {'timeseries': REAL})
    with pytest.raises(RecordingError, match=r'needs --timeseries'):
        marker_mapper.load(tmp_path / 'mm', {})


def test_face_mapper_picks_the_face_holding_the_gaze(tmp_path):
    rec, index = real_frames()
    folder = tmp_path / 'fm'
    faces, on_rows, expected = [], [], {}
    for i in range(100, 140):
        mine = index == i
        if not mine.any():
            continue
        gx, gy = np.median(rec.gaze_xyz[mine, 0]), np.median(rec.gaze_xyz[mine, 1])
        face = (gx - 40, gy - 50, gx + 40, gy + 50) if i != 128 else (0, 0, 10, 10)
        faces.append(['s', REAL_ID, int(rec.frame_t[i]), *face, *([1.0] * 10)])
        faces.append(['s', REAL_ID, int(rec.frame_t[i]), 900, 900, 1000, 1050, *([1.0] * 10)])
        for t in rec.gaze_t[mine].tolist():
            on_rows.append(['s', REAL_ID, t, i < 130])
        if i < 130 and i != 128:
            expected[int(rec.frame_t[i])] = (max(face[0], 0), max(face[1], 0),
                                             min(face[2], 1088), min(face[3], 1080))
    landmarks = [f'{p} {a} [px]' for p in ('eye left', 'eye right', 'nose', 'mouth left',
                                           'mouth right') for a in ('x', 'y')]
    write_csv(folder / 'face_positions.csv',
              ['section id', 'recording id', 'timestamp [ns]', 'p1 x [px]', 'p1 y [px]',
               'p2 x [px]', 'p2 y [px]', *landmarks], faces)
    write_csv(folder / 'gaze_on_face.csv',
              ['section id', 'recording id', 'timestamp [ns]', 'gaze on face'], on_rows)
    result = face_mapper.load(folder, {'timeseries': REAL})
    (out,) = result.recordings
    assert out.box_t.tolist() == sorted(expected)
    for t, box in zip(out.box_t.tolist(), out.boxes.tolist()):
        assert box == pytest.approx(list(expected[t]))
    assert set(out.box_labels) == {'face'}
    assert any(line.startswith('1 looked-at frames whose on-face gaze lies in none')
               for line in result.dropped)


def test_face_mapper_empty_corner_is_an_error_with_line(tmp_path):
    folder = tmp_path / 'fm'
    write_csv(folder / 'face_positions.csv',
              ['recording id', 'timestamp [ns]', 'p1 x [px]', 'p1 y [px]', 'p2 x [px]',
               'p2 y [px]'], [[REAL_ID, 1, 1, 2, 3, 4], [REAL_ID, 2, 1, '', 3, 4]])
    write_csv(folder / 'gaze_on_face.csv', ['recording id', 'timestamp [ns]', 'gaze on face'],
              [[REAL_ID, 1, True]])
    with pytest.raises(RecordingError, match=r'face_positions.csv:3: face box has an empty'):
        face_mapper.load(folder, {'timeseries': REAL})


def native_gaze(tmp_path):
    n_frames, per_frame = 20, 5
    frame_t = 1_000_000_000 + np.arange(n_frames, dtype=np.int64) * 50_000_000
    gaze_t = (frame_t[:, None] + np.arange(per_frame) * 10_000_000).ravel()
    xyz = np.zeros((len(gaze_t), 3))
    xyz[:, 0], xyz[:, 1], xyz[:, 2] = 400.0, 300.0, 1.0
    xyz[5 * 7:5 * 8, :2] = np.nan                       # frame 7: no valid gaze
    xyz[5 * 3:5 * 3 + 2, :2] = 5.0                      # frame 3: 2 outliers, median inside
    rec = Recording('native_rec', 800, 600, 'p1', gaze_t, xyz, frame_t, np.zeros(0, np.int64),
                    np.zeros((0, 4)), ())
    return write_recording(rec, tmp_path / 'ds'), frame_t


def test_box_tracks_mot_gaze_in_box_rule(tmp_path):
    folder, frame_t = native_gaze(tmp_path)
    rows = []
    for frame in range(1, 21):      # MOT frames are 1-based
        rows.append([frame, 1, 100, 100, 500, 400, 1, 1, 1.0])     # big box holding the gaze
        rows.append([frame, 2, 380, 280, 40, 40, 1, 1, 1.0])       # small box holding it too
        rows.append([frame, 3, 600, 500, 100, 80, 1, 1, 1.0])      # elsewhere
    rows.append([21, 1, 0, 0, 10, 10, 1, 1, 1.0])                 # past the last frame
    rows.append([5, 2, 0, 0, 10, 10, 0, 1, 1.0])                  # MOT ignore flag
    rows += [[6, 4, 405, 305, 10, 10, 1, 1, 1.0]]                 # gaze 5 px off: margin
    write_csv(tmp_path / 'gt.txt', None, rows)
    result = box_tracks.load(tmp_path / 'gt.txt', {'gaze': folder, 'margin': 10})
    (rec,) = result.recordings
    want = [i for i in range(20) if i != 7]
    assert rec.box_t.tolist() == frame_t[want].tolist()
    labels = dict(zip(rec.box_t.tolist(), rec.box_labels))
    assert labels[int(frame_t[5])] == 'object 4'             # frame 6 (1-based): 10x10 box
    assert labels[int(frame_t[0])] == 'object 2'
    assert rec.boxes[0].tolist() == [380.0, 280.0, 420.0, 320.0]
    dropped = ' | '.join(result.dropped)
    assert '1 track rows at frames outside the 20 scene frames' in dropped
    assert '1 track rows with conf 0' in dropped
    assert '1 annotated frames without a valid gaze sample' in dropped
    assert '19 frames whose median gaze is in several boxes' in dropped
    strict = box_tracks.load(tmp_path / 'gt.txt', {'gaze': folder, 'margin': 0})
    labels = dict(zip(strict.recordings[0].box_t.tolist(), strict.recordings[0].box_labels))
    assert labels[int(frame_t[5])] == 'object 2'             # 5 px off: only with a margin


def test_box_tracks_header_with_corners_and_labels(tmp_path):
    folder, frame_t = native_gaze(tmp_path)
    write_csv(tmp_path / 'tracks.csv', ['frame', 'track_id', 'x1', 'y1', 'x2', 'y2', 'label'],
              [[0, 7, 350, 250, 450, 900, 'mug'], [1, 7, 900, 900, 950, 950, 'mug']])
    result = box_tracks.load(tmp_path / 'tracks.csv',
                             {'gaze': folder, 'frame_base': 0, 'recording_id': 'renamed'})
    (rec,) = result.recordings
    assert rec.recording_id == 'renamed' and rec.box_labels == ('mug',)
    assert rec.box_t.tolist() == [int(frame_t[0])]
    assert rec.boxes.tolist() == [[350.0, 250.0, 450.0, 600.0]]     # clipped to the image


def test_box_tracks_bad_rows_name_file_and_line(tmp_path):
    folder, _ = native_gaze(tmp_path)
    path = tmp_path / 'gt.txt'
    write_csv(path, None, [[1, 1, 10, 10, 5, 5, 1], [2, 1, 10, 10, -5, 5, 1]])
    with pytest.raises(RecordingError, match=r'gt.txt:2: bad box'):
        box_tracks.load(path, {'gaze': folder})
    write_csv(path, None, [[1, 1, 10, 10, 5, 5, 1], [2, 1, 10, 'ten', 5, 5, 1]])
    with pytest.raises(RecordingError, match=r"gt.txt:2: column 'bb_top': 'ten' is not a"):
        box_tracks.load(path, {'gaze': folder})
    write_csv(path, None, [[1, 1, 10]])
    with pytest.raises(RecordingError, match=r"gt.txt:1: 3 fields, fewer than the header's 6"):
        box_tracks.load(path, {'gaze': folder})
    write_csv(path, ['frame', 'who', 'x', 'y'], [[1, 2, 3, 4]])
    with pytest.raises(RecordingError, match=r'gt.txt:1: need columns frame, id'):
        box_tracks.load(path, {'gaze': folder})
    with pytest.raises(RecordingError, match=r'not a gaze recording \(--gaze\)'):
        box_tracks.load(path, {'gaze': tmp_path})


def test_marker_mapper_sections_become_recordings_and_unknown_ids_fail(tmp_path):
    rec, index = real_frames()
    folder = tmp_path / 'mm'
    write_marker_mapper(folder, rec, index, set(range(100, 200)),
                        lambda i: [10, 10, 50, 10, 50, 40, 10, 40])
    path = folder / 'gaze.csv'
    extra = [f'sec-2xyzw,{REAL_ID},{t},True,0.5,0.5,,'
             for t, i in zip(rec.gaze_t.tolist(), index.tolist()) if 300 <= i < 310]
    path.write_text(path.read_text(encoding='utf-8') + '\n'.join(extra) + '\n',
                    encoding='utf-8')
    result = marker_mapper.load(folder, {'timeseries': REAL})
    first, second = result.recordings
    assert first.recording_id == f'{REAL_ID}_sec-1'
    assert second.recording_id == f'{REAL_ID}_sec-2xyz'     # first 8 of the section id
    assert first.frame_t[0] == rec.frame_t[100] and first.frame_t[-1] == rec.frame_t[199]
    assert second.frame_t[0] == rec.frame_t[300] and len(second.box_t) == 0  # no positions
    assert any(line.startswith('10 looked-at frames without a surface position')
               for line in result.dropped)
    write_csv(path, ['recording id', 'timestamp [ns]', 'gaze detected on surface'],
              [['someone-else', 1, True]])
    with pytest.raises(RecordingError, match=r'no samples of a recording in the timeseries '
                                             r"export \(enrichment recording ids \['someone"):
        marker_mapper.load(folder, {'timeseries': REAL})


def test_cloud_enrichment_option_errors_are_one_line(tmp_path, capsys):
    """Bad Face/Marker Mapper inputs at the CLI: one 'error:' line, no traceback, no output."""
    from gaze_object_detector.cli.main import main

    out = tmp_path / 'dataset'
    cases = [
        (['pupil-cloud-face-mapper', str(tmp_path), '--timeseries', str(REAL), '--margin', '-1'],
         "argument --margin: '-1' is not a number in [0, 65536]"),
        (['pupil-cloud-face-mapper', str(tmp_path / 'nope'), '--timeseries', str(REAL)],
         'Face Mapper enrichment folder not found'),
        (['pupil-cloud-marker-mapper', str(tmp_path / 'nope'), '--timeseries', str(REAL)],
         'Marker Mapper enrichment folder not found'),
        (['pupil-cloud-marker-mapper', str(tmp_path), '--timeseries', str(tmp_path / 'none')],
         'timeseries export folder not found (--timeseries)'),
    ]
    for k, (argv, message) in enumerate(cases):
        try:
            rc = main(['import', *argv, '--out', str(out)])
        except SystemExit as usage:   # an option out of range: a usage error
            rc = usage.code
        assert rc == (2 if k == 0 else 1), argv
        err = capsys.readouterr().err
        assert err.startswith('error: ') and message in err and 'Traceback' not in err, err
        assert len(err.strip().splitlines()) == 1 and not out.exists()
