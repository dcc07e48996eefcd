"""``bench models --bundles``: the per-window timing of bundles (fastest of interleaved passes)."""

from __future__ import annotations

import math
import re

from gaze_object_detector.bench.models import _BundleTiming, bench_bundle, bench_bundles
from gaze_object_detector.resources import default_bundle_path

LINE = (r'(\d+) windows, fastest of 2 interleaved passes: features \(cells, events\) '
        r'([\d.]+) us \+ classifier and regressor ([\d.]+) us = ([\d.]+) us per window '
        r'wall clock.*, ([\d.]+) us CPU time')


def test_bench_bundle_reports_features_models_and_their_sum() -> None:
    text = bench_bundle(default_bundle_path(3), n_windows=40, repeats=2)
    m = re.search(LINE, text)
    assert m, text
    n, feat, models, total, cpu = (float(v) for v in m.groups())
    assert n >= 40 and feat > 0 and models > 0 and cpu > 0
    assert abs(feat + models - total) <= 0.11   # printed to 0.1 us
    assert 'eye-movement events' in text and "events' update per sample" in text


def test_bench_bundles_one_line_each_and_passes_keep_the_fastest() -> None:
    paths = [default_bundle_path(3), default_bundle_path(2)]
    lines = bench_bundles(paths, n_windows=30, repeats=2)
    assert [line.split(':')[0] for line in lines] == [f'bundle {p}' for p in paths]
    assert all(re.search(LINE, line) for line in lines), lines
    timing = _BundleTiming(paths[0], 30, 0)
    assert timing.best == [math.inf] * 4
    timing.one_pass()
    first = list(timing.best)
    timing.one_pass()
    assert all(0 < b <= f for b, f in zip(timing.best, first))
