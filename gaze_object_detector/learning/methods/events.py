"""A random forest on the window's eye-movement event features alone (not in the paper).

Fixation age, count and duration, saccades, velocity, dispersion, path, pursuit and invalid
shares and, in 3D, depth statistics (``core.events``); no image position, so it cannot learn
where in the image the simulator puts objects. Needs windows with event columns
(``FeatureConfig.events``, set by ``train`` for this method). Same forest parameters as
``moments``; lean form: ``core.predict.forest`` (``features: moments``, trees on the event
part of the window summary).
"""

from __future__ import annotations

from typing import Any

from gaze_object_detector.learning.methods.moments import (EVENT_PARAMS as PARAMS, export,
                                                           summary_forest)

ROLES = ('classifier', 'regressor')
__all__ = ['export', 'make', 'PARAMS', 'ROLES']


def make(role: str, params: dict[str, Any], n_features: int, random_state: int = 0,
         n_jobs: int | None = None, shape: tuple[int, ...] | None = None) -> Any:
    """Return the pipeline: the event columns of the window summary, then a random forest."""
    return summary_forest(role, params, n_features, random_state, n_jobs, shape, 'events')
