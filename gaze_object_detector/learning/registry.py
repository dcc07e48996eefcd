"""Method names of the learning layer and where each lives, importable without scikit-learn.

One line per method: its name, its roles and the module in ``learning/methods/`` that holds
its parameters, ``make`` and ``export``. The command line builds its choices from these
names; :func:`method_module` imports a method's module (and scikit-learn) only when asked.
:class:`MethodModule` is what such a module provides, as a ``Protocol`` (after rosbags'
``ReaderProtocol``); :func:`method_module` checks it and test/test_contracts.py checks every
line of :data:`METHODS` against it.
"""

from __future__ import annotations

import importlib
from typing import Any, Protocol, runtime_checkable

from gaze_object_detector.core.errors import ModelError
from gaze_object_detector.core.predict.base import ExportedModel


class Estimator(Protocol):
    """A scikit-learn estimator or pipeline, as the learning layer uses one."""

    def fit(self, X: Any, y: Any = None) -> Any:
        """Fit to rows ``X`` (dense or SciPy CSR) and targets ``y``; return self."""

    def predict(self, X: Any) -> Any:
        """Labels (classifier) or targets (regressor) of rows ``X``."""


@runtime_checkable
class MethodModule(Protocol):
    """What a module of ``learning/methods/`` provides (see :mod:`..methods`)."""

    @property
    def ROLES(self) -> tuple[str, ...]:  # noqa: N802 (a module constant)
        """The roles it serves, ``classifier`` and/or ``regressor``."""

    @property
    def PARAMS(self) -> dict[str, dict[str, dict[str, Any]]]:  # noqa: N802
        """``PARAMS[preset][role]``: the parameters ``make`` takes, per preset."""

    def make(self, role: str, params: dict[str, Any], n_features: int, random_state: int = 0,
             n_jobs: int | None = None, shape: tuple[int, ...] | None = None) -> Estimator:
        """Return the unfitted scikit-learn pipeline of ``role`` with ``params``."""

    def export(self, fitted: Estimator, n_features: int) -> ExportedModel:
        """Return the fitted pipeline in core's lean form (``core.predict.lean_model``)."""


#: name -> (roles, module under gaze_object_detector.learning.methods)
METHODS: dict[str, tuple[tuple[str, ...], str]] = {
    'knn': (('classifier', 'regressor'), 'knn'),
    'tree': (('classifier', 'regressor'), 'tree'),
    'svm': (('classifier', 'regressor'), 'svm'),
    'gpr': (('regressor',), 'gpr'),
    'moments': (('classifier', 'regressor'), 'moments'),
    'events': (('classifier', 'regressor'), 'events'),
    'events_moments': (('classifier', 'regressor'), 'events_moments'),
}

#: Methods that need the eye-movement event columns (``FeatureConfig.events``).
EVENT_METHODS = ('events', 'events_moments')

ROLES = ('classifier', 'regressor')
CLASSIFIERS = tuple(m for m, (roles, _mod) in METHODS.items() if 'classifier' in roles)
REGRESSORS = tuple(m for m, (roles, _mod) in METHODS.items() if 'regressor' in roles)
PRESETS = ('paper', 'tuned')


def names(role: str) -> tuple[str, ...]:
    """Methods of one role (``classifier`` or ``regressor``)."""
    return CLASSIFIERS if role == 'classifier' else REGRESSORS


def check(method: str, role: str, preset: str = 'paper') -> None:
    """Raise :class:`ModelError` for an unknown method, role or preset."""
    if role not in ROLES:
        raise ModelError(f'unknown role {role!r}; use one of {ROLES}')
    if method not in names(role):
        raise ModelError(f'unknown {role} {method!r}; use one of {names(role)}')
    if preset not in PRESETS:
        raise ModelError(f'unknown preset {preset!r}; use one of {PRESETS}')


def method_module(method: str) -> MethodModule:
    """Import the module of ``method`` (this imports scikit-learn)."""
    if method not in METHODS:
        raise ModelError(f'unknown method {method!r}; use one of {sorted(METHODS)}')
    name = f'gaze_object_detector.learning.methods.{METHODS[method][1]}'
    module = importlib.import_module(name)
    if not isinstance(module, MethodModule):
        raise ModelError(f'{name} lacks what a method module provides (ROLES, PARAMS, make, '
                         'export; learning.registry.MethodModule)')
    return module
