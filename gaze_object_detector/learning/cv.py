"""Cross-validation pieces: fold schemes, tasks, cached windows, folds, signatures.

A k-fold cross-validation runs with random folds (``none``, what the paper did; windows of
one frame overlap those of the next, so neighbours leak between folds) or with whole
recordings or subjects held out (``recording`` / ``subject``, the honest figure). A
scenario-shift scheme ``A->B`` is one fold: train on every window of scenario A, test on
every window of B. No ROS.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import dataclasses
import hashlib
import json
from pathlib import Path
from typing import TYPE_CHECKING

from gaze_object_detector.core.errors import ModelError, RecordingError
from gaze_object_detector.core.heatmap import FeatureConfig
from gaze_object_detector.core.labels import LabelledWindows
from gaze_object_detector.learning.methods import make
import numpy as np

if TYPE_CHECKING:
    from gaze_object_detector.data.recording import Recording

SCHEMES = ('none', 'recording', 'subject')


@dataclasses.dataclass(frozen=True)
class GridOptions:
    """What the windows of a grid depend on besides the feature config.

    Attributes:
        protocol_phases: ``drop`` (default) or ``keep`` windows overlapping a protocol phase.
        train_scenario: If set, the k-fold schemes run on this scenario's recordings only,
            and the shift schemes ``A->B`` and ``B->A`` are added (with ``test_scenario``).
        test_scenario: The other scenario of the shift.
        label: What the classifiers learn (``labels.TARGET_LABELS``): ``window`` (the
            paper's label, default) or ``frame``.
    """

    protocol_phases: str = 'drop'
    train_scenario: str | None = None
    test_scenario: str | None = None
    label: str = 'window'

    def shift_schemes(self) -> list[str]:
        """``['A->B', 'B->A']`` when both scenarios are set, else none."""
        a, b = self.train_scenario, self.test_scenario
        return [f'{a}->{b}', f'{b}->{a}'] if a and b else []

    def describe(self) -> str:
        """Signature text."""
        # The paper's label adds nothing, so results made before the option still resume.
        return (f'protocol={self.protocol_phases} train_scenario={self.train_scenario} '
                f'test_scenario={self.test_scenario}'
                + ('' if self.label == 'window' else f' label={self.label}'))


def is_shift(scheme: str) -> bool:
    """Return True for a scenario-shift scheme ``A->B``."""
    return '->' in scheme


@dataclasses.dataclass(frozen=True)
class Task:
    """One cross-validation run: a configuration, a role, a method and a fold scheme."""

    dims: int
    grid: int
    window: int
    role: str
    method: str
    scheme: str

    @property
    def name(self) -> str:
        """File-name stem of the task's result."""
        return (f'd{self.dims}_g{self.grid}_t{self.window}_{self.role}_{self.method}_'
                f"{self.scheme.replace('->', '_to_')}")


def read_recordings(datasets: Path | str | Sequence[Path | str]) -> list[Recording]:
    """Every recording of one or more dataset folders, in order.

    A folder given twice (or once through a link) is an error. With several folders, each
    recording id is prefixed by its folder's name (``walk.rec00``) so that recordings of
    different datasets stay apart in grouped folds.
    """
    import re

    from gaze_object_detector.data.recording import read_dataset

    paths = [Path(datasets)] if isinstance(datasets, (str, Path)) else \
        [Path(d) for d in datasets]
    seen: dict[Path, Path] = {}
    for path in paths:
        first = seen.setdefault(path.resolve(), path)
        if first is not path:
            raise RecordingError(f'dataset {path} is given twice (also as {first}): each '
                                 'recording may be used once')
    if len(paths) == 1:
        return read_dataset(paths[0])
    labels = [re.sub(r'[^A-Za-z0-9_.-]', '_', p.resolve().name) for p in paths]
    labels = [lb if re.match(r'[A-Za-z0-9]', lb) else f'd{i}{lb}' for i, lb in enumerate(labels)]
    if len(set(labels)) < len(labels):
        labels = [f'd{i}_{label}' for i, label in enumerate(labels)]
    return [dataclasses.replace(rec, recording_id=f'{label}.{rec.recording_id}')
            for path, label in zip(paths, labels) for rec in read_dataset(path)]


def dataset_key(datasets: Path | str | Sequence[Path | str]) -> list[str]:
    """Return the resolved folder(s) of a dataset argument (for cache keys)."""
    paths = [datasets] if isinstance(datasets, (str, Path)) else list(datasets)
    return [str(Path(p).resolve()) for p in paths]


def cached_windows(dataset: Path | Sequence[Path], config: FeatureConfig, cache: Path,
                   stride: int = 1, protocol_phases: str = 'drop',
                   methods: Sequence[str] = ()) -> LabelledWindows:
    """Labelled windows of a dataset for ``config`` (cached in ``cache`` as ``.npz``).

    The resolution is taken from the dataset's first recording (``labelled_windows``
    refuses others); ``protocol_phases`` as ``core.labels.recording_windows``. When one of
    ``methods`` needs the eye-movement event features and ``config`` has no events config,
    the camera's default one is added (as ``train`` does: ``methods.with_events``).
    """
    from gaze_object_detector.core.labels import labelled_windows
    from gaze_object_detector.learning.methods import with_events

    parts: list[object] = [dataset_key(dataset), config.to_dict(), stride, protocol_phases]
    if with_events(config, *methods) is not config:
        parts.append('camera events')   # resolved below, once the resolution is known
    key = hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:16]
    path = cache / f'lwindows_d{config.dims}_g{config.grid}_t{config.window}_{key}.npz'
    cached = read_cached(path)   # the columns depend on the events config resolved below
    if cached is not None:
        return cached
    recs = read_recordings(dataset)
    if (recs[0].width, recs[0].height) != (config.width, config.height):
        config = dataclasses.replace(config, width=recs[0].width, height=recs[0].height)
    config = with_events(config, *methods)
    win = labelled_windows(recs, config, protocol_phases).take(slice(None, None, stride))
    win.save(path)
    return win


