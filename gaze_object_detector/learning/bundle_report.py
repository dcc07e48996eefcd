"""Tables about bundles: the model card (``bundle --card``) and the probe (``bundle --probe``).

The card reads only what ``train --cv K`` stored in a bundle's metadata; the probe runs the
fixation / scan streams of :mod:`gaze_object_detector.data.simulate.probe` through an
:class:`~gaze_object_detector.core.detector.OnlineDetector` at the bundle's own operating
point (its threshold and flag filter: the detector node's defaults). No ROS, no scikit-learn.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from gaze_object_detector.core.bundle import Bundle
from gaze_object_detector.core.detector import OnlineDetector
from gaze_object_detector.data.simulate import probe
import numpy as np

FILTER_COLUMN = 'filter on / off / tau (s), hysteresis'
CARD_COLUMNS = ('file', 'label', 'threshold', FILTER_COLUMN, 'majority', 'accuracy',
                'bal. acc.', 'AUC', 'precision', 'recall', 'frame majority', 'frame acc.',
                'frame bal. acc.', 'frame AUC', 'frame precision', 'frame recall',
                'filtered flag: frame bal. acc.', 'flips/min filtered flag (truth)',
                'MAE x 100 x, y, w, h')
PROBE_COLUMNS = ('file', 'threshold', FILTER_COLUMN,
                 'fixation: "object" (filtered / raw)', 'scan: "object" (filtered / raw)',
                 'goal')


def _header(columns: tuple[str, ...], left: int) -> list[str]:
    return ['| ' + ' | '.join(columns) + ' |',
            '|' + '|'.join('---' if i < left else '---:' for i in range(len(columns))) + '|']


def _threshold(bundle: Bundle) -> str:
    return 'score > 0.5 (model rule)' if bundle.threshold is None else f'{bundle.threshold:.3f}'


def _filter(bundle: Bundle) -> str:
    flt = bundle.flag_filter
    return (f"{flt['min_on_s']:g} / {flt['min_off_s']:g} / {flt['tau_s']:g}, "
            f"{flt['hysteresis']:g}")


def card_row(path: Path, bundle: Bundle) -> str:
    """Return the model card row of one bundle (its ``--cv`` figures, by recording)."""
    meta = bundle.metadata
    cv = meta.get('cv', {}).get('by_recording')
    chosen = meta.get('chosen_on', {})
    if not cv or 'at_threshold' not in chosen:
        return f'| `{path.name}` | no operating-point figures stored (train --cv) |'
    window, frame = chosen['at_threshold'], chosen['frame_at_threshold']

    def figures(m: dict[str, float]) -> list[str]:
        return [f'{100 * m[k]:.1f}' for k in ('majority', 'accuracy', 'balanced_accuracy')] \
            + [f"{m['roc_auc']:.3f}"] + [f'{100 * m[k]:.1f}' for k in ('precision', 'recall')]

    return ' | '.join([
        f'| `{path.name}`', meta.get('classifier', {}).get('label', 'window'),
        _threshold(bundle), _filter(bundle), *figures(window), *figures(frame),
        f"{100 * chosen['frame_balanced_accuracy']:.1f}",
        f"{chosen['flips_per_min']:.0f} ({chosen['truth_flips_per_min']:.0f})",
        ', '.join(f"{cv[f'mae100_{t}']:.1f}" for t in ('cx', 'cy', 'w', 'h')) + ' |'])


def card(bundles: dict[Path, Bundle]) -> str:
    """Return the model card table (models/README.md) of ``bundles``."""
    return '\n'.join(_header(CARD_COLUMNS, 2)
                     + [card_row(p, b) for p, b in bundles.items()])


def object_share(bundle: Bundle, kind: str, raw: bool = False, **where: Any) -> float:
    """Share of the evaluations of the probe stream ``kind`` whose flag reads "object".

    The bundle's threshold and flag filter (``raw``: no filter); every sample is evaluated
    once the first window is full. ``where``: ``at`` / ``depth_m`` of :func:`probe.stream`.
    """
    config = bundle.config
    t, xyz = probe.stream(kind, np.random.default_rng(probe.SEED), config.width,
                          config.height, **where)
    detector = OnlineDetector(bundle)   # no filter: the raw flag at the bundle's threshold
    if not raw:   # the node's defaults: the bundle's whole filter
        detector.set_operating(-1.0, bundle.flag_filter['min_on_s'],
                               bundle.flag_filter['min_off_s'])
    flags = [p.detection.detected for p in map(detector.push, t.tolist(), *xyz.T.tolist())
             if p.detection is not None]
    return float(np.mean(flags)) if flags else math.nan   # a window longer than the probe


def probe_row(path: Path, bundle: Bundle) -> str:
    """Return the probe row of one bundle."""
    shares = {k: (object_share(bundle, k), object_share(bundle, k, raw=True))
              for k in probe.KINDS}
    if any(math.isnan(v) for s in shares.values() for v in s):
        seconds = len(probe.stream(probe.KINDS[0], np.random.default_rng(probe.SEED))[0]) \
            / probe.RATE_HZ
        return ' | '.join([f'| `{path.name}`', _threshold(bundle), _filter(bundle),
                           *(['n/a'] * len(shares)),
                           f'n/a: the window (T={bundle.config.window} samples) is longer '
                           f'than the probe ({seconds:g} s) |'])
    met = all(probe.meets_goal(k, s[0]) for k, s in shares.items())
    return ' | '.join([f'| `{path.name}`', _threshold(bundle), _filter(bundle),
                       *(f'{100 * s[0]:.1f} % / {100 * s[1]:.1f} %' for s in shares.values()),
                       ('met' if met else 'not met') + ' |'])


def probe_table(bundles: dict[Path, Bundle]) -> str:
    """Return the probe table of ``bundles`` and the goal it checks."""
    goal = (f'goal: "object" in >= {probe.FIXATION_MIN_OBJECT:.0%} of the evaluations of '
            f'the fixation, <= {probe.SCAN_MAX_OBJECT:.0%} of the scan (filtered flag)')
    return '\n'.join(_header(PROBE_COLUMNS, 3)
                     + [probe_row(p, b) for p, b in bundles.items()] + ['', goal])
