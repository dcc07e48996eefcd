"""``bench node``'s input: a fixation every shipped bundle detects, with the expected answers."""

from gaze_object_detector.bench.node import fixation_stream
from gaze_object_detector.core.bundle import load_bundle
from gaze_object_detector.core.detector import OnlineDetector
from gaze_object_detector.resources import default_bundle_path
import pytest


@pytest.mark.parametrize('dims', [3, 2])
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
