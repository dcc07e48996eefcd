"""A random forest on the eye-movement event features and the heatmap moments together.

The ``moments`` forest's summary (where gaze fell in the window) beside the ``events``
features (how it moved). Needs windows with event columns (``FeatureConfig.events``, set by
``train`` for this method). Same forest parameters as ``moments``; lean form:
``core.predict.forest`` (``features: moments``, the whole window summary).
"""

from __future__ import annotations

from typing import Any

from gaze_object_detector.learning.methods.moments import (EVENT_PARAMS as PARAMS, export,
                                                           summary_forest)

ROLES = ('classifier', 'regressor')
__all__ = ['export', 'make', 'PARAMS', 'ROLES']


def make(role: str, params: dict[str, Any], n_features: int, random_state: int = 0,
         n_jobs: int | None = None, shape: tuple[int, ...] | None = None) -> Any:
    """Return the pipeline: the whole window summary, then a random forest."""
    return summary_forest(role, params, n_features, random_state, n_jobs, shape, 'all')
