"""Every script in ``scripts/`` and ``experiments/`` runs, on a small input, in the tests or CI.

``scripts/`` holds CI and set-up steps only (``setup.sh``, ``test.sh`` and the steps it
calls), run on every CI run; every research probe and benchmark in ``experiments/`` has a
case here that runs it end to end and checks what it prints, and a row in
``experiments/README.md``. A new file in either folder without its run fails
:func:`test_every_script_is_run`.
"""

from pathlib import Path
import re
import subprocess
import sys

from gaze_object_detector.data.simulate.dataset import simulate_dataset
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SCRIPTS = REPO / 'scripts'
EXPERIMENTS = REPO / 'experiments'
#: Run by scripts/test.sh, which is .ci/run: each is named there.
CI_STEPS = ('setup.sh', 'test.sh', 'build_test_interfaces.sh', 'colcon_check.sh',
            'check_portability.sh', 'make_models.py')


def _run(argv, cwd=REPO, timeout=600):
    proc = subprocess.run([str(a) for a in argv], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout)
    assert proc.returncode == 0, (argv, proc.stdout[-2000:], proc.stderr[-2000:])
    return proc.stdout


@pytest.fixture(scope='module')
def datasets(tmp_path_factory):
    """Two small simulated datasets, one per scenario (5 recordings of 0.5 min each)."""
    root = tmp_path_factory.mktemp('scripts')
    out = {}
    for seed, scenario in enumerate(('walk', 'tabletop')):
        simulate_dataset(root / scenario, recordings=5, minutes=0.5, subjects=2, seed=seed,
                         scenario=scenario, progress=False)
        out[scenario] = root / scenario
    return out


def _cluster_bench(tmp_path, datasets):
    out = _run([sys.executable, EXPERIMENTS / 'cluster_bench.py', '--out', tmp_path / 'cb',
                '--workers', '2', '--trivial', '10'])
    assert 'tables.md identical: True' in out, out
    assert '10 trivial tasks: Dask' in out, out


def _feature_subsets(tmp_path, datasets):
    out = _run([sys.executable, EXPERIMENTS / 'feature_subsets.py', datasets['walk'],
                datasets['tabletop'], '--stride', '8'])
    assert 'all ten' in out and 'walk -> tabletop' in out.replace('→', '->'), out


def _paper_grid(tmp_path, datasets):
    out_dir = tmp_path / 'grid'
    _run(['bash', EXPERIMENTS / 'paper_grid.sh', 'local:2', out_dir, datasets['walk'],
          '--methods', 'knn', 'tree', '--windows', '100', '--grids', '5', '--dims', '2',
          '--no-progress'], timeout=900)
    tables = (out_dir / 'tables.md').read_text()
    assert 'knn' in tables and 'tree' in tables, tables


def _eval_events(tmp_path, datasets):
    out = _run([sys.executable, EXPERIMENTS / 'eval_events.py', '--recordings', '5', '--minutes',
                '0.5', '--stride', '6', '--cameras', 'neon', '--dims', '2', '--methods',
                'events', '--folds', '2'])
    for case in ('within walk', 'within tabletop', 'walk -> tabletop', 'tabletop -> walk'):
        assert f'| neon | 2D | events | {case} |' in out, out


def _probe_feature_sets(tmp_path, datasets):
    out = _run([sys.executable, EXPERIMENTS / 'probe_feature_sets.py', '2'])
    assert '2D | moments only | across-scenario AUC' in out, out


def _node_stages(tmp_path, datasets):
    out = _run([sys.executable, EXPERIMENTS / 'node_stages.py', '--samples', '50', '--gap-ms',
                '0'])
    assert '50 samples, 0 ms apart' in out, out
    for stage in ('heatmap push', 'events push', 'summary + classifier', 'regressor',
                  'total'):
        assert f'  {stage} ' in out, out
    assert out.count('OnlineDetector.push as a whole (a run of its own): ') == 2, out
    assert 'gaze_2d.npz, a simulated walk' in out and 'gaze_3d.npz, the bench fixation' in out


def _probe_motion_direction(tmp_path, datasets):
    out = _run([sys.executable, EXPERIMENTS / 'probe_motion_direction.py', '--recordings', '2',
                '--minutes', '0.5'])
    for dims in ('2D', '3D'):
        assert f'{dims} walk, each feature alone: radial_speed ' in out, out
        assert f'{dims} with direction: frame AUC within walk ' in out, out
        assert 'tabletop -> walk' in out, out


def _probe_capacity(tmp_path, datasets):
    out = _run([sys.executable, EXPERIMENTS / 'probe_capacity.py', '--recordings', '2',
                '--minutes', '0.5', '--dims', '2', '--folds', '2'])
    assert '2D: 19 summary columns' in out, out
    for name in ('(shipped)', 'forest 200 trees, leaf 20', 'gradient boosting (defaults)'):
        assert f'{name}: frame AUC within walk ' in out, out
    assert out.count('tabletop -> walk') == 5, out


