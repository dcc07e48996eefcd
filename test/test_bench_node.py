"""``bench node``'s input: a fixation the shipped 3D bundle detects, with the expected answers."""

from gaze_object_detector.bench.node import fixation_stream
from gaze_object_detector.core.bundle import load_bundle
from gaze_object_detector.core.detector import OnlineDetector
from gaze_object_detector.core.errors import GazeDetectorError
from gaze_object_detector.resources import default_bundle_path
import pytest


# The shipped 2D bundle (position-free) reads no steady fixation as "object" (the fixation
# goal it misses: docs/results.md, section 13), so the bench has no fixation to time with it.
MISSED_2D = pytest.mark.xfail(raises=GazeDetectorError, strict=True,
                              reason='the 2D bundle detects no fixation')


@pytest.mark.parametrize('dims', [3, pytest.param(2, marks=MISSED_2D)])
def test_fixation_stream_is_detected_online_as_offline(dims):
    bundle = load_bundle(default_bundle_path(dims))
    n = 1024
    xyz, centre, detected = fixation_stream(bundle, n=n)
    assert xyz.shape == (n, 3) and detected.shape == (n,) and detected[::97].all()
    # The node's path (OnlineDetector, no flag filter) gives the same flags on the loop.
    online = OnlineDetector(bundle)
    flags = {}
    for i in range(2 * n):
        det = online.push(i * 5_000_000, *xyz[i % n]).detection
        if det is not None and i >= n:
            flags[i - n] = det.detected
    assert [flags[r] for r in sorted(flags)] == detected[sorted(flags)].tolist()


def test_summary_pairs_each_round_with_its_own_echo():
    from gaze_object_detector.bench.node_summary import paired_gaps, summary
    from gaze_object_detector.bench.rates import RateResult

    rows = []
    for k, (echo, det) in enumerate([(1.2, 1.6), (2.0, 2.3), (1.4, 2.4)]):
        rows += [RateResult('echo', 200.0, 600, 600, echo, 3.0, pass_=k),
                 RateResult('detector', 200.0, 600, 600, det, 3.0, pass_=k),
                 RateResult('detector', 1000.0, 600, 600, 9.0, 9.0, pass_=k)]
    gaps = paired_gaps(rows)
    assert gaps == pytest.approx([0.4, 0.3, 1.0])
    text = '\n'.join(summary(rows))
    # the medians' difference (2.3 - 1.4) and the paired median (0.4) both stand there
    assert '+0.900 ms (goal <= +0.5)' in text and 'median +0.400 ms' in text
