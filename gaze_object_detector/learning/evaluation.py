"""The paper's evaluation grid: every configuration x method x fold scheme, resumable.

For every feature configuration (dims x grid G x window T) and method, a k-fold
cross-validation is run with each fold scheme of :mod:`.cv` (random folds, the paper's
protocol, and whole recordings or subjects held out). Each (configuration, method, scheme)
result is one JSON file written atomically, so an interrupted run resumes where it stopped;
features are cached per configuration. Reports: :mod:`.reports`. No ROS.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, TYPE_CHECKING
import warnings

from gaze_object_detector._fs import atomic_file, check_output
from gaze_object_detector.core.errors import ModelError
from gaze_object_detector.core.heatmap import FeatureConfig
from gaze_object_detector.learning.cv import (cached_windows, folds, GridOptions, is_shift,
                                              SCHEMES, Task, task_signature)
from gaze_object_detector.learning.methods import (CLASSIFIERS, regression_rows, REGRESSORS,
                                                   TARGETS)
from gaze_object_detector.learning.operating import CLASSIFIER_METRICS
from gaze_object_detector.learning.reports import write_reports
from gaze_object_detector.learning.training import fold_scores
import numpy as np

if TYPE_CHECKING:
    from gaze_object_detector.learning.runner import Grid

PAPER_WINDOWS = (100, 200, 300, 400, 500)
PAPER_GRIDS = (5, 10, 15, 20, 25, 30, 35, 40, 45, 50)

__all__ = ['cached_windows', 'evaluate', 'folds', 'GridOptions', 'PAPER_GRIDS',
           'PAPER_WINDOWS', 'plan', 'run_task', 'SCHEMES', 'Task', 'task_signature']


def run_task(task: Task, dataset: Path | list[Path], out: Path, cv: int = 5, preset: str = 'paper',
             stride: int = 1, base: FeatureConfig | None = None,
             options: GridOptions | None = None) -> dict[str, Any]:
    """Cross-validate one task and write ``out/results/<task>.json`` atomically.

    A classifier result holds every ``operating.CLASSIFIER_METRICS`` figure (``metrics``
    names them; accuracy first). With ``options.train_scenario``, k-fold schemes use that
    scenario's recordings only.
    """
    base = base or FeatureConfig()
    options = options or GridOptions()
    config = dataclasses.replace(base, dims=task.dims, grid=task.grid, window=task.window)
    win = cached_windows(dataset, config, out / 'cache', stride, options.protocol_phases,
                         (task.method,))
    if options.train_scenario and not is_shift(task.scheme):
        win = win.take(win.scenario == options.train_scenario)
        if not len(win):
            raise ModelError(f'{dataset}: no windows of scenario {options.train_scenario!r}')
    fit_times: list[float] = []
    scores = fold_scores(win, task.role, task.method, task.scheme, cv, preset,
                         shape=config.shape, fit_seconds=fit_times, full=True,
                         label=options.label)
    fit_s = sum(fit_times)
    n_rows = len(win) if task.role == 'classifier' else len(regression_rows(win.label,
                                                                            win.box))
    arr = np.asarray(scores, dtype=np.float64)
    with np.errstate(all='ignore'), warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)  # NaN columns (e.g. flips, random)
        mean, sd = np.nanmean(arr, axis=0), np.nanstd(arr, axis=0, ddof=1) \
            if len(arr) > 1 else np.zeros(arr.shape[1])
    result = {**dataclasses.asdict(task), 'seconds': config.seconds, 'preset': preset,
              'cv': cv, 'stride': stride, 'n_windows': int(n_rows),
              'n_folds': len(scores), 'fold_scores': scores,
              'metrics': list(CLASSIFIER_METRICS) if task.role == 'classifier' else
              [f'mae100_{t}' for t in TARGETS],
              'mean': mean.tolist(), 'sd': sd.tolist(), 'fit_seconds': round(fit_s, 2),
              'protocol_phases': options.protocol_phases, 'label': options.label,
              'signature': task_signature(task, cv, preset, stride, options)}
    with atomic_file(out / 'results' / f'{task.name}.json') as fh:
        json.dump(result, fh, indent=1)
    return result


def plan(classifiers: list[str], regressors: list[str], windows: list[int], grids: list[int],
         dims: list[int], schemes: list[str]) -> list[Task]:
    """All tasks of a grid (classification and regression, every scheme)."""
    for m in classifiers:
        if m not in CLASSIFIERS:
            raise ModelError(f'unknown classifier {m!r}; use {CLASSIFIERS}')
    for m in regressors:
        if m not in REGRESSORS:
            raise ModelError(f'unknown regressor {m!r}; use {REGRESSORS}')
    for s in schemes:
        if s not in SCHEMES and not is_shift(s):
            raise ModelError(f'unknown grouping {s!r}; use {SCHEMES}')
    return [Task(d, g, t, role, m, s) for d in dims for g in grids for t in windows
            for role, methods in (('classifier', classifiers), ('regressor', regressors))
            for m in methods for s in schemes]


def evaluate(dataset: Path | str | list[Path], out: Path | str, classifiers: list[str],
             regressors: list[str], windows: list[int], grids: list[int], dims: list[int],
             schemes: list[str], cv: int = 5, preset: str = 'paper', jobs: int = 1,
             stride: int = 1, progress: bool = True, options: GridOptions | None = None,
             scheduler: str | None = None) -> dict[str, Any]:
    """Run (or resume) the grid; write CSV, Markdown tables and the figure into ``out``.

    ``dataset``: one folder, or several (:func:`~.cv.read_recordings`). ``options``
    (:class:`~.cv.GridOptions`): protocol phases, and a scenario shift (adds
    the schemes ``A->B`` and ``B->A``; the k-fold schemes run within A). ``scheduler``
    (``tcp://HOST:PORT`` or ``local:N``) runs the tasks on Dask instead of joblib
    (:mod:`.runner`); tasks that fail there are recorded and marked in the tables.

    Returns:
        ``{'computed': n, 'skipped': n, 'failed': {task: error}, 'results': [...],
        'files': [...]}``.
    """
    from gaze_object_detector.learning.runner import result_path, run_grid, valid_result

    datasets = [Path(dataset)] if isinstance(dataset, (str, Path)) else \
        [Path(d) for d in dataset]
    out = Path(out)
    for folder in datasets:
        if not folder.is_dir():
            raise ModelError(f'dataset folder not found: {folder}')
    check_output(out, datasets, force=True, what='output folder')  # resumable: may exist
    dataset = datasets[0] if len(datasets) == 1 else datasets
    options = options or GridOptions()
    if scheduler is not None and jobs != 1:
        raise ModelError(f'--jobs {jobs} and --scheduler {scheduler} exclude each other (a '
                         'Dask worker runs one task per thread)')
    tasks = plan(classifiers, regressors, windows, grids, dims,
                 list(schemes) + options.shift_schemes())
    todo = [t for t in tasks if valid_result(result_path(out, t), task_signature(
        t, cv, preset, stride, options), dataclasses.asdict(t)) is None]
    # Features are cached first (one configuration at a time), then the tasks fit in parallel.
    settings = TaskSettings(dataset, out, cv, preset, stride, options)
    tally = run_grid(task_grid(todo, settings), jobs, scheduler, progress)
    results = [result_or_gap(t, settings) for t in tasks]
    files = write_reports(results, out)
    return {'computed': tally.computed, 'skipped': len(tasks) - len(todo),
            'failed': tally.errors, 'results': results, 'files': files}


# ------------------------------------------------ glue to the task runners (runner.py)


@dataclasses.dataclass(frozen=True)
class TaskSettings:
    """What every task of one ``evaluate`` run shares (picklable, for Dask workers)."""

    dataset: Path | list[Path]
    out: Path
    cv: int
    preset: str
    stride: int
    options: GridOptions


def task_windows(task: Task, settings: TaskSettings) -> int:
    """Build (or find) the feature cache of a task's configuration; its number of windows."""
    config = FeatureConfig(dims=task.dims, grid=task.grid, window=task.window)
    return len(cached_windows(settings.dataset, config, settings.out / 'cache',
                              settings.stride, settings.options.protocol_phases,
                              (task.method,)).label)


def _run(task: Task, settings: TaskSettings) -> dict[str, Any]:
    return run_task(task, settings.dataset, settings.out, settings.cv, settings.preset,
                    settings.stride, options=settings.options)


def _signature(task: Task, settings: TaskSettings) -> str:
    return task_signature(task, settings.cv, settings.preset, settings.stride,
                          settings.options)


def task_grid(todo: list[Task], settings: TaskSettings) -> Grid[Task]:
    """Return the :class:`runner.Grid` of ``todo`` (picklable callables for Dask workers)."""
    from functools import partial

    from gaze_object_detector.learning.runner import Grid

    return Grid(todo, prepare=partial(task_windows, settings=settings),
                run=partial(_run, settings=settings),
                signature=partial(_signature, settings=settings), out=settings.out)


def result_or_gap(task: Task, settings: TaskSettings) -> dict[str, Any]:
    """Return a task's valid result, or a gap (``'missing': 'failed'`` or ``'missing'``)."""
    from gaze_object_detector.learning.runner import error_path, result_path, valid_result

    result = valid_result(result_path(settings.out, task), _signature(task, settings),
                          dataclasses.asdict(task))
    if result is not None:
        return result
    return {**dataclasses.asdict(task), 'seconds': FeatureConfig(window=task.window).seconds,
            'preset': settings.preset,
            'missing': 'failed' if error_path(settings.out, task).is_file() else 'missing'}