def _real_fixation_probe(tmp_path, datasets):
    out = _run([sys.executable, EXPERIMENTS / 'real_fixation_probe.py', '--bundles',
                REPO / 'models' / 'gaze_2d.npz'])
    assert 'pupil_invisible_example: 3385 gaze samples, 516 scene frames' in out, out
    for group in ('in a fixation >= 0.5 s old', 'in a fixation < 0.5 s old',
                  'outside fixations'):
        assert re.search(rf'\| `gaze_2d.npz`, {group} \| [1-9][0-9]* \| [0-9]+% \| [0-9]+% \|',
                         out), out
    # The real Neon recording: its eye-state depth, the 3D bundle with the node's fallback.
    out = _run([sys.executable, EXPERIMENTS / 'real_fixation_probe.py', '--neon',
                REPO / 'test' / 'data' / 'neon_demo_recording'])
    assert 'neon_demo_recording: 1788 gaze samples, 292 scene frames' in out, out
    depth = float(re.search(r'median eye-state depth within fixations: ([0-9.]+) m', out)[1])
    assert 0.4 < depth < 1.5, out
    for name in ('neon_3d.npz', 'neon_2d.npz'):
        assert re.search(rf'\| `{name}`, in a fixation < 0.5 s old \| [1-9][0-9]* \|', out), out


def _probe_fixation_map(tmp_path, datasets):
    out = _run([sys.executable, EXPERIMENTS / 'probe_fixation_map.py',
                REPO / 'models' / 'gaze_3d.npz', REPO / 'models' / 'gaze_2d.npz',
                '--depths', '1.5'])
    for head in ('gaze_3d.npz 1.5 m: probe point ', 'gaze_2d.npz no depth: probe point '):
        line = next(x for x in out.splitlines() if x.startswith(head))
        assert re.fullmatch(r'.*: probe point \d+%; map( +\d+%){3}( /( +\d+%){3}){2}', line), line


def _probe_recent_samples(tmp_path, datasets):
    out = _run([sys.executable, EXPERIMENTS / 'probe_recent_samples.py', '--recordings', '2',
                '--minutes', '0.5', '--dims', '2'])
    for what in ('summary', 'with recent samples'):
        assert re.search(rf'2D {what}: frame AUC within walk 0\.\d{{3}}, within tabletop '
                         r'0\.\d{3}, walk -> tabletop 0\.\d{3}, tabletop -> walk 0\.\d{3}',
                         out), out


def _depth_sweep(tmp_path, datasets):
    out = _run([sys.executable, EXPERIMENTS / 'depth_sweep.py', REPO / 'models' / 'neon_3d.npz',
                '--recordings', '1', '--minutes', '0.5', '--levels', '0', '0.3'])
    assert 'neon_3d.npz (2D sibling: neon_2d.npz) on SIMULATED neon worlds' in out, out
    figures = r'AUC (0\.\d{3}|nan)  flag accuracy 0\.\d{3} \(majority 0\.\d{3}\)  balanced '
    for scenario in ('walk', 'tabletop'):
        assert re.search(rf'{scenario} 2D sibling: {figures}', out), out
        for level in ('sd\\(log\\) 0', 'sd\\(log\\) 0.3', 'vergence', 'constant'):
            assert re.search(rf'{scenario} 3D {level}: {figures}', out), (level, out)
        assert f'{scenario} 3D none: no window (no sample with depth)' in out, out


def _probe_depth_features(tmp_path, datasets):
    out = _run([sys.executable, EXPERIMENTS / 'probe_depth_features.py', '--recordings', '2',
                '--minutes', '0.5', '--train-models', 'vergence,constant'])
    for name in ('depth moments', 'robust depth', 'no depth feature'):
        assert re.search(rf'train vergence,constant +{name} +w/clean 0\.\d{{3}} .* '
                         r't/constant 0\.\d{3}$', out, re.M), (name, out)
    out = _run([sys.executable, EXPERIMENTS / 'probe_depth_features.py', '--recordings', '2',
                '--minutes', '0.5', '--robust-events'])
    for name in ('(a) current', '(b) robust added', '(c) robust for sd/range'):
        assert re.search(rf'^{re.escape(name)} +tabletop +constant +AUC 0\.\d{{3}} bal '
                         r'0\.\d{3} acc 0\.\d{3} \(majority 0\.\d{3}\)$', out, re.M), (name, out)


def _fixation_prior(tmp_path, datasets):
    out = _run([sys.executable, EXPERIMENTS / 'fixation_prior.py', datasets['walk'],
                datasets['tabletop'], '--stride', '8'])
    for name in ('walk', 'tabletop', 'all'):
        assert f'{name}: ' in out and 'with an object' in out, out
    assert out.count('fix_age >= 0.5 s:') == 3, out


def _calibrate_vergence(tmp_path, datasets):
    out = _run([sys.executable, EXPERIMENTS / 'calibrate_vergence.py', '--repeats', '5'])
    assert 'neon_demo_recording: 23 fixations, median vergence depth within them' in out, out
    row = re.search(r'\| sd of the angle within a fixation, median \(deg\) \| ([0-9.]+) \| '
                    r'([0-9.]+) \|', out)
    assert row, out
    real, simulated = float(row[1]), float(row[2])
    assert 0.5 < real < 0.9, out             # the figure: 0.72 deg over 22 fixations
    assert abs(simulated - real) < 0.2, out  # the model is calibrated on it
    for d in ('0.5', '0.8', '1.5', '3'):
        assert f'| depth error at {d} m, sd(angle)/vergence |' in out, out


