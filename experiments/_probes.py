"""Helpers that only the probes of ``experiments/`` use (not part of the package).

Imported by a probe run as ``python experiments/<probe>.py`` (its folder is first on
``sys.path``); ``test/test_scripts.py`` tests them.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from gaze_object_detector.core.events import EventConfig
from gaze_object_detector.core.heatmap import FeatureConfig
from gaze_object_detector.learning.cv import folds
from gaze_object_detector.learning.methods import make_classifier
from gaze_object_detector.learning.methods.moments import PARAMS
import numpy as np


def shipped_config(dims: int, width: int, height: int) -> FeatureConfig:
    """Return the shipped bundles' window configuration: G 20 (3D) or 30 (2D), T 100, events."""
    return FeatureConfig(dims=dims, grid=20 if dims == 3 else 30, window=100, width=width,
                         height=height, events=EventConfig.for_camera(width, height))


def window_summary(config: FeatureConfig) -> Any:
    """Return the shipped classifier's window summary step (``events_moments``, tuned)."""
    return make_classifier('events_moments', 'tuned', config.n_features,
                           shape=config.shape).named_steps['moments']


def summary_classifier(random_state: int = 0) -> Any:
    """Return an unfitted forest with the shipped classifier's parameters (for summaries)."""
    from sklearn.ensemble import RandomForestClassifier

    params = {k: v for k, v in PARAMS['tuned']['classifier'].items() if k != 'depth'}
    return RandomForestClassifier(random_state=random_state, **params)


def scenario_aucs(sets: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
                  make_model: Callable[[], Any], k: int = 5) -> dict[str, float]:
    """Frame ROC AUC of fresh ``make_model()`` fits within and across scenarios.

    ``sets`` maps a scenario to its features, 0/1 labels and recording per row. Within a
    scenario: the mean over ``k`` folds with whole recordings held out; across: trained
    on all of one scenario, tested on all of each other. Keys ``within A`` and ``A -> B``.
    """
    from sklearn.metrics import roc_auc_score

    def auc(x: np.ndarray, y: np.ndarray, x_test: np.ndarray, y_test: np.ndarray) -> float:
        return float(roc_auc_score(y_test, make_model().fit(x, y).predict_proba(x_test)[:, 1]))

    out = {f'within {sc}': float(np.mean([auc(x[tr], y[tr], x[te], y[te]) for tr, te in
                                          folds(len(y), g, 'recording', k)]))
           for sc, (x, y, g) in sets.items()}
    out.update({f'{a} -> {b}': auc(*sets[a][:2], *sets[b][:2])
                for a in sets for b in sets if a != b})
    return out


def auc_cells(aucs: dict[str, float]) -> str:
    """Return :func:`scenario_aucs` as one line: ``within walk 0.810, ...``."""
    return ', '.join(f'{case} {value:.3f}' for case, value in aucs.items())
