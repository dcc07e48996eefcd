#!/usr/bin/env python3
"""Time ``evaluate --scheduler local:N`` against ``--jobs 1`` and Dask's overhead per task.

Usage: ``.venv/bin/python experiments/cluster_bench.py [--out DIR] [--workers 2]``. Prints the
exact commands, wall-clock and CPU seconds of both runs (same grid, same dataset, this
run), whether their tables are byte-identical, and the overhead per task: trivial tasks
(no fit, but each writes its result file) through the Dask path on a running
LocalCluster against the same through joblib in-process. Figures are noisy on a shared
machine: compare only within one run.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
from pathlib import Path
import resource
import shutil
import subprocess
import sys
import time

from gaze_object_detector._fs import atomic_write_text
from gaze_object_detector.data.simulate.dataset import simulate_dataset
from gaze_object_detector.learning import runner

GRID = ['--methods', 'knn', 'tree', '--windows', '100', '300', '--grids', '5', '10',
        '--dims', '2', '--cv', '5', '--stride', '2', '--group-by', 'none', 'recording',
        '--no-progress']


@dataclasses.dataclass(frozen=True)
class Trivial:
    """A task that fits nothing (one configuration for all: one features task)."""

    name: str
    role: str = 'trivial'
    method: str = 'noop'
    dims: int = 2
    grid: int = 1
    window: int = 1


def noop_prepare(task: Trivial) -> int:
    """Build no features."""
    return 0


def noop_run(task: Trivial, out: Path) -> dict[str, object]:
    """Write and return a result without fitting anything (as run_task, minus the fit)."""
    result = {'task': task.name, 'signature': 'noop'}
    atomic_write_text(runner.result_path(out, task), json.dumps(result, indent=1))
    return result


def noop_signature(task: Trivial) -> str:
    """Return the signature no stored result has."""
    return 'noop'


def timed(cmd: list[str]) -> tuple[float, float]:
    """Run ``cmd``; return its wall-clock and CPU seconds (children included)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def overhead(out: Path, workers: int, n: int) -> tuple[float, float, float]:
    """Start-up of ``local:N`` (s), ms per trivial task on Dask and on joblib in-process."""
    from distributed import LocalCluster

    tasks = [Trivial(f'noop{i:04d}') for i in range(n)]
    folder = out / 'noop_startup'
    grid = runner.Grid(tasks[:1], noop_prepare, functools.partial(noop_run, out=folder),
                       noop_signature, folder)
    t0 = time.perf_counter()
    runner.run_grid(grid, scheduler=f'local:{workers}', progress=False)
    startup = time.perf_counter() - t0
    times = {}
    with LocalCluster(n_workers=workers, processes=True, threads_per_worker=1,
                      host='127.0.0.1', dashboard_address='127.0.0.1:0') as cluster:
        for label, scheduler in (('warm-up', cluster.scheduler_address),
                                 ('dask', cluster.scheduler_address), ('joblib', None)):
            folder = out / f'noop_{label}'
            shutil.rmtree(folder, ignore_errors=True)
            grid = runner.Grid(tasks, noop_prepare, functools.partial(noop_run, out=folder),
                               noop_signature, folder)
            t0 = time.perf_counter()
            tally = runner.run_grid(grid, scheduler=scheduler, progress=False)
            times[label] = (time.perf_counter() - t0) / n * 1e3
            assert tally.computed == n, tally
    return startup, times['dask'], times['joblib']


def main() -> int:
    """Simulate a small dataset, run the grid both ways, print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--out', type=Path, default=Path('/tmp/cluster_bench'))
    parser.add_argument('--workers', type=int, default=2)
    parser.add_argument('--trivial', type=int, default=400, help='trivial tasks (400)')
    args = parser.parse_args()
    out = args.out
    shutil.rmtree(out, ignore_errors=True)
    dataset = out / 'sim'
    simulate_dataset(dataset, recordings=6, minutes=0.5, subjects=3, seed=3, progress=False)
    tool = str(Path(sys.executable).with_name('gaze-object-detector'))
    base = [tool, 'evaluate', str(dataset), *GRID]
    runs = {'jobs 1': [*base, '--jobs', '1', '--out', str(out / 'jobs1')],
            f'local:{args.workers}': [*base, '--scheduler', f'local:{args.workers}',
                                      '--out', str(out / 'local')]}
    print(f'dataset: simulate_dataset({dataset}, recordings=6, minutes=0.5, subjects=3, '
          'seed=3)')
    figures = {}
    for label, cmd in runs.items():
        print('$ ' + ' '.join(cmd))
        figures[label] = timed(cmd)
        print(f'  {label}: {figures[label][0]:.1f} s wall, {figures[label][1]:.1f} s CPU')
    n_tasks = len(list((out / 'jobs1' / 'results').glob('*.json')))
    (w1, c1), (w2, c2) = figures.values()
    same = (out / 'jobs1' / 'tables.md').read_bytes() == (out / 'local' / 'tables.md') \
        .read_bytes()
    print(f'{n_tasks} tasks; speed-up local:{args.workers} over jobs 1: {w1 / w2:.2f}x wall '
          f'(cluster start-up included), CPU {c2 / c1:.2f}x; tables.md identical: {same}')
    startup, dask_ms, joblib_ms = overhead(out, args.workers, args.trivial)
    print(f'local:{args.workers} start-up and shut-down with one trivial task: {startup:.1f} s')
    print(f'{args.trivial} trivial tasks: Dask {dask_ms:.1f} ms per task, joblib in-process '
          f'{joblib_ms:.1f} ms; overhead of the Dask path {dask_ms - joblib_ms:.1f} ms per '
          'task (connect to a running cluster included)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