def _calibrate_depth_watch(tmp_path, datasets):
    out = _run([sys.executable, EXPERIMENTS / 'calibrate_depth_watch.py', '--minutes', '0.5',
                '--seeds', '7', '--cameras', 'neon'])
    assert out.startswith('| source | scenario | depth | kinds |'), out
    for scenario in ('walk', 'tabletop'):
        for model, kind in (('vergence', 'varying'), ('constant', 'constant'),
                            ('none', 'none')):
            assert f'| simulated neon | {scenario} | {model} | {kind} |' in out, out
    assert '| hand-made | - | monocular mapper 0.6 m +-8 % | constant | 0.046-0.046 |' in out
    assert '| real Neon (neon_demo_recording) | - | eye-state vergence | varying |' in out or \
        'real Neon recording not read' in out, out


def _event_depth_cost(tmp_path, datasets):
    out = _run([sys.executable, EXPERIMENTS / 'event_depth_cost.py', '--rounds', '1',
                '--minutes', '0.1'])
    for name in ('events raw', 'events robust'):
        assert re.search(rf'^{name} +\d+\.\d\d us per sample$', out, re.M), out
    assert re.search(r'^events robust / raw \d+\.\d{3}$', out, re.M), out


CASES = {'calibrate_vergence.py': _calibrate_vergence, 'eval_events.py': _eval_events,
         'calibrate_depth_watch.py': _calibrate_depth_watch,
         'fixation_prior.py': _fixation_prior, 'event_depth_cost.py': _event_depth_cost,
         'depth_sweep.py': _depth_sweep, 'probe_depth_features.py': _probe_depth_features,
         'probe_feature_sets.py': _probe_feature_sets, 'node_stages.py': _node_stages,
         'probe_motion_direction.py': _probe_motion_direction,
         'probe_capacity.py': _probe_capacity,
         'probe_fixation_map.py': _probe_fixation_map,
         'probe_recent_samples.py': _probe_recent_samples,
         'real_fixation_probe.py': _real_fixation_probe,
         'cluster_bench.py': _cluster_bench, 'feature_subsets.py': _feature_subsets,
         'paper_grid.sh': _paper_grid}


def test_every_script_is_run():
    ci = (SCRIPTS / 'test.sh').read_text()
    for name in CI_STEPS:
        assert name == 'test.sh' or f'scripts/{name}' in ci, name
    scripts = {p.name for p in SCRIPTS.iterdir() if p.is_file()}
    assert scripts == set(CI_STEPS), \
        f'scripts/ holds CI and set-up steps only: {sorted(scripts - set(CI_STEPS))} ' \
        f'belong in experiments/ (with a case here); missing: {sorted(set(CI_STEPS) - scripts)}'
    present = {p.name for p in EXPERIMENTS.iterdir()
               if p.is_file() and not p.name.startswith('_')} - {'README.md'}
    assert present == set(CASES), \
        f'experiments without a case: {sorted(present - set(CASES))}; ' \
        f'cases without an experiment: {sorted(set(CASES) - present)}'
    table = (EXPERIMENTS / 'README.md').read_text()
    unlisted = sorted(n for n in present if f'| [`{n}`]({n}) |' not in table)
    assert not unlisted, f'experiments/README.md has no row for {unlisted}'


@pytest.mark.parametrize('name', sorted(CASES))
def test_script_runs_on_a_small_input(name, tmp_path, datasets):
    CASES[name](tmp_path, datasets)


def test_scenario_aucs_against_a_hand_loop(monkeypatch):
    """experiments/_probes.scenario_aucs equals a hand loop over the same folds."""
    monkeypatch.syspath_prepend(str(EXPERIMENTS))
    from _probes import scenario_aucs
    from gaze_object_detector.learning.cv import folds
    from sklearn.linear_model import LogisticRegression
    from sklearn.metrics import roc_auc_score

    rng = np.random.default_rng(3)
    sets = {}
    for sc, sign in (('walk', 1.0), ('tabletop', -1.0)):
        x = rng.normal(size=(120, 2))
        y = (sign * x[:, 0] + rng.normal(0, 1, 120) > 0).astype(int)
        sets[sc] = (x, y, np.repeat([f'{sc}{i}' for i in range(6)], 20))
    got = scenario_aucs(sets, LogisticRegression, k=3)
    assert list(got) == ['within walk', 'within tabletop', 'walk -> tabletop',
                         'tabletop -> walk']
    x, y, g = sets['walk']
    hand = np.mean([roc_auc_score(y[te], LogisticRegression().fit(x[tr], y[tr])
                                  .predict_proba(x[te])[:, 1])
                    for tr, te in folds(len(y), g, 'recording', 3)])
    assert abs(got['within walk'] - hand) < 1e-12
    assert got['within walk'] > 0.7 and got['walk -> tabletop'] < 0.3   # the sign flips
