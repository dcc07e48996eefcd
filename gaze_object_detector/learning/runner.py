"""Task runners of the evaluation grid: joblib on this machine, Dask on a cluster.

:func:`run_grid` runs the tasks of a :class:`Grid` (what is left of the grid after resume)
with joblib (``--jobs N``, the single-machine path, unchanged) or on a Dask cluster
(``--scheduler tcp://HOST:PORT`` or ``--scheduler local:N``). The result files
``out/results/<task>.json`` and their ``signature`` stay the only record of what is done:
a task is skipped by whoever finds its valid result, whichever machine wrote it.

On Dask, one small task per feature configuration builds its window cache in
``out/cache`` (on a worker); the configuration's fits depend on it and read the cache from
there, so the windows cross the network through the shared file system, never pickled into
the tasks. Results stream back as they complete; a task that raises (or whose workers keep
dying, see ``distributed.scheduler.allowed-failures``) is recorded in
``out/errors/<task>.json`` and the grid goes on; a worker that dies mid-task costs only that
task, which the scheduler runs again elsewhere. Knows nothing of scikit-learn: the grid's
callables come from ``evaluation``.
"""

from __future__ import annotations

from collections.abc import Callable, Generator, Iterator, Sequence
import contextlib
import dataclasses
import json
from pathlib import Path
import signal
import time
import traceback
from typing import Any, Generic, NamedTuple, Protocol, TypeVar
import uuid

from gaze_object_detector._fs import atomic_write_text
from gaze_object_detector.core.errors import ModelError


class GridTask(Protocol):
    """What the runners read of a task (``evaluation.Task`` is one)."""

    @property
    def name(self) -> str:
        """File-name stem of the task's result."""

    @property
    def role(self) -> str:
        """``classifier`` or ``regressor``."""

    @property
    def method(self) -> str:
        """A method of ``learning.registry``."""

    @property
    def dims(self) -> int:
        """2 or 3 (the feature configuration, with grid and window)."""

    @property
    def grid(self) -> int:
        """Cells per axis."""

    @property
    def window(self) -> int:
        """Samples per window."""


T = TypeVar('T', bound=GridTask)
R = TypeVar('R')


@dataclasses.dataclass(frozen=True)
class Grid(Generic[T]):
    """The tasks still to do and how to run one.

    Tasks need ``name``, ``role``, ``method``, ``dims``, ``grid`` and ``window``
    (:class:`GridTask`). On Dask
    the callables are pickled to the workers, so they must be module-level functions (or
    ``functools.partial`` of them) importable there.

    Attributes:
        todo: the tasks to run, in plan order.
        prepare: ``prepare(task)`` builds the feature cache of the task's configuration
            (once per configuration, before its tasks); returns something small.
        run: ``run(task)`` cross-validates one task, writes ``results/<name>.json`` and
            returns the result.
        signature: ``signature(task)``, what a valid result's ``signature`` field holds.
        out: the output folder (``results/``, ``errors/``, ``cache/``).
    """

    todo: Sequence[T]
    prepare: Callable[[T], object]
    run: Callable[[T], dict[str, Any]]
    signature: Callable[[T], str]
    out: Path


class Outcome(NamedTuple, Generic[T]):
    """One finished Dask task: its result, or its error and traceback; tasks running now."""

    task: T
    result: dict[str, Any] | None
    error: str
    traceback: str
    running: int


@dataclasses.dataclass
class Tally:
    """What a run did: tasks computed, and the error of each failed task (by name)."""

    computed: int = 0
    errors: dict[str, str] = dataclasses.field(default_factory=dict)


def result_path(out: Path, task: GridTask) -> Path:
    """``out/results/<task>.json``."""
    return out / 'results' / f'{task.name}.json'


def error_path(out: Path, task: GridTask) -> Path:
    """``out/errors/<task>.json``: why the last attempt at a task failed."""
    return out / 'errors' / f'{task.name}.json'


#: What a result file must hold to be resumed, besides its signature and its task's fields.
RESULT_FIELDS: dict[str, type | tuple[type, ...]] = {
    'mean': list, 'sd': list, 'metrics': list, 'fold_scores': list, 'n_windows': int,
    'n_folds': int, 'seconds': (int, float), 'fit_seconds': (int, float), 'preset': str}


def _figures(values: object) -> bool:
    return isinstance(values, list) and all(
        v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)) for v in values)


