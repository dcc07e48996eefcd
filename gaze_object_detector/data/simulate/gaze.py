"""Scenario-independent gaze dynamics: sample timing, fixations and saccades, tracker error.

A scenario (see :mod:`.scenarios`) says *where* the eye aims next and how the scene moves;
this module turns that into gaze samples the way every eye tracker of the simulator does:

- timing: a 250 Hz clock with every fifth tick missing (the 4-4-4-8 ms pattern of the real
  Pupil Invisible export) plus jitter, i.e. 200 Hz on average; scene frames at 30 Hz with
  about 3 ms jitter;
- fixations (log-normal durations, scaled per episode kind by the scenario) and saccades
  (main sequence ``21 ms + 2.2 ms/deg``, minimum-jerk profile, landing error 5% of the
  amplitude); a fixated point moves with the scene (pursuit / VOR inside a fixation);
- tracker error: a per-recording calibration offset, a slow smooth drift and white noise
  (the depth the tracker reports is the depth model's, :mod:`.depth`);
- blinks (Poisson, log-normal duration) and tracking drop-outs, whose samples are NaN.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
import math
from typing import Any, Protocol

from gaze_object_detector.data.simulate.camera import Camera
from gaze_object_detector.data.simulate.subjects import SubjectProfile
import numpy as np

CLOCK_HZ = 250.0
FRAME_HZ = 30.0


class Episode(Protocol):
    """What the eye-movement loop reads of a scenario's episode."""

    kind: str
    t0: float
    t1: float
    v: float
    first_fix: float


class Motion(Protocol):
    """Where a world point seen at ``p0`` (px), ``d0`` (m) at time ``t0`` is at time ``t``."""

    def point(self, p0: Any, d0: Any, v: Any, t0: Any, t: Any) -> tuple[np.ndarray, np.ndarray]:
        """Image position (..., 2) and distance at ``t``."""


#: ``target(rng, episode, motion, t, here, state) -> (point px, distance m)``.
Target = Callable[[np.random.Generator, Any, Any, float, np.ndarray, dict[str, Any]],
                  tuple[np.ndarray, float]]


