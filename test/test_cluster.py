"""The evaluation grid on Dask (learning/runner.py): real LocalClusters on 127.0.0.1 only.

Worker processes are real (``processes=True``); a worker is killed by a task that calls
``os._exit`` on its first attempt. What ran is read from the result files and from
per-task attempt files the tasks write themselves, never from logs.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import os
from pathlib import Path
import subprocess
import sys
from typing import Any

import cloudpickle
from distributed import LocalCluster
from gaze_object_detector.cli.main import main
from gaze_object_detector.data.simulate.dataset import simulate_dataset
from gaze_object_detector.learning import evaluation as ev
from gaze_object_detector.learning import runner
from gaze_object_detector.learning.reports import classification_table
import pytest

# The test's task wrappers travel to the workers by value (test/ is not importable there).
cloudpickle.register_pickle_by_value(sys.modules[__name__])

#: 2 methods x 2 windows x 2 grids, both roles, two fold schemes: 32 tasks.
METHODS, WINDOWS, GRIDS, SCHEMES = ['knn', 'tree'], [100, 300], [4, 6], ['none', 'recording']
CV, STRIDE = 3, 8
GRID_ARGS = ['--methods', *METHODS, '--windows', *map(str, WINDOWS), '--grids',
             *map(str, GRIDS), '--dims', '2', '--cv', str(CV), '--stride', str(STRIDE),
             '--group-by', *SCHEMES, '--no-progress']


@pytest.fixture(scope='module')
def dataset(tmp_path_factory) -> Path:
    """Four simulated 20 s recordings of two subjects."""
    out = tmp_path_factory.mktemp('ds') / 'sim'
    simulate_dataset(out, recordings=4, minutes=1 / 3, subjects=2, seed=5, progress=False)
    return out


@pytest.fixture(scope='module')
def scheduler() -> Any:
    """Start a cluster of 2 worker processes on loopback; yield its tcp:// address."""
    with LocalCluster(n_workers=2, processes=True, threads_per_worker=1, host='127.0.0.1',
                      dashboard_address='127.0.0.1:0') as cluster:
        yield cluster.scheduler_address


def _plan() -> list[ev.Task]:
    return ev.plan(METHODS, METHODS, WINDOWS, GRIDS, [2], SCHEMES)


def _settings(dataset: Path, out: Path) -> ev.TaskSettings:
    return ev.TaskSettings(dataset, out, CV, 'paper', STRIDE, ev.GridOptions())


def _grid(dataset: Path, out: Path, todo: list[ev.Task]) -> runner.Grid:
    return ev.task_grid(todo, _settings(dataset, out))


def _attempted(run: Any, attempts: Path, die: str, task: ev.Task) -> dict[str, Any]:
    """Count the attempt in ``attempts/<task>``; kill the worker on ``die``'s first one."""
    attempts.mkdir(parents=True, exist_ok=True)
    log = attempts / task.name
    first = not log.exists()
    with open(log, 'a') as fh:
        fh.write('x')
    if task.name == die and first:
        os._exit(7)
    return dict(run(task))


def _attempts(attempts: Path) -> dict[str, int]:
    return {p.name: len(p.read_text()) for p in attempts.iterdir()}


def _without_fit_seconds(path: Path) -> list[str]:
    """CSV lines without their last column, fit_seconds (wall-clock time)."""
    lines = path.read_text().splitlines()
    assert lines[0].endswith(',fit_seconds')
    return [line.rpartition(',')[0] for line in lines]


def test_local_cluster_tables_equal_the_single_machine_run(dataset, tmp_path, capsys) -> None:
    one, dask = tmp_path / 'jobs1', tmp_path / 'local2'
    assert main(['evaluate', str(dataset), *GRID_ARGS, '--jobs', '1', '--out', str(one)]) == 0
    assert 'dask:' not in capsys.readouterr().out
    assert main(['evaluate', str(dataset), *GRID_ARGS, '--scheduler', 'local:2',
                 '--out', str(dask)]) == 0
    text = capsys.readouterr().out
    assert '2 workers, dashboard http://127.0.0.1:' in text
    assert 'evaluate: 32 tasks computed, 0 resumed' in text
    assert (one / 'tables.md').read_bytes() == (dask / 'tables.md').read_bytes()
    assert (one / 'accuracy.png').read_bytes() == (dask / 'accuracy.png').read_bytes()
    # results.csv is equal byte for byte except its timing column.
    assert _without_fit_seconds(one / 'results.csv') == _without_fit_seconds(
        dask / 'results.csv')
    names = sorted(p.name for p in (one / 'results').glob('*.json'))
    assert len(names) == 32 and names == sorted(p.name for p in (dask / 'results').iterdir()
                                                if not p.name.startswith('.'))
    for name in names:
        a, b = (json.loads((d / 'results' / name).read_text()) for d in (one, dask))
        a.pop('fit_seconds'), b.pop('fit_seconds')
        assert a == b
    assert not (dask / 'errors').exists()