def valid_result(path: Path, signature: str,
                 task: dict[str, Any] | None = None) -> dict[str, Any] | None:
    """Return the result stored in ``path`` if it can be resumed, else None (redo the task).

    The one check of a result file: a readable JSON object of ``signature``, holding the
    ``task`` fields unchanged and every :data:`RESULT_FIELDS` entry with its type, with as
    many ``mean`` and ``sd`` figures (numbers or null) as ``metrics`` names.
    """
    try:
        result = json.loads(path.read_text(encoding='utf-8'))
    except (OSError, ValueError, RecursionError):
        return None
    if not isinstance(result, dict) or result.get('signature') != signature:
        return None
    if any(result.get(k) != v for k, v in (task or {}).items()):
        return None
    if not all(isinstance(result.get(k), t) and not isinstance(result.get(k), bool)
               for k, t in RESULT_FIELDS.items()):
        return None
    if not (_figures(result['mean']) and _figures(result['sd'])
            and len(result['mean']) == len(result['sd']) == len(result['metrics'])):
        return None
    return result


def by_config(todo: Sequence[T]) -> dict[tuple[int, int, int], list[T]]:
    """Tasks grouped by feature configuration (dims, grid, window), in plan order."""
    groups: dict[tuple[int, int, int], list[T]] = {}
    for t in todo:
        groups.setdefault((t.dims, t.grid, t.window), []).append(t)
    return groups


def run_grid(grid: Grid[T], jobs: int = 1, scheduler: str | None = None,
             progress: bool = True) -> Tally:
    """Run every task of ``grid``: joblib (``jobs``) or on the Dask ``scheduler``.

    Progress is a tqdm bar (on Dask with done / running / failed counts). Without a
    scheduler, a task that raises stops the run as before; with one it is recorded.
    """
    from tqdm import tqdm

    bar = tqdm(total=len(grid.todo), desc='evaluate', unit='task', disable=not progress)
    tally = Tally()
    try:
        if scheduler is None or not grid.todo:  # nothing to do: no cluster to start
            for _res in joblib_results(grid, jobs):
                tally.computed += 1
                bar.update(1)
            return tally
        outcomes = dask_outcomes(grid, scheduler, say=tqdm.write)
        try:
            for outcome in outcomes:
                record(grid, outcome, tally)
                bar.set_postfix({'done': tally.computed, 'running': outcome.running,
                                 'failed': len(tally.errors)}, refresh=False)
                bar.update(1)
        finally:
            outcomes.close()  # Ctrl-C: cancel what is left, shut a local cluster down
        return tally
    finally:
        bar.close()


def joblib_results(grid: Grid[T], jobs: int) -> Iterator[dict[str, Any]]:
    """Results on this machine: a configuration's cache first, then its tasks in parallel."""
    for group in by_config(grid.todo).values():
        grid.prepare(group[0])
        yield from parallel(grid.run, [(t,) for t in group], jobs, ordered=False)


def parallel(function: Callable[..., R], calls: Sequence[tuple[Any, ...]], jobs: int,
             ordered: bool = True) -> Iterator[R]:
    """``function(*args)`` for each of ``calls`` in ``jobs`` joblib processes, as they finish.

    The one way the package runs local worker processes. A Ctrl-C is the parent's alone:
    the workers ignore SIGINT (a terminal sends it to each of them too, which printed a
    KeyboardInterrupt traceback per worker), and when the parent is interrupted (or the
    caller stops early) the workers are shut down, not left for loky to reuse: each ends
    after its current task (killing them mid-task made loky's resource tracker print
    leaked-semaphore warnings).
    """
    from joblib import delayed, Parallel

    if jobs == 1:
        for args in calls:
            yield function(*args)
        return
    runner = Parallel(n_jobs=jobs, return_as='generator' if ordered else 'generator_unordered')
    finished = False
    try:
        # The workers start here, with SIGINT blocked: a signal mask is inherited through
        # fork and exec, so a Ctrl-C while a worker's interpreter starts (before any handler
        # can exist) no longer kills it with a 'Fatal Python error' traceback. loky starts
        # multiprocessing's resource tracker before its first worker, and Python 3.11's
        # launch of it ends with SIGINT *unblocked* (SIG_UNBLOCK, not the previous mask):
        # started here, before the block, it is running then and the block holds.
        _start_resource_tracker()
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            results = runner(delayed(_in_worker)(function, *args) for args in calls)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        yield from results
        finished = True
    finally:
        if not finished:
            _stop_workers()


def _start_resource_tracker() -> None:
    """Start multiprocessing's resource tracker now (its own launch blocks SIGINT for it)."""
    from multiprocessing import resource_tracker

    resource_tracker.ensure_running()


def _in_worker(function: Callable[..., R], *args: Any) -> R:
    import multiprocessing

    if multiprocessing.parent_process() is not None:   # a worker: Ctrl-C is the parent's
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    return function(*args)


def _stop_workers() -> None:
    """Shut joblib's reusable worker processes down (an interrupted or abandoned run)."""
    try:
        from joblib.externals.loky import get_reusable_executor

        get_reusable_executor().shutdown(wait=False, kill_workers=False)
    except Exception:  # noqa: B902 - best effort on the way out; the interrupt goes on
        pass


