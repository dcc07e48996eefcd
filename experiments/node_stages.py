"""Time the stages of the detector's per-sample path, samples arriving apart as at 200 Hz.

For each ``--model`` (default: the shipped 2D and 3D bundles of Pupil Invisible, both
``events_moments`` + ``moments`` forests) a gaze stream goes through an
:class:`~gaze_object_detector.core.detector.OnlineDetector`'s parts one sample at a time:
heatmap push, event push, the window's cells (``core.detector.window_cells``, what
``OnlineDetector.evaluate`` runs: ``SlidingHeatmap.shares()`` for moments forests), its
event features, then ``Bundle.predict_window`` split at the flag decision (window summary +
classifier, then the regressor, run here for every window). The stream of a 3D bundle is
the bench's fixation (``bench node``); a 2D bundle gets the valid gaze of a simulated walk
(1 minute, seed 0: fixations, saccades, objects and none; looped), since the shipped 2D
classifiers are position-free, read eye movements and detect no static fixation. Sample
stamps are 5 ms apart. With ``--gap-ms`` (default 5) the process sleeps between samples, as
the node does between messages at 200 Hz: the code then runs cold, which is what the node's
latency sees (several times the cost of a tight loop, ``--gap-ms 0``). Prints the median
per stage in microseconds, then the median of ``OnlineDetector.push`` of an evaluated
sample as a whole (the node's call: the stages plus the schedule, the result, and the box
only for a detected window), timed in a run of its own. ``--whole-only`` times only that
(it needs nothing newer than ``push`` returning what happened, so it also runs against an
older checkout on ``PYTHONPATH``). ``--fallback`` (a 3D ``--model``) also times the node's
call with the depth fallback
(:class:`~gaze_object_detector.core.depth_fallback.DepthFallback` with the shipped 2D
sibling, both windows fed, the 3D one in use: the stream's depth made to vary) and with
the stream's depth taken away (the 2D one in use, the 3D one rejecting every sample),
each in rounds alternating with the plain ``OnlineDetector`` (its ratio to it).

    python experiments/node_stages.py [--model BUNDLE.npz ...] [--samples 1500] [--gap-ms 5]
                                  [--whole-only] [--fallback]
"""

from __future__ import annotations

import argparse
import functools
import time

from gaze_object_detector.bench.node import fixation_stream
from gaze_object_detector.core.bundle import load_bundle
from gaze_object_detector.core.detector import OnlineDetector
from gaze_object_detector.resources import default_bundle_path
import numpy as np

STAGES = ('heatmap push', 'events push', 'window cells', 'event features',
          'summary + classifier', 'regressor')


@functools.lru_cache(maxsize=None)
def gaze_stream(model: str) -> tuple[np.ndarray, str]:
    """Return the gaze (n, 3) fed to the bundle ``model`` and what it is (see the module)."""
    from gaze_object_detector.data.simulate.dataset import simulate_recordings

    bundle = load_bundle(model)
    if bundle.config.dims == 3:
        return fixation_stream(bundle)[0], 'the bench fixation'
    rec = simulate_recordings(1, minutes=1.0, subjects=1, seed=0)[0]
    xyz = rec.gaze_xyz[np.isfinite(rec.gaze_xyz).all(axis=1)]
    return xyz, f'a simulated walk ({len(xyz)} valid samples, looped)'


def stage_times(model: str, samples: int, gap_s: float) -> dict[str, float]:
    """Return the median time (us) of each stage over the evaluated samples."""
    from gaze_object_detector.core.detector import window_cells

    bundle = load_bundle(model)
    xyz, _ = gaze_stream(model)
    online = OnlineDetector(bundle)
    heatmap, events = online.heatmap, online.events
    times: dict[str, list[int]] = {name: [] for name in STAGES}
    clock = time.perf_counter_ns
    decided = [0]

    def decide(raw: bool, score: float) -> bool:
        decided[0] = clock()
        return True   # the regressor always runs, as for a detected window

    warm = bundle.config.window + 100
    for i in range(samples + warm):
        if gap_s and i >= warm:
            time.sleep(gap_s)
        t = 10**12 + i * 5_000_000
        x, y, z = (float(v) for v in xyz[i % len(xyz)])
        marks = [clock()]
        heatmap.push(t, x, y, z)
        marks.append(clock())
        if events is not None:
            events.push(t, x, y, z)
        marks.append(clock())
        idx, val = window_cells(heatmap, bundle)
        marks.append(clock())
        features = None if events is None else events.features()
        marks.append(clock())
        bundle.predict_window(idx, val, features, None, decide)
        marks += [decided[0], clock()]
        if i >= warm:
            for name, a, b in zip(STAGES, marks, marks[1:]):
                times[name].append(b - a)
    return {name: float(np.median(v)) / 1e3 for name, v in times.items()}


