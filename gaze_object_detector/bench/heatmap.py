"""``bench heatmap``: the online heatmap update against rebuilding the window, and batch speed."""

from __future__ import annotations

import time

from gaze_object_detector.core.heatmap import FeatureConfig, SlidingHeatmap
import numpy as np


def random_stream(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` uniformly random samples (t_ns, xyz) in a 1088 x 1080 image, 0.3-10 m deep."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.integers(4_000_000, 6_000_000, n)).astype(np.int64)
    xyz = np.column_stack([rng.uniform(0, 1088, n), rng.uniform(0, 1080, n),
                           rng.uniform(0.3, 10, n)])
    return t, xyz


def bench_heatmap(n_samples: int = 20000, seed: int = 0) -> str:
    """Cost of one online update vs rebuilding the window, and batch featurizer speed.

    Returns:
        A Markdown table; ratios are against the rebuild measured in the same run.
    """
    from gaze_object_detector.core.heatmap import cell_indices, featurize_arrays

    t, xyz = random_stream(n_samples, seed)
    lines = ['| config | push (us) | push + cells (us) | rebuild (us) | '
             'rebuild / (push + cells) | batch windows/s |',
             '|---|---:|---:|---:|---:|---:|']
    for dims, grid, window in ((2, 10, 100), (2, 10, 500), (3, 10, 100), (3, 10, 500),
                               (3, 50, 100), (3, 50, 500)):
        cfg = FeatureConfig(dims=dims, grid=grid, window=window)
        hm = SlidingHeatmap(cfg)
        for i in range(window):
            hm.push(int(t[i]), *xyz[i])
        m = min(n_samples - window, 5000) // 2
        samples = [(int(a), float(b), float(c), float(d))
                   for a, (b, c, d) in zip(t.tolist(), xyz.tolist())]
        start = time.perf_counter()
        for i in range(window, window + m):
            hm.push(*samples[i])
        push = (time.perf_counter() - start) / m * 1e6
        start = time.perf_counter()
        for i in range(window + m, window + 2 * m):
            hm.push(*samples[i])
            hm.shares()
        online = (time.perf_counter() - start) / m * 1e6
        reps = min(m, 500)
        start = time.perf_counter()
        for i in range(window, window + reps):
            cells = cell_indices(xyz[i - window + 1:i + 1], cfg)
            counts = np.bincount(cells, minlength=cfg.n_cells)
            _ = (counts / window).astype(np.float32)
        rebuild = (time.perf_counter() - start) / reps * 1e6
        frames = t[window::7]
        start = time.perf_counter()
        X, *_ = featurize_arrays(t, xyz, frames, cfg)
        batch = X.shape[0] / (time.perf_counter() - start)
        lines.append(f'| {cfg.describe()} | {push:.2f} | {online:.2f} | {rebuild:.1f} | '
                     f'{rebuild / online:.1f}x | {batch:,.0f} |')
    lines.append('')
    lines.append('push = one in-place update (increment one cell, decrement the evicted '
                 "one); push + cells = that plus the window's non-zero cells and shares as "
                 'the node hands them to a moments bundle (every shipped one: shares()); '
                 'rebuild = the window recomputed from its samples with NumPy (cell '
                 'indices, bincount, normalise), the cheapest non-incremental way.')
    lines.append(_push_alone(t, xyz, n_samples))
    return '\n'.join(lines)


def _push_alone(t: np.ndarray, xyz: np.ndarray, n_samples: int) -> str:
    cfg = FeatureConfig(dims=3, grid=50, window=500)
    hm = SlidingHeatmap(cfg)
    start = time.perf_counter()
    for i in range(n_samples):
        hm.push(int(t[i]), xyz[i, 0], xyz[i, 1], xyz[i, 2])
    push = (time.perf_counter() - start) / n_samples * 1e6
    start = time.perf_counter()
    for _ in range(1000):
        hm.sparse()
    sparse_us = (time.perf_counter() - start) / 1000 * 1e6
    return (f'push alone ({cfg.describe()}): {push:.2f} us; sparse() of a full window: '
            f'{sparse_us:.1f} us')
