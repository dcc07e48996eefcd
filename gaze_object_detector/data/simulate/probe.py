"""The fixation / scan probe: two synthetic gaze streams a useful bundle must tell apart.

* **fixation**: 3 s at (500, 520) px of a 1088 x 1080 image (the same share of other image
  sizes), 1.5 m away, with 0.3 deg Gaussian fixational noise and 0.02 m depth noise;
* **scan**: 3 s of a new random point anywhere in the image every 0.2 s, 2-12 m away, with
  the same 0.3 deg noise;

both at 200 Hz, stamps from 20 s. The goal: the published flag reads "object" in at least
:data:`FIXATION_MIN_OBJECT` of the evaluations during the fixation and in at most
:data:`SCAN_MAX_OBJECT` during the scan. ``test/test_node_goals.py`` runs the probe over DDS
with the shipped bundle; ``gaze-object-detector bundle --probe`` runs it without DDS
(:class:`~gaze_object_detector.core.detector.OnlineDetector`, the node's default operating
point). Pure NumPy.
"""

from __future__ import annotations

from gaze_object_detector.core.errors import SimulationError
from gaze_object_detector.data.simulate.camera import camera, PUPIL_INVISIBLE
from gaze_object_detector.resources import CAMERA_BUNDLES
import numpy as np

KINDS = ('fixation', 'scan')
#: Share of evaluations reading "object": at least this during the fixation ...
FIXATION_MIN_OBJECT = 0.7
#: ... and at most this during the scan.
SCAN_MAX_OBJECT = 0.3
RATE_HZ = 200
START_NS = 20_000_000_000
#: The seed of the streams the node test and ``bundle --probe`` use.
SEED = 13


def _px_per_deg(width: int, height: int) -> float:
    """Pixels per degree of the camera of that image size (else the Invisible's, scaled)."""
    name = CAMERA_BUNDLES.get((width, height), (None, ''))[0]
    if name is None:
        return PUPIL_INVISIBLE.px_per_deg * width / PUPIL_INVISIBLE.width
    return camera(name).px_per_deg


#: Where the fixation is, as shares of the image width and height (500, 520 px of 1088 x 1080).
FIXATION_AT = (500.0 / 1088.0, 520.0 / 1080.0)
#: How far away it is (m); its depth noise is 0.02 m at 1.5 m, proportional to the depth.
FIXATION_DEPTH_M = 1.5


def stream(kind: str, rng: np.random.Generator, width: int = PUPIL_INVISIBLE.width,
           height: int = PUPIL_INVISIBLE.height, seconds: float = 3.0,
           at: tuple[float, float] = FIXATION_AT, depth_m: float = FIXATION_DEPTH_M
           ) -> tuple[np.ndarray, np.ndarray]:
    """Return the probe's stamps (int64 ns) and gaze x, y (px), z (m) of ``kind``.

    ``at`` and ``depth_m`` move the fixation (the defaults are the probe's); the scan
    ignores them.

    Raises:
        SimulationError: ``kind`` is not one of :data:`KINDS`, or ``depth_m`` <= 0.
    """
    n = int(seconds * RATE_HZ)
    t = START_NS + (1_000_000_000 // RATE_HZ) * np.arange(n, dtype=np.int64)
    noise = 0.3 * _px_per_deg(width, height)
    if kind == 'fixation':
        if not depth_m > 0:
            raise SimulationError(f'probe: depth_m must be > 0, got {depth_m!r}')
        centre = np.array([at[0] * width, at[1] * height])
        xy = centre + rng.normal(0.0, noise, (n, 2))
        depth_sd = 0.02 * depth_m / FIXATION_DEPTH_M
        return t, np.column_stack([xy, depth_m + rng.normal(0.0, depth_sd, n)])
    if kind != 'scan':
        raise SimulationError(f'probe: unknown stream {kind!r}; known: {KINDS}')
    k = np.arange(n) // int(0.2 * RATE_HZ)
    points = np.column_stack([rng.uniform(0, width, k[-1] + 1),
                              rng.uniform(0, height, k[-1] + 1),
                              rng.uniform(2.0, 12.0, k[-1] + 1)])
    xyz = points[k]
    xyz[:, :2] += rng.normal(0.0, noise, (n, 2))
    return t, xyz


def meets_goal(kind: str, share: float) -> bool:
    """Whether ``share`` of "object" evaluations meets the probe's goal for ``kind``."""
    return share >= FIXATION_MIN_OBJECT if kind == 'fixation' else share <= SCAN_MAX_OBJECT
