"""``predict``'s columns and summary, checked against scikit-learn and the flag filter itself."""

from __future__ import annotations

import csv
from pathlib import Path
import re

from gaze_object_detector.cli.main import main
from gaze_object_detector.core.bundle import load_bundle
from gaze_object_detector.core.flag_filter import FlagFilter
from gaze_object_detector.core.labels import labelled_windows, outside_intervals, \
    protocol_intervals
from gaze_object_detector.data.recording import read_dataset
from gaze_object_detector.learning.scoring import predict_recording, summary_lines
from gaze_object_detector.resources import default_bundle_path
import numpy as np
import pytest
from sklearn.metrics import balanced_accuracy_score, roc_auc_score

# The summary prints 3 decimals.
PRINTED = 5e-4 + 1e-9


@pytest.fixture(scope='module')
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp('scoring') / 'ds'
    # New subjects (seed 4242): not the shipped bundle's training data.
    # --depth-model clean: the depth the shipped 3D bundle was trained on.
    assert main(['simulate', '--out', str(out), '--recordings', '2', '--minutes', '1',
                 '--seed', '4242', '--depth-model', 'clean']) == 0
    return out


def _figure(text: str, block: str, pattern: str) -> float:
    part = text.split(block, 1)[1]
    return float(re.search(pattern, part).group(1))


def test_predict_columns_and_summary_against_references(dataset, tmp_path, capsys) -> None:
    bundle_path = default_bundle_path()
    out = tmp_path / 'p.csv'
    assert main(['predict', str(bundle_path), str(dataset), '--out', str(out)]) == 0
    text = capsys.readouterr().out
    with open(out) as fh:
        rows = list(csv.DictReader(fh))
    bundle = load_bundle(bundle_path)
    recs = read_dataset(dataset)
    win = labelled_windows(recs, bundle.config)
    assert len(rows) == len(win)
    col = {k: np.array([float(r[k]) for r in rows]) for k in
           ('score', 'detected', 'true_label', 'true_frame_label', 'flag', 'protocol')}
    assert col['true_frame_label'].tolist() == win.frame_label.tolist()
    inside = np.concatenate([~outside_intervals(w.t_first, w.t_end, protocol_intervals(rec))
                             for rec in recs
                             for w in [labelled_windows([rec], bundle.config)]])
    assert inside.any() and (~inside).any()
    assert col['protocol'].astype(bool).tolist() == inside.tolist()
    # The published flag is the bundle's filter fed one evaluation at a time, as the node does.
    for rid in dict.fromkeys(win.recording.tolist()):
        rows_r = np.flatnonzero(win.recording == rid)
        flt = FlagFilter(**bundle.flag_filter)
        expect = [flt.update(int(win.t_end[i]), bool(col['detected'][i]), col['score'][i],
                             bundle.threshold) for i in rows_r]
        assert col['flag'][rows_r].astype(bool).tolist() == expect
    # The figures printed for the deployment part match scikit-learn on the CSV's columns.
    keep = col['protocol'] == 0
    block = 'outside the calibration/validation phases'
    y, flag = col['true_frame_label'][keep], col['flag'][keep]
    assert abs(_figure(text, block, r'ROC AUC ([0-9.]+)')
               - roc_auc_score(y, col['score'][keep])) <= PRINTED
    assert abs(_figure(text, block, r'published flag: accuracy ([0-9.]+)')
               - (y == flag).mean()) <= PRINTED
    assert abs(_figure(text, block, r'majority baseline ([0-9.]+)')
               - max(y.mean(), 1 - y.mean())) <= PRINTED
    assert abs(_figure(text, block, r'balanced accuracy ([0-9.]+)')
               - balanced_accuracy_score(y, flag)) <= PRINTED
    allw = text.split('all windows', 1)[1]
    assert abs(_figure(allw, 'per window', r'ROC AUC ([0-9.]+)')
               - roc_auc_score(col['true_label'], col['score'])) <= PRINTED


def test_summary_of_one_class_of_no_box_and_of_no_protocol(dataset) -> None:
    bundle = load_bundle(default_bundle_path())
    pred = predict_recording(read_dataset(dataset)[0], bundle)
    no_frame = pred.take((pred.frame_label == 0) & ~pred.protocol)
    assert no_frame.label.any()   # window-label positives remain: the figures are printed
    text = '\n'.join(summary_lines(no_frame))
    assert text.startswith(f'all {len(no_frame)} windows of 1 recording(s):'), text
    assert 'ROC AUC n/a (one class only: AUC undefined)' in text, text
    assert 'recall n/a' in text, text
    none = pred.take((pred.frame_label == 0) & (pred.label == 0))
    (line,) = summary_lines(none)
    assert line.startswith('no annotated box in these 1 recording(s), so nothing to score '
                           f'against: of {len(none)} scene frames the published flag reads '
                           f'"object" in {none.flag.mean():.1%}'), line


def test_predict_names_missing_depth(tmp_path, capsys) -> None:
    """A 3D bundle on a tracker without depth: one error line naming both, no file."""
    from gaze_object_detector.data.importers.pupil_cloud import import_pupil_cloud
    from gaze_object_detector.data.recording import write_recording

    data = tmp_path / 'real'
    write_recording(import_pupil_cloud(Path(__file__).parent / 'data' /
                                       'pupil_invisible_example'), data)
    out = tmp_path / 'p.csv'
    assert main(['predict', str(default_bundle_path()), str(data), '--out', str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.startswith('error: ') and 'Traceback' not in err, err
    assert 'the recordings have no depth (z) but bundle' in err and 'is 3D' in err, err
    assert not out.exists()
