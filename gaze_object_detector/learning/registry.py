"""Method names of the learning layer and where each lives, importable without scikit-learn.

One line per method: its name, its roles and the module in ``learning/methods/`` that holds
its parameters, ``make`` and ``export``. The command line builds its choices from these
names; :func:`method_module` imports a method's module (and scikit-learn) only when asked.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from gaze_object_detector.core.errors import ModelError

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


def method_module(method: str) -> ModuleType:
    """Import the module of ``method`` (this imports scikit-learn)."""
    if method not in METHODS:
        raise ModelError(f'unknown method {method!r}; use one of {sorted(METHODS)}')
    return importlib.import_module(f'gaze_object_detector.learning.methods.{METHODS[method][1]}')
