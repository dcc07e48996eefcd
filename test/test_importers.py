"""Tests of the importer table and the ``import`` / ``convert --from`` verbs built from it."""

from pathlib import Path

from gaze_object_detector.cli.main import build_parser, main
from gaze_object_detector.core.errors import RecordingError
from gaze_object_detector.data.importers import IMPORTERS, option_defaults
from gaze_object_detector.data.importers.base import ImportResult
from gaze_object_detector.data.recording import read_recording
import numpy as np
import pytest

REAL = Path(__file__).resolve().parent / 'data' / 'pupil_invisible_example'


def test_every_table_entry_follows_the_protocol():
    assert {'pupil-cloud', 'pupil-core'} <= set(IMPORTERS)
    for name, module in IMPORTERS.items():
        assert module.FORMAT == name and module.SUMMARY
        assert callable(module.add_arguments) and callable(module.load)
        try:
            assert isinstance(option_defaults(module), dict)
        except RecordingError as err:  # a format with a required option names it
            assert f'{name} needs --' in str(err) and 'import' in str(err)


def test_import_and_convert_offer_every_format(capsys):
    parser = build_parser()
    for name in IMPORTERS:
        with pytest.raises(SystemExit):
            parser.parse_args(['import', name, '--help'])
        help_text = ' '.join(capsys.readouterr().out.split())
        assert ' '.join(IMPORTERS[name].SUMMARY.split()) in help_text
    with pytest.raises(SystemExit):
        parser.parse_args(['convert', '--help'])
    choices = '{' + ','.join(['native', *IMPORTERS, 'bag']) + '}'
    assert choices in ' '.join(capsys.readouterr().out.split())


def _core(tmp_path):
    path = tmp_path / 'exp' / 'gaze_positions.csv'
    path.parent.mkdir()
    rows = ''.join(f'{10 + k * 0.005:.3f},{0.99 if k % 4 else 0.1},0.5,0.5,1500\n'
                   for k in range(40))
    path.write_text('gaze_timestamp,confidence,norm_pos_x,norm_pos_y,gaze_point_3d_z\n'
                    + rows + f'{10 + 39 * 0.005:.3f},0.99,0.5,0.5,1500\n')
    return path


def test_import_pupil_core_prints_what_it_dropped(tmp_path, capsys):
    boxes = tmp_path / 'boxes.csv'
    boxes.write_text('frame,label,id,x1,y1,x2,y2\n1,cup,0,10,10,50,50\n1,cup,1,0,0,5,5\n')
    argv = ['import', 'pupil-core', str(_core(tmp_path)), '--out', str(tmp_path / 'ds'),
            '--resolution', '1280', '720', '--min-confidence', '0.5', '--id', 'c1',
            '--subject', 'alice', '--boxes', str(boxes)]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert captured.err.splitlines() == [
        'warning: 10 gaze row(s) below confidence 0.5: kept as invalid samples',
        'warning: 1 gaze row(s) repeating the previous timestamp: dropped (the first is kept)',
        f'warning: 1 further box row(s) on an already boxed frame in {boxes}: dropped (one '
        'looked-at object per frame)']
    rec = read_recording(tmp_path / 'ds' / 'c1')
    assert len(rec.gaze_t) == 40 and rec.subject == 'alice' and rec.boxes.tolist() == [
        [10, 10, 50, 50]]
    assert main(argv) == 1 and 'already exists' in capsys.readouterr().err
    assert main([*argv, '--force']) == 0


def test_import_pupil_core_without_resolution_is_one_error(tmp_path, capsys):
    assert main(['import', 'pupil-core', str(_core(tmp_path)), '--out',
                 str(tmp_path / 'ds')]) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and '--resolution W H' in err
    assert not (tmp_path / 'ds').exists()