def test_a_worker_killed_mid_task_costs_only_that_task(dataset, tmp_path, scheduler) -> None:
    out, attempts = tmp_path / 'eval', tmp_path / 'attempts'
    tasks = _plan()
    victim = tasks[5].name
    grid = _grid(dataset, out, tasks)
    grid = dataclasses.replace(grid, run=functools.partial(_attempted, grid.run, attempts,
                                                           victim))
    tally = runner.run_grid(grid, scheduler=scheduler, progress=False)
    assert (tally.computed, tally.errors) == (len(tasks), {})
    # The victim ran twice (its first worker died in it), every other task once.
    assert _attempts(attempts) == {t.name: 2 if t.name == victim else 1 for t in tasks}
    for t in tasks:
        assert runner.valid_result(runner.result_path(out, t), grid.signature(t))
    again = ev.evaluate(dataset, out, METHODS, METHODS, WINDOWS, GRIDS, [2], SCHEMES, cv=CV,
                        stride=STRIDE, progress=False, scheduler=scheduler)
    assert (again['computed'], again['skipped'], again['failed']) == (0, len(tasks), {})


def test_resume_after_an_interrupted_cluster_run_reruns_nothing_finished(
        dataset, tmp_path, scheduler) -> None:
    out, attempts = tmp_path / 'eval', tmp_path / 'attempts'
    tasks = _plan()
    grid = _grid(dataset, out, tasks)
    grid = dataclasses.replace(grid, run=functools.partial(_attempted, grid.run, attempts, ''))
    tally = runner.Tally()
    # Interrupted after 6 results: closing the generator (what Ctrl-C does) shuts the
    # local cluster down, killing the tasks still running.
    with contextlib.closing(runner.dask_outcomes(grid, 'local:2', say=lambda _s: None)) as it:
        for _, outcome in zip(range(6), it):
            runner.record(grid, outcome, tally)
    assert tally.computed == 6
    finished = {p: (p.stat().st_mtime_ns, p.read_bytes())
                for p in (out / 'results').glob('*.json')}
    assert 6 <= len(finished) < len(tasks)
    before = _attempts(attempts)
    resumed = ev.evaluate(dataset, out, METHODS, METHODS, WINDOWS, GRIDS, [2], SCHEMES,
                          cv=CV, stride=STRIDE, progress=False, scheduler=scheduler)
    assert (resumed['computed'], resumed['skipped']) == (len(tasks) - len(finished),
                                                         len(finished))
    assert {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in finished} == finished
    # Nothing finished before was attempted again (the resumed run is uninstrumented).
    assert _attempts(attempts) == before
    assert len(list((out / 'results').glob('*.json'))) == len(tasks)


def test_a_failing_task_is_recorded_and_marked_in_the_tables(dataset, tmp_path, scheduler,
                                                             capsys) -> None:
    out = tmp_path / 'eval'
    # T=5000 samples (25 s) is longer than every recording: no windows, every fit raises.
    assert main(['evaluate', str(dataset), '--methods', *METHODS, '--windows', '100', '5000',
                 '--grids', '4', '--dims', '2', '--cv', str(CV), '--stride', str(STRIDE),
                 '--group-by', *SCHEMES, '--no-progress', '--scheduler', scheduler,
                 '--out', str(out)]) == 1
    captured = capsys.readouterr()
    assert 'error: 8 tasks failed' in captured.err
    assert 'evaluate: 8 tasks computed, 0 resumed' in captured.out
    failed = sorted(p.name for p in (out / 'errors').glob('*.json'))
    expected = ev.plan(METHODS, METHODS, [5000], [4], [2], SCHEMES)
    assert failed == sorted(f'{t.name}.json' for t in expected)
    error = json.loads((out / 'errors' / failed[0]).read_text())
    assert 'ValueError' in error['error'] and 'n_samples=0' in error['traceback']
    tables = (out / 'tables.md').read_text()
    # The paper-shaped tables (classification, regression: 2 methods each) mark the gaps; the
    # metrics table lists only configurations that have results.
    rows = [line for line in tables.splitlines() if 'configs failed' in line]
    assert len(rows) == 4 and all(line.count('[1 of 2 configs failed]') == 2 for line in rows)
    csv_text = (out / 'results.csv').read_text()
    assert csv_text.count('n/a (failed)') == 2 * (1 + 4) * 2  # methods x metrics x schemes
    gaps = [ev.result_or_gap(t, _settings(dataset, out))
            for t in ev.plan(['knn'], [], [5000], [4], [2], ['none'])]
    assert 'n/a (1 of 1 configs failed)' in classification_table(gaps)


def test_bad_scheduler_arguments_are_one_error_line(dataset, tmp_path, capsys) -> None:
    for extra, message in ((['--scheduler', 'local:0'], 'local:N needs N >= 1'),
                           (['--scheduler', 'cluster7'], 'use tcp://HOST:PORT'),
                           (['--scheduler', 'local:2', '--jobs', '2'], 'exclude each other')):
        assert main(['evaluate', str(dataset), *GRID_ARGS, *extra,
                     '--out', str(tmp_path / 'e')]) == 1
        err = capsys.readouterr().err
        assert err.startswith('error: ') and message in err


def test_the_node_and_the_demo_never_import_dask() -> None:
    code = ('import sys\n'
            'import gaze_object_detector.cli.main, gaze_object_detector.ros.detector_node\n'
            'import gaze_object_detector.ros.demo, gaze_object_detector.learning.evaluation\n'
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'dask', 'distributed'}))")
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          check=True)
    assert proc.stdout.strip() == '[]'