def min_jerk(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk position profile on progress ``s`` in [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


def lognormal(rng: np.random.Generator, median: float, sigma: float, lo: float,
              hi: float) -> float:
    """One log-normal draw, clipped to ``[lo, hi]``."""
    return float(np.clip(median * math.exp(sigma * rng.normal()), lo, hi))


def split_seconds(total: float,
                  draw: Callable[[], tuple[str, float]]) -> list[tuple[str, float]]:
    """Fill ``total`` seconds with ``draw()``'s ``(kind, seconds)`` parts, the last cut short.

    A part shorter than 0.3 s is added to the one before it.
    """
    parts: list[tuple[str, float]] = []
    left = float(total)
    while left > 1e-9:
        kind, drawn = draw()
        duration = min(drawn, left)
        if duration < 0.3 and parts:
            parts[-1] = (parts[-1][0], parts[-1][1] + duration)
        else:
            parts.append((kind, duration))
        left -= duration
    return parts


def on_grid(values: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """Rows of ``values`` (sampled on a 1 kHz grid from 0 s) at times ``t``, interpolated.

    Linear between neighbouring rows; times outside the grid take its first or last row.
    Returns shape ``t.shape + values.shape[1:]``.
    """
    u = np.clip(np.asarray(t, dtype=np.float64) * 1e3, 0.0, len(values) - 1.0)
    i = np.minimum(u.astype(np.int64), len(values) - 2)
    frac = (u - i)[..., None]
    return values[i] * (1.0 - frac) + values[i + 1] * frac


def lowpass(rng: np.random.Generator, n: int, dt: float, tau: float, sd: float,
            order: int = 1) -> np.ndarray:
    """Gaussian noise (n,) low-passed by ``order`` (1 or 2) AR(1) stages, stationary sd ``sd``.

    Order 1 is an Ornstein-Uhlenbeck process (rough); order 2 is smooth, with velocity sd
    about ``sd / tau``.
    """
    from scipy.signal import lfilter

    a = math.exp(-dt / tau)
    var = 1.0 / (1.0 - a * a) if order == 1 else (1.0 + a * a) / (1.0 - a * a) ** 3
    burn = int(5 * order * tau / dt)                # start in the stationary state
    x = rng.normal(0.0, sd / math.sqrt(var), n + burn)
    for _ in range(order):
        x = lfilter([1.0], [1.0, -a], x)
    return x[burn:]


def gaze_times(rng: np.random.Generator, start_ns: int, seconds: float) -> np.ndarray:
    """Sample times: a 250 Hz clock with every fifth tick missing, plus jitter (200 Hz)."""
    ticks = np.arange(int(seconds * CLOCK_HZ) + 1)
    ticks = ticks[(ticks + int(rng.integers(5))) % 5 != 4]
    t = ticks * (1e9 / CLOCK_HZ)
    jitter = rng.normal(0.0, 0.1e6, len(t))
    wide = rng.random(len(t)) < 0.003
    jitter[wide] += rng.normal(0.0, 1.0e6, int(wide.sum()))
    return np.sort(start_ns + np.round(t + jitter).astype(np.int64))


def scene_frames(rng: np.random.Generator, seconds: float, last_s: float) -> np.ndarray:
    """Scene frame times (seconds) at 30 Hz with about 3 ms jitter, up to ``last_s``."""
    steps = np.clip(rng.normal(1 / FRAME_HZ, 3e-3, int(seconds * FRAME_HZ) + 10), 0.023, 0.045)
    frames_s = rng.uniform(0, 1 / FRAME_HZ) + np.cumsum(steps) - steps[0]
    return frames_s[frames_s <= last_s]


def runs(rng: np.random.Generator, seconds: float, rate_hz: float, median_s: float,
         sigma: float, lo: float, hi: float) -> np.ndarray:
    """Poisson-placed intervals (k, 2) in seconds with log-normal durations."""
    k = int(rng.poisson(max(rate_hz, 0.0) * seconds))
    starts = np.sort(rng.uniform(0.0, seconds, k))
    durations = np.clip(median_s * np.exp(sigma * rng.normal(size=k)), lo, hi)
    return np.stack([starts, starts + durations], axis=1)


def target_at(ep: Episode, motion: Motion, p: np.ndarray, d: float, t: float,
              t_land: float) -> tuple[np.ndarray, float]:
    """Move a target chosen at time t to where that world point is at t_land."""
    if t_land == t:
        return p, d
    pos, dist = motion.point(p, np.float64(d), np.float64(ep.v), np.float64(t),
                             np.float64(t_land))
    return pos, float(dist)


def _saccade(amp_px: float, t: float, ep: Episode, cam: Camera) -> tuple[float, float]:
    """Duration (s, main sequence) and amplitude (deg) of a saccade of ``amp_px``."""
    amp = amp_px / cam.px_per_deg
    sacc = min((21.0 + 2.2 * amp) / 1000.0, 0.15, 0.4 * (ep.t1 - t))
    return (0.0 if amp < 0.3 else sacc), amp


def eye_movements(rng: np.random.Generator, episodes: Sequence[Episode], motion: Motion,
                  profile: SubjectProfile, target: Target, fix_factor: Mapping[str, float],
                  cam: Camera) -> dict[str, np.ndarray]:
    """Fixations (one per saccade, the saccade ends where the fixation starts)."""
    rows: list[tuple[float, ...]] = []
    prev: tuple[np.ndarray, float, float, float] | None = None   # p0, d0, v, t0
    state: dict[str, Any] = {}
    for e, ep in enumerate(episodes):
        t = ep.t0
        first = True
        while ep.t1 - t > 0.02 or first:
            here = (np.array([cam.width / 2, cam.height / 2]) if prev is None else
                    motion.point(prev[0], np.float64(prev[1]), np.float64(prev[2]),
                                 np.float64(prev[3]), np.float64(t))[0])
            p, d = target(rng, ep, motion, t, here, state)
            amp_px = 0.0 if prev is None else float(np.hypot(*(p - here)))
            sacc, amp = (0.0, 0.0) if prev is None else _saccade(amp_px, t, ep, cam)
            s0 = t
            if first and rows:    # the saccade into an episode ends as the episode starts
                s0 = max(t - sacc, min(rows[-1][1] + 0.1, t))
                rows[-1] = (*rows[-1][:2], s0, *rows[-1][3:])
            start = s0 + sacc
            if prev is not None:
                p, d = target_at(ep, motion, p, d, t, start)
                p = p + rng.normal(0, 0.05 * amp_px, 2)       # landing error
            factor = fix_factor[ep.kind]
            sigma = 0.4 if factor > 2 else profile.fixation_sigma
            duration = lognormal(rng, profile.fixation_median_s * factor, sigma, 0.06, 6.0)
            end = min(start + duration, ep.t1)
            if ep.t1 - end < 0.1:
                end = ep.t1
            rows.append((s0, start, end, float(p[0]), float(p[1]), d, ep.v, amp, e))
            if first:
                ep.first_fix = start
            prev = (p, d, ep.v, start)
            t, first = end, False
    cols = np.array(rows, dtype=np.float64)
    return {'sacc_start': cols[:, 0], 'start': cols[:, 1], 'end': cols[:, 2],
            'p0': cols[:, 3:5], 'd0': cols[:, 5], 'v': cols[:, 6], 'amplitude': cols[:, 7],
            'episode': cols[:, 8].astype(np.int64)}


def fill(motion: Motion, fix: dict[str, np.ndarray], ts: np.ndarray) -> np.ndarray:
    """Noise-free gaze (n, 3) at sample times ts (seconds): fixations and saccades."""
    i = np.minimum(np.searchsorted(fix['end'], ts, side='right'), len(fix['end']) - 1)

    def at(j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return motion.point(fix['p0'][j], fix['d0'][j], fix['v'][j], fix['start'][j], ts)

    pos, depth = at(i)
    span = fix['start'][i] - fix['sacc_start'][i]
    in_sacc = (ts < fix['start'][i]) & (span > 0) & (i > 0)
    if in_sacc.any():
        prev_pos, prev_depth = at(np.maximum(i - 1, 0))
        progress = (ts - fix['sacc_start'][i]) / np.where(span > 0, span, 1.0)
        s = np.where(in_sacc, min_jerk(progress), 1.0)
        pos = prev_pos + (pos - prev_pos) * s[:, None]
        depth = prev_depth + (depth - prev_depth) * s
    return np.column_stack([pos, depth])


def tracker_error(rng: np.random.Generator, xyz: np.ndarray, profile: SubjectProfile,
                  scale: float = 1.0) -> np.ndarray:
    """Add calibration offset, drift and noise to x, y of ``xyz`` in place; return the offset.

    The depth (``xyz[:, 2]``) is the depth model's (:mod:`.depth`), applied after this.

    The profile's pixels are the reference camera's; ``scale`` (``Camera.scale``) turns them
    into the simulated camera's, so the error is the same visual angle on every camera.
    """
    n = len(xyz)
    offset = (np.asarray(profile.offset_px) * scale
              + rng.normal(0, profile.offset_sd_px * scale, 2))
    for axis in (0, 1):
        xyz[:, axis] += offset[axis] + lowpass(rng, n, 0.005, 1.5, profile.drift_px * scale, 2)
    xyz[:, :2] += rng.normal(0, profile.noise_px * scale, (n, 2))
    return offset


def blink_and_drop(rng: np.random.Generator, xyz: np.ndarray, ts: np.ndarray, seconds: float,
                   profile: SubjectProfile,
                   outdoor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Blank blinks and drop-outs (half of them indoors) in place; return both (k, 2) in s."""
    n = len(ts)
    blinks = runs(rng, seconds, profile.blink_rate_hz, 0.22, 0.35, 0.08, 0.6)
    drops = runs(rng, seconds, 2 * profile.dropout_rate_hz, 0.25, 1.0, 0.02, 5.0)
    at_start = np.minimum(np.searchsorted(ts, drops[:, 0]), n - 1)
    drops = drops[outdoor[at_start] | (rng.random(len(drops)) < 0.5)]   # indoors: half
    for lo, hi in np.concatenate([blinks, drops]):
        xyz[np.searchsorted(ts, lo):np.searchsorted(ts, hi)] = np.nan
    return blinks, drops
