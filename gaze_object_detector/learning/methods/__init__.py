"""The methods: one module per method (paper and tuned parameters, ``make``, ``export``).

A method module (``knn``, ``tree``, ``svm``, ``gpr``, ``moments``) has ``ROLES``,
``PARAMS[preset][role]`` (``paper`` mirrors MATLAB R2021b's defaults, ``tuned`` is the best
of a grouped-CV search, see ``docs/results.md``, section 3),
``make(role, params, n_features, ...)`` returning the scikit-learn pipeline and
``export(fitted, n_features)`` returning the lean form that ``core.predict`` evaluates.
``learning.registry`` lists the modules. This package's functions dispatch through it;
tuned parameters are data (``params=``), never patched globals. No ROS.
"""

from __future__ import annotations

from typing import Any

from gaze_object_detector.core.errors import ModelError
from gaze_object_detector.core.heatmap import FeatureConfig
from gaze_object_detector.core.predict.base import ExportedModel
from gaze_object_detector.learning.methods.common import describe_estimator, preset_params
from gaze_object_detector.learning.registry import (check, CLASSIFIERS, Estimator, EVENT_METHODS,
                                                    method_module, PRESETS, REGRESSORS)
import numpy as np
from numpy.typing import ArrayLike, NDArray

TARGETS = ('cx', 'cy', 'w', 'h')

__all__ = ['CLASSIFIERS', 'describe_estimator', 'export_model', 'make', 'with_events',
           'make_classifier', 'make_regressor', 'method_params', 'PRESETS', 'REGRESSORS',
           'regression_rows', 'TARGETS']


def method_params(method: str, role: str, preset: str = 'paper',
                  params: dict[str, Any] | None = None) -> dict[str, Any]:
    """Return the parameters ``make`` uses: the preset's, updated by ``params``."""
    check(method, role, preset)
    return preset_params(method_module(method).PARAMS, role, preset, params)


def make(method: str, role: str, preset: str = 'paper', n_features: int = 1000,
         random_state: int = 0, n_jobs: int | None = None,
         shape: tuple[int, ...] | None = None,
         params: dict[str, Any] | None = None) -> Estimator:
    """Build the scikit-learn pipeline of ``method`` in ``role`` (``classifier``/``regressor``).

    Args:
        method: A name of ``registry.CLASSIFIERS`` or ``registry.REGRESSORS``.
        role: ``classifier`` or ``regressor``.
        preset: ``paper`` (MATLAB R2021b defaults) or ``tuned``.
        n_features: Length of the feature vector (MATLAB's kernel-scale rule).
        random_state: Seed of the bagging / subsampling.
        n_jobs: Parallel jobs of the estimator (None = 1).
        shape: Grid shape (``FeatureConfig.shape``), needed by ``moments``.
        params: Parameters that replace the preset's.
    """
    values = method_params(method, role, preset, params)
    pipeline = method_module(method).make(role, values, n_features, random_state, n_jobs,
                                          shape)
    setattr(pipeline, 'gaze_method', method)  # what export_model dispatches on (not a param)
    return pipeline


def make_classifier(method: str, preset: str = 'paper', n_features: int = 1000,
                    random_state: int = 0, n_jobs: int | None = None,
                    shape: tuple[int, ...] | None = None,
                    params: dict[str, Any] | None = None) -> Estimator:
    """:func:`make` of a classifier."""
    return make(method, 'classifier', preset, n_features, random_state, n_jobs, shape, params)


def make_regressor(method: str, preset: str = 'paper', n_features: int = 1000,
                   random_state: int = 0, n_jobs: int | None = None,
                   shape: tuple[int, ...] | None = None,
                   params: dict[str, Any] | None = None) -> Estimator:
    """:func:`make` of the regressor of the four box targets."""
    return make(method, 'regressor', preset, n_features, random_state, n_jobs, shape, params)


def export_model(pipeline: Estimator, n_features: int,
                 method: str | None = None) -> ExportedModel:
    """Export a fitted pipeline of :func:`make` to the lean form (``core.predict``).

    Returns:
        ``{'kind': 'knn'|'forest'|'kernel', 'classifier': bool, 'params': {...},
        'arrays': {name: ndarray}}``.
    """
    method = method or getattr(pipeline, 'gaze_method', None)
    if method is None:
        raise ModelError(f'cannot export pipeline {describe_estimator(pipeline)}: not made by '
                         'learning.methods.make')
    return method_module(method).export(pipeline, n_features)


def regression_rows(label: ArrayLike, box: NDArray[np.float64]) -> NDArray[np.intp]:
    """Windows the regressor is trained on: class 1 with a finite box."""
    return np.flatnonzero((np.asarray(label) == 1) & np.isfinite(box).all(axis=1))


def with_events(config: FeatureConfig, *methods: str) -> FeatureConfig:
    """Return ``config`` with the camera's default events config if a method needs events.

    A config that has events, or methods that need none, come back unchanged.
    """
    import dataclasses

    from gaze_object_detector.core.events import EventConfig

    if config.events is not None or not set(methods) & set(EVENT_METHODS):
        return config
    return dataclasses.replace(config, events=EventConfig.for_camera(config.width,
                                                                     config.height))
