"""A random forest on heatmap summary statistics (not in the paper).

The heatmap is first reduced to per-axis mean and spread, occupied cells, peak,
concentration and entropy (``core.predict.moments``); 20 trees of depth <= 10 cost 0.5
points of grouped accuracy against 30 of depth 12 and are 45 % faster. Both presets use the
same parameters. Lean form: ``core.predict.forest`` with ``features: moments``. The
``events`` and ``events_moments`` methods are the same forest on other columns of the
window summary (:func:`summary_forest`).
"""

from __future__ import annotations

from typing import Any, cast

from gaze_object_detector.core.errors import ModelError
from gaze_object_detector.core.events import event_names
from gaze_object_detector.core.predict.base import ExportedModel
from gaze_object_detector.core.predict.moments import DEPTH_SUMMARIES, moment_names
from gaze_object_detector.learning.methods.common import check_binary, export_forests, step
from gaze_object_detector.learning.registry import Estimator
import numpy as np
from numpy.typing import NDArray

ROLES = ('classifier', 'regressor')
_BEST = {'classifier': {'n_estimators': 20, 'min_samples_leaf': 20, 'max_depth': 10,
                        'depth': 'moments'},
         'regressor': {'n_estimators': 20, 'min_samples_leaf': 10, 'max_depth': 10,
                       'depth': 'moments'}}
PARAMS: dict[str, dict[str, dict[str, Any]]] = {'paper': _BEST, 'tuned': _BEST}
#: The ``events`` and ``events_moments`` presets: ``paper`` every event feature, ``tuned``
#: without the saccade-size features (amplitude, peak and mean velocity, dispersion, path),
#: which read a scan of long jumps as the jump onto an object (docs/results.md, section 7).
SACCADE_SIZE = ['sacc_amp_mean', 'v_peak', 'v_mean', 'dispersion', 'path']
EVENT_PARAMS: dict[str, dict[str, dict[str, Any]]] = {
    preset: {role: {**_BEST[role], 'exclude': SACCADE_SIZE if preset == 'tuned' else []}
             for role in ROLES} for preset in ('paper', 'tuned')}


def cube(n_features: int) -> tuple[int, ...]:
    """Return the grid shape of a cubic 3D or square 2D heatmap of ``n_features`` cells."""
    for dims in (3, 2):
        g = round(n_features ** (1 / dims))
        if g ** dims == n_features:
            return (g,) * dims
    raise ModelError(f'moments: pass the grid shape for {n_features} cells')


def summary_forest(role: str, params: dict[str, Any], n_features: int, random_state: int,
                   n_jobs: int | None, shape: tuple[int, ...] | None, part: str) -> Any:
    """Return the pipeline: a part of the window summary, then a random forest.

    ``part``: ``moments`` (heatmap moments), ``events`` (the event columns) or ``all``;
    ``params['exclude']`` (if given) names summary features to leave out.

    Raises:
        ModelError: ``events`` / ``all`` on windows without event columns.
    """
    from sklearn.ensemble import RandomForestClassifier, RandomForestRegressor
    from sklearn.pipeline import Pipeline

    from gaze_object_detector.learning.estimators import HeatmapMoments

    shape = tuple(shape or cube(n_features))
    n_events = n_features - int(np.prod(shape))
    params = dict(params)
    depth = str(params.pop('depth', 'moments'))
    if depth not in DEPTH_SUMMARIES:
        raise ModelError(f'depth: {depth!r}; use one of {", ".join(DEPTH_SUMMARIES)}')
    n_mom = len(moment_names(len(shape), depth))
    if part != 'moments' and n_events <= 0:
        raise ModelError('this method needs the eye-movement event features: train with an '
                         'events config (FeatureConfig.events)')
    exclude = set(params.pop('exclude', ()))
    ev_names = event_names(len(shape))
    if n_events > len(ev_names):   # the robust depth columns (EventConfig.depth_stats)
        ev_names = event_names(len(shape), 'robust')
    names = moment_names(len(shape), depth) + ev_names[:max(n_events, 0)]
    unknown = exclude - set(names)
    if unknown:
        raise ModelError(f'exclude: unknown feature(s) {sorted(unknown)}; known: {names}')
    first = {'moments': 0, 'events': n_mom, 'all': 0}[part]
    last = n_mom if part == 'moments' else len(names)
    columns: tuple[int, ...] | None = tuple(i for i in range(first, last)
                                            if names[i] not in exclude)
    if part == 'all' and not exclude:
        columns = None
    cls = RandomForestClassifier if role == 'classifier' else RandomForestRegressor
    return Pipeline([('moments', HeatmapMoments(shape, n_events, columns, depth)),
                     ('tree', cls(random_state=random_state, n_jobs=n_jobs, **params))])


def make(role: str, params: dict[str, Any], n_features: int, random_state: int = 0,
         n_jobs: int | None = None, shape: tuple[int, ...] | None = None) -> Estimator:
    """Return the pipeline: HeatmapMoments, then a random forest."""
    return summary_forest(role, params, n_features, random_state, n_jobs, shape, 'moments')


def export(fitted: Estimator, n_features: int) -> ExportedModel:
    """Return the forest with the grid shape its moments need (lean kind ``forest``).

    The trees' features are renumbered into the whole window summary (moments, then event
    columns), which the lean forest computes.
    """
    summary = step(fitted, 'moments')
    shape = [int(v) for v in summary.shape]
    est = step(fitted, 'tree')
    params: dict[str, Any] = {'features': 'moments', 'shape': shape}
    if summary.depth != 'moments':   # absent: the first bundles' summary (core reads both)
        params['depth_summary'] = summary.depth
    if hasattr(est, 'classes_'):
        check_binary(est)
        out = export_forests([est], [[0, 1]], 2, True, params)
    else:
        out = export_forests([est], [list(range(est.n_outputs_))], est.n_outputs_, False,
                             params)
    if summary.columns is not None:
        feature = cast('NDArray[np.int32]', out['arrays']['feature'])   # export_forests'
        table = np.asarray(summary.columns, np.int32)
        out['arrays']['feature'] = np.where(feature >= 0, table[np.maximum(feature, 0)],
                                            -1).astype(np.int32)
    return out