def record(grid: Grid[T], outcome: Outcome[T], tally: Tally) -> None:
    """Keep one Dask outcome: the result file (if the worker's is not visible here) or error.

    With a shared ``out`` the worker has written the result already; without one this
    writes the same bytes (``json.dump(indent=1)``) on the client.
    """
    task, result = outcome.task, outcome.result
    path, failed = result_path(grid.out, task), error_path(grid.out, task)
    if result is None:
        tally.errors[task.name] = outcome.error
        text = json.dumps({'task': task.name, 'signature': grid.signature(task),
                           'error': outcome.error, 'traceback': outcome.traceback},
                          indent=1)
        atomic_write_text(failed, text)
        return
    if valid_result(path, str(result.get('signature'))) is None:
        atomic_write_text(path, json.dumps(result, indent=1))
    failed.unlink(missing_ok=True)
    tally.computed += 1


@contextlib.contextmanager
def connect(scheduler: str) -> Iterator[Any]:
    """Connect a ``dask.distributed.Client`` to ``tcp://HOST:PORT`` or a new ``local:N``."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as err:
        raise ModelError(f'--scheduler {scheduler} needs dask and distributed: '
                         "pip install '.[cluster]' (requirements-cluster.txt)") from err
    if scheduler.startswith('local:'):
        n = scheduler.partition(':')[2]
        if not n.isdigit() or int(n) < 1:
            raise ModelError(f'--scheduler {scheduler!r}: local:N needs N >= 1 workers')
        with LocalCluster(n_workers=int(n), processes=True, threads_per_worker=1,
                          host='127.0.0.1', dashboard_address='127.0.0.1:0') as cluster, \
                Client(cluster) as client:
            yield client
        return
    if '://' not in scheduler:
        raise ModelError(f'--scheduler {scheduler!r}: use tcp://HOST:PORT (a running '
                         "'dask scheduler') or local:N (N worker processes here)")
    try:
        client = Client(scheduler, timeout='20s')
    except OSError as err:
        raise ModelError(f'--scheduler {scheduler}: cannot reach the Dask scheduler '
                         f'({err})') from err
    with client:
        yield client


def build_features(prepare: Callable[[T], object], task: T) -> str:
    """Worker side: build one configuration's cache; return a token (nothing big)."""
    prepare(task)
    return f'{task.dims}/{task.grid}/{task.window}'


def run_once(run: Callable[[T], dict[str, Any]], signature: Callable[[T], str],
             out: Path, task: T, _features: str) -> dict[str, Any]:
    """Worker side: a valid result found in ``out`` (any machine's), else ``run(task)``."""
    done = valid_result(result_path(out, task), signature(task))
    return done if done is not None else run(task)


def submit(client: Any, grid: Grid[T]) -> dict[Any, T]:
    """Submit the grid: one features task per configuration, the fits depending on it."""
    token = uuid.uuid4().hex
    futures = {}
    for i, (_key, group) in enumerate(by_config(grid.todo).items()):
        features = client.submit(build_features, grid.prepare, group[0],
                                 key=f'features-{token}-{i}')
        for j, t in enumerate(group):
            fut = client.submit(run_once, grid.run, grid.signature, grid.out, t, features,
                                key=f'{t.role}_{t.method}-{token}-{i}-{j}')
            futures[fut] = t
    return futures


def running_count(client: Any) -> int:
    """Tasks executing on the cluster now (the workers' last heartbeats), or -1."""
    try:
        workers = client.scheduler_info(n_workers=-1)['workers'].values()
        return sum(int(w.get('metrics', {}).get('task_counts', {}).get('executing', 0))
                   for w in workers)
    except (OSError, KeyError, TypeError, AttributeError):
        return -1


def dask_outcomes(grid: Grid[T], scheduler: str,
                  say: Callable[[str], object] = print) -> Generator[Outcome[T], None, None]:
    """Yield the outcome of every task of ``grid`` on Dask, in order of completion.

    Closing the generator early (Ctrl-C) cancels what is left; a ``local:N`` cluster is
    shut down with it.
    """
    from distributed import as_completed

    with connect(scheduler) as client:
        n = len(client.scheduler_info(n_workers=-1)['workers'])
        say(f'dask: scheduler {client.scheduler.address}, {n} workers, dashboard '
            f'{client.dashboard_link}')
        futures = submit(client, grid)
        running, polled = 0, 0.0
        try:
            # Results are gathered in the background as tasks finish (with_results).
            for fut, res in as_completed(futures, with_results=True, raise_errors=False):
                task = futures.pop(fut)
                if time.monotonic() - polled > 1.0:
                    running, polled = running_count(client), time.monotonic()
                if fut.status == 'finished':
                    yield Outcome(task, res, '', '', running)
                else:
                    _typ, exc, tb = res
                    text = ''.join(traceback.format_exception(type(exc), exc, tb))
                    yield Outcome(task, None, f'{type(exc).__name__}: {exc}', text, running)
                fut.release()
        finally:
            if futures:
                client.cancel(list(futures))