def push_time(model: str, samples: int, gap_s: float) -> float:
    """Return the median time (us) of ``OnlineDetector.push`` of an evaluated sample."""
    bundle = load_bundle(model)
    return _push_median(lambda: OnlineDetector(bundle), gaze_stream(model)[0], samples, gap_s,
                        bundle.config.window + 100)


def _push_median(make, xyz: np.ndarray, samples: int, gap_s: float, warm: int) -> float:
    """Return the median time (us) of ``make().push`` of an evaluated sample."""
    online = make()
    clock = time.perf_counter_ns
    times = []
    for i in range(samples + warm):
        if gap_s and i >= warm:
            time.sleep(gap_s)
        x, y, z = (float(v) for v in xyz[i % len(xyz)])
        start = clock()
        pushed = online.push(10**12 + i * 5_000_000, x, y, z)
        took = clock() - start
        if i >= warm and pushed.detection is not None:
            times.append(took)
    return float(np.median(times)) / 1e3


def fallback_times(model: str, samples: int, gap_s: float,
                   rounds: int = 5) -> dict[str, tuple[float, float]]:
    """Return (plain, with the fallback) medians (us) of ``push``, per stream kind."""
    from gaze_object_detector.core.depth_fallback import DepthFallback
    from gaze_object_detector.resources import fallback_bundle_for

    bundle = load_bundle(model)
    cfg = bundle.config
    sibling = load_bundle(fallback_bundle_for('', cfg.width, cfg.height))
    xyz, _, _ = fixation_stream(bundle)
    varying = xyz.copy()
    varying[:, 2] = np.exp(np.random.default_rng(0).normal(0.3, 0.4, len(xyz)))
    none = xyz.copy()
    none[:, 2] = np.nan
    warm = cfg.window + 600   # past the watch's warm-up (about 460 samples)
    out = {}
    for name, stream, plain in (('3D in use (depth varies)', varying, bundle),
                                ('2D in use (no depth)', none, sibling)):
        pairs = []
        for _ in range(rounds):
            pairs.append((
                _push_median(lambda: OnlineDetector(plain), stream, samples, gap_s, warm),
                _push_median(lambda: DepthFallback(OnlineDetector(bundle),
                                                   OnlineDetector(sibling)),
                             stream, samples, gap_s, warm)))
        out[name] = (float(np.median([p[0] for p in pairs])),
                     float(np.median([p[1] for p in pairs])))
    return out


def main() -> None:
    """Print the stage medians."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--model', nargs='+',
                        default=[str(default_bundle_path(2)), str(default_bundle_path(3))])
    parser.add_argument('--samples', type=int, default=1500)
    parser.add_argument('--gap-ms', type=float, default=5.0)
    parser.add_argument('--whole-only', action='store_true')
    parser.add_argument('--fallback', action='store_true')
    args = parser.parse_args()
    for model in args.model:
        print(f'{model}, {gaze_stream(model)[1]}:')
        _report(model, args)


def _report(model: str, args: argparse.Namespace) -> None:
    """Print one bundle's figures."""
    if args.fallback:
        for name, (plain, both) in fallback_times(model, args.samples,
                                                  args.gap_ms / 1e3).items():
            print(f'{args.samples} samples, {args.gap_ms:g} ms apart, {name}: push {plain:.1f} '
                  f'us plain, {both:.1f} us with the fallback ({both / plain:.2f}x; medians '
                  'of 5 alternating rounds)')
        return
    if args.whole_only:
        whole = push_time(model, args.samples, args.gap_ms / 1e3)
        print(f'{args.samples} samples, {args.gap_ms:g} ms apart: OnlineDetector.push '
              f'{whole:.1f} us (median)')
        return
    medians = stage_times(model, args.samples, args.gap_ms / 1e3)
    print(f'{args.samples} samples, {args.gap_ms:g} ms apart, median us per stage:')
    for name, value in medians.items():
        print(f'  {name:22s} {value:8.1f}')
    print(f'  {"total":22s} {sum(medians.values()):8.1f}')
    whole = push_time(model, args.samples, args.gap_ms / 1e3)
    print(f'OnlineDetector.push as a whole (a run of its own): {whole:8.1f}')


if __name__ == '__main__':
    main()
