"""``adapt`` where the prior is wrong: the simulated ``sheet`` scenario (docs/simulator.md).

A small bundle trained on simulated walking and tabletop recordings (where reading a sheet
is never an object) is near or below chance on a seated wearer whose one labelled surface
is the sheet being read; ``adapt --weight auto`` with one minute of it recovers on a later,
held-out minute. Real files: simulated datasets, ``train``, ``adapt`` and ``predict``.
"""

import csv

from gaze_object_detector.cli.main import main
from gaze_object_detector.core.bundle import load_bundle
from gaze_object_detector.data.simulate.dataset import simulate_dataset
import numpy as np
from sklearn.metrics import balanced_accuracy_score, roc_auc_score

TRAIN = ['--classifier', 'events_moments', '--regressor', 'moments', '--preset', 'tuned',
         '--window', '100', '--grid', '8', '--dims', '3', '--stride', '3']


def _frame_figures(csv_path):
    with open(csv_path, newline='') as fh:
        rows = list(csv.DictReader(fh))
    truth = np.array([int(r['true_frame_label']) for r in rows])
    score = np.array([float(r['score']) for r in rows])
    flag = np.array([int(r['flag']) for r in rows])
    return roc_auc_score(truth, score), balanced_accuracy_score(truth, flag)


def test_adapt_recovers_where_the_prior_calls_the_object_background(tmp_path, capsys):
    for scenario, seed in (('walk', 3), ('tabletop', 4)):
        simulate_dataset(tmp_path / scenario, recordings=2, minutes=0.5, seed=seed,
                         progress=False, scenario=scenario)
    for name, seed in (('mine', 77), ('later', 78)):
        simulate_dataset(tmp_path / name, recordings=1, minutes=1.0, seed=seed,
                         progress=False, scenario='sheet', protocol=False, object_share=0.6)
    assert main(['train', str(tmp_path / 'walk'), str(tmp_path / 'tabletop'), *TRAIN,
                 '--out', str(tmp_path / 'prior.npz')]) == 0
    assert main(['predict', str(tmp_path / 'prior.npz'), str(tmp_path / 'later'), '--out',
                 str(tmp_path / 'before.csv')]) == 0
    before_auc, _ = _frame_figures(tmp_path / 'before.csv')
    assert before_auc < 0.6                     # near or below chance: the prior is wrong
    capsys.readouterr()
    assert main(['adapt', str(tmp_path / 'prior.npz'), str(tmp_path / 'mine'), '--out',
                 str(tmp_path / 'mine.npz'), '--no-progress']) == 0
    text = capsys.readouterr().out
    assert 'user weight (--weight auto)' in text and '<- chosen' in text
    assert main(['predict', str(tmp_path / 'mine.npz'), str(tmp_path / 'later'), '--out',
                 str(tmp_path / 'after.csv')]) == 0
    after_auc, after_bal = _frame_figures(tmp_path / 'after.csv')
    assert after_auc >= 0.85 and after_bal >= 0.75, (after_auc, after_bal)
    report = load_bundle(tmp_path / 'mine.npz').metadata['adapt']
    assert set(report['candidates']) == {'1', '3', '10', '30', '100', '0'}
    assert report['expected']['blocks'] >= 1