def read_cached(path: Path, n_cols: int | None = None,
                note: Callable[[str], None] | None = None) -> LabelledWindows | None:
    """Return the windows cached at ``path``; None when absent or damaged.

    Damaged: unreadable, truncated, empty, bit-flipped, arrays that do not fit together,
    another number of columns than ``n_cols`` (when given), or no window at all (no cache
    entry is ever written empty). ``note`` gets one line saying a damaged entry will be
    recomputed (default: a ``warning:`` line on stderr).
    """
    import sys

    if not path.is_file():
        return None
    try:
        win = LabelledWindows.load(path)
        if n_cols is not None and win.X.shape[1] != n_cols:
            raise ValueError(f'{win.X.shape[1]} columns, not {n_cols}')
        if not len(win):
            raise ValueError('0 windows')
        return win
    except (OSError, ValueError) as err:
        line = f'cache entry {path} is damaged ({str(err)[:120]}); recomputing it'
        (note or (lambda text: print(f'warning: {text}', file=sys.stderr)))(line)
        return None


def folds(n: int, groups: np.ndarray, scheme: str, k: int,
          seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """Train/test index pairs: random k-fold (``none``), grouped, or one shift fold.

    For a shift scheme ``A->B``, ``groups`` are the scenarios.
    """
    from sklearn.model_selection import GroupKFold, KFold

    if is_shift(scheme):
        a, b = scheme.split('->', 1)
        train, test = np.flatnonzero(groups == a), np.flatnonzero(groups == b)
        if not len(train) or not len(test):
            raise ModelError(f'scenario shift {scheme}: no windows of scenario '
                             f'{a if not len(train) else b!r}; scenarios present: '
                             f'{sorted(set(np.unique(groups).tolist()))}')
        return [(train, test)]
    if scheme == 'none':
        return list(KFold(k, shuffle=True, random_state=seed).split(np.zeros(n)))
    n_groups = len(np.unique(groups))
    if n_groups < 2:
        raise ModelError(f'grouped cross-validation by {scheme} needs 2 or more groups, '
                         f'got {n_groups}')
    return list(GroupKFold(min(k, n_groups)).split(np.zeros(n), groups=groups))


def groups_of(win: LabelledWindows, scheme: str) -> np.ndarray:
    """Return the group of each window under a scheme (``none``: the recording, unused)."""
    if is_shift(scheme):
        return win.scenario
    if scheme not in SCHEMES:
        raise ModelError(f'unknown grouping {scheme!r}; use {SCHEMES}')
    return win.subject if scheme == 'subject' else win.recording


def task_signature(task: Task, cv: int, preset: str, stride: int,
                   options: GridOptions | None = None) -> str:
    """Return what a result depends on besides its name.

    That is the estimator (repr), folds, stride, the protocol phases and scenarios
    (:class:`GridOptions`) and the version of the stored metrics.
    """
    from gaze_object_detector.learning.methods import with_events

    config = with_events(FeatureConfig(dims=task.dims, grid=task.grid), task.method)
    shape = config.shape if config.events is not None else None  # columns beyond the grid
    est = make(task.method, task.role, preset, config.n_features, shape=shape)
    return (f'{est!r} cv={cv} stride={stride} '
            f'{(options or GridOptions()).describe()} metrics=2')