def test_box_times_snap_to_the_nearest_frame_or_are_dropped(tmp_path, capsys):
    from gaze_object_detector.data.importers.box_csv import read_box_annotations

    frames = [0, 100, 200]
    path = tmp_path / 'b.csv'
    path.write_text('t,x1,y1,x2,y2\n40,1,1,2,2\n160,1,1,3,3\n900,1,1,4,4\n')
    dropped: list[str] = []
    t, boxes, _ = read_box_annotations(path, frames, frame_col=None, time_col='t',
                                       label_col=None, dropped=dropped)
    assert t.tolist() == [0, 200] and boxes[:, 2].tolist() == [2, 3]
    assert dropped == [f'1 box row(s) in {path} more than half a frame period from any '
                       'scene frame: dropped']


@pytest.mark.skipif(not REAL.is_dir(), reason='example export not in the source tree')
def test_pupil_cloud_load_returns_an_import_result():
    result = IMPORTERS['pupil-cloud'].load(REAL, option_defaults(IMPORTERS['pupil-cloud']))
    assert isinstance(result, ImportResult) and len(result.recordings) == 1
    assert result.recordings[0].width == 1088


def test_convert_from_a_format_with_required_options_is_one_error(tmp_path):
    import argparse
    import types

    from gaze_object_detector.core.errors import RecordingError

    def add_arguments(parser: argparse.ArgumentParser) -> None:
        parser.add_argument('--gaze', required=True)

    fake = types.SimpleNamespace(FORMAT='fake', add_arguments=add_arguments)
    with pytest.raises(RecordingError, match=r'fake needs --gaze, which convert --from cannot'):
        option_defaults(fake)


# ---------------------------------------------------------- one CSV reader for every importer


def _csv(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding='utf-8')
    return path


def test_annotation_tables_follow_the_csv_table_rules(tmp_path):
    """framing.read_table is CsvTable: short rows, inf, FIFOs are errors at their line."""
    import os

    from gaze_object_detector.data.importers import framing

    short = _csv(tmp_path / 'short.csv', 'a,b,c\n1,2,3\n1,2\n')
    with pytest.raises(RecordingError, match=r"short.csv:3: 2 fields, fewer than the header's 3"):
        framing.read_table(short, ['a'])
    table = framing.read_table(_csv(tmp_path / 'inf.csv', 'a,b\n1,inf\n2,\n3,nan\n'), ['a'])
    with pytest.raises(RecordingError, match=r"inf.csv:2: column 'b': 'inf' is not a finite"):
        table.number(table.rows[0], 'b')
    assert np.isnan(table.number(table.rows[1], 'b'))        # empty: missing, not an error
    with pytest.raises(RecordingError, match=r"inf.csv:4: column 'b': 'nan' is not a finite"):
        table.number(table.rows[2], 'b')
    fifo = tmp_path / 'fifo.csv'
    os.mkfifo(fifo)
    with pytest.raises(RecordingError, match=r'fifo.csv: is a FIFO'):
        framing.read_table(fifo, [])


def test_box_tracks_and_compare_real_read_through_the_csv_table(tmp_path):
    from gaze_object_detector.data.importers import box_tracks, framing
    from gaze_object_detector.data.simulate.compare_real import real_events

    gt = _csv(tmp_path / 'gt.txt', '1,1,10,10,5,5,1,1,1\n2,1,10,10,5,5\n')
    with pytest.raises(RecordingError, match=r"gt.txt:2: 6 fields, fewer than the header's 9"):
        box_tracks.read_tracks(gt, 'object', framing.DropCounter())
    gt = _csv(tmp_path / 'gt.txt', 'frame,id,x,y,w,h\n1,1,10,10,inf,5\n')
    with pytest.raises(RecordingError, match=r"gt.txt:2: column 'w': 'inf' is not a finite"):
        box_tracks.read_tracks(gt, 'object', framing.DropCounter())
    export = tmp_path / 'export'
    import shutil

    shutil.copytree(REAL, export)
    fixations = export / 'fixations.csv'
    lines = fixations.read_text(encoding='utf-8').splitlines()
    lines[3] = ','.join(lines[3].split(',')[:3])
    fixations.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    with pytest.raises(RecordingError, match=r'fixations.csv:4: 3 fields, fewer than'):
        real_events(export)
