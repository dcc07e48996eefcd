"""The ``walk`` scenario: subjects walking freely indoors and outdoors (the paper's study).

How a recording's timeline is made (all randomness from the recording's generator):

1. Episodes: optional calibration phase (a marker at the image centre, the subject walking
   backwards away from it), then looked-at **objects** (annotated, with a box on every scene
   frame) alternating with no-object periods made of **walk** (gaze on the path ahead and on
   far points, the image flowing with forward motion), **scan** (short fixations, larger
   saccades) and **unlabelled** episodes (an object-like thing fixated exactly like an
   object, but the annotators gave it no box); optional validation phase at the end. Object
   time is allocated so that ``object_share`` of the scene frames hold a box (per recording
   jittered by about 12%).
2. Objects come from :data:`CATALOGUE` of physical sizes (indoor/outdoor). An apparent size
   is drawn from a log-normal calibrated to the paper's box table, the distance follows as
   ``focal * physical / apparent`` (clipped to a range plausible for the object), so depth
   and box size agree. While the subject walks (speed ``v``) an object at distance
   ``d(t) = d0 - v t`` grows and drifts away from the focus of expansion; head turns (and a
   turn that brings a new object towards the centre) and the walking bob translate the whole
   image. Small smooth head movements move gaze and boxes together.

The gaze dynamics themselves (fixations, saccades, noise, blinks, timing) are the
scenario-independent :mod:`..gaze`. See docs/simulator.md for every modelling choice.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from gaze_object_detector.data.simulate.camera import Camera
from gaze_object_detector.data.simulate.gaze import (lognormal, lowpass, min_jerk, on_grid,
                                                     split_seconds)
from gaze_object_detector.data.simulate.subjects import SubjectProfile
import numpy as np

CAMERA_HEIGHT_M = 1.6
PROTOCOL_MAX_S = 12.0
KINDS = ('calibration', 'object', 'unlabelled', 'walk', 'scan', 'validation')
PROTOCOL_KINDS = ('calibration', 'validation')

# name, width m, height m, min distance m, max distance m, indoor weight, outdoor weight
CATALOGUE: tuple[tuple[str, float, float, float, float, float, float], ...] = (
    ('person', 0.5, 1.7, 1.0, 25.0, 2.0, 2.5),
    ('door', 0.95, 2.05, 1.0, 15.0, 2.0, 1.0),
    ('poster', 0.6, 0.85, 0.6, 8.0, 3.0, 1.0),
    ('screen', 0.6, 0.36, 0.5, 6.0, 2.5, 0.0),
    ('sign', 0.45, 0.35, 0.8, 20.0, 2.0, 2.0),
    ('plant', 0.5, 0.9, 0.6, 8.0, 1.5, 1.0),
    ('chair', 0.5, 0.9, 0.6, 8.0, 2.0, 0.5),
    ('bin', 0.4, 0.75, 0.6, 10.0, 1.0, 1.0),
    ('fire extinguisher', 0.2, 0.55, 0.5, 6.0, 1.0, 0.0),
    ('cup', 0.09, 0.11, 0.3, 1.5, 1.0, 0.0),
    ('book', 0.17, 0.24, 0.3, 2.0, 1.0, 0.0),
    ('phone', 0.075, 0.155, 0.25, 1.0, 1.0, 0.5),
    ('window', 1.2, 1.4, 1.0, 15.0, 1.0, 1.0),
    ('table', 1.4, 0.75, 0.8, 10.0, 1.5, 0.5),
    ('vending machine', 0.9, 1.8, 1.0, 12.0, 0.7, 0.0),
    ('bicycle', 1.75, 1.05, 1.0, 20.0, 0.0, 2.0),
    ('car', 4.3, 1.5, 2.0, 40.0, 0.0, 2.5),
    ('bench', 1.6, 0.85, 1.0, 15.0, 0.5, 1.5),
    ('tree', 4.0, 7.0, 4.0, 60.0, 0.0, 1.5),
    ('lamp post', 0.25, 4.5, 2.0, 40.0, 0.0, 0.7),
)


@dataclasses.dataclass
class Episode:
    """One episode of the timeline and, for object-like kinds, its object."""

    kind: str
    t0: float
    t1: float
    outdoor: bool = False
    v: float = 0.0                     # forward speed m/s (negative: walking backwards)
    label: str = ''
    size_m: tuple[float, float] = (0.0, 0.0)
    c0: tuple[float, float] = (0.0, 0.0)
    d0: float = 0.0
    first_fix: float = math.nan


def place_object(rng: np.random.Generator, ep: Episode, options: dict[str, Any], cam: Camera,
                 marker: bool = False) -> None:
    """Give an object-like episode its object: category, physical size, distance, place."""
    k = cam.scale                     # the pixel constants are the Pupil Invisible's
    if marker:
        ep.label, ep.size_m, ep.d0 = 'marker', (0.2, 0.2), float(rng.uniform(0.9, 1.2))
        ep.c0 = (cam.principal[0] + rng.normal(0, 15 * k),
                 cam.principal[1] + rng.normal(0, 15 * k))
        return
    weights = np.array([c[6] if ep.outdoor else c[5] for c in CATALOGUE])
    name, w_m, h_m, d_lo, d_hi, _, _ = CATALOGUE[rng.choice(len(CATALOGUE),
                                                            p=weights / weights.sum())]
    scale, aspect = math.exp(0.15 * rng.normal()), math.exp(0.1 * rng.normal())
    w_m, h_m = w_m * scale * aspect, h_m * scale / aspect
    size_px = options['size_median_px'] * k * math.exp(options['size_sigma'] * rng.normal())
    ep.label, ep.size_m = name, (w_m, h_m)
    ep.d0 = float(np.clip(cam.focal_px * math.sqrt(w_m * h_m) / size_px, d_lo, d_hi))
    ep.c0 = (float(np.clip(rng.normal(cam.width / 2, 160 * k), 30 * k, cam.width - 30 * k)),
             float(np.clip(rng.normal(cam.height / 2 - 20 * k, 120 * k), 30 * k,
                           cam.height - 30 * k)))
    if ep.v > 0:   # approach, but the object at most grows 1.8 times (then one turns away)
        ep.v = min(ep.v, (ep.d0 - max(0.3, 0.55 * ep.d0)) / max(ep.t1 - ep.t0, 1e-3))


def _dwells(rng: np.random.Generator, profile: SubjectProfile, t_obj: float) -> list[float]:
    """Draw the durations of the object episodes, summing to ``t_obj``."""
    dwells: list[float] = []
    while sum(dwells) < t_obj - 1e-9:
        dwells.append(lognormal(rng, profile.dwell_median_s, 0.7, 0.3, 12.0))
    if dwells:
        dwells[-1] -= sum(dwells) - t_obj
        if dwells[-1] < 0.25 and len(dwells) > 1:
            dwells[-2] += dwells.pop()
    return dwells


def _gap_parts(rng: np.random.Generator, profile: SubjectProfile,
               gap: float) -> list[tuple[str, float]]:
    """Split one gap between objects into no-object episodes (walk, scan, unlabelled)."""
    def draw() -> tuple[str, float]:
        kind = str(rng.choice(['walk', 'scan', 'unlabelled'], p=[0.4, 0.3, 0.3]))
        median = profile.dwell_median_s if kind == 'unlabelled' else 2.0
        return kind, lognormal(rng, median, 0.6, 0.3, 8.0)

    return split_seconds(gap, draw)


def protocol_seconds(seconds: float) -> float:
    """Return the longest a protocol phase (calibration or validation) may take."""
    return PROTOCOL_MAX_S * min(1.0, 0.15 * seconds / PROTOCOL_MAX_S)


def plan(rng: np.random.Generator, profile: SubjectProfile, seconds: float, share: float,
         options: dict[str, Any], cam: Camera) -> list[Episode]:
    """Plan the episode timeline (seconds from the start of the recording)."""
    scale = min(1.0, 0.15 * seconds / PROTOCOL_MAX_S)
    proto = float(rng.uniform(8.0, PROTOCOL_MAX_S)) * scale
    proto = proto if options['protocol'] else 0.0
    free = seconds - 2 * proto
    jitter = math.exp(options['share_jitter'] * rng.normal())
    t_obj = min(share * jitter, 1.0) * seconds
    t_obj = min(t_obj, free) if share > 0 else 0.0
    dwells = _dwells(rng, profile, t_obj)
    gaps = rng.dirichlet(np.full(len(dwells) + 1, 1.5)) * (free - t_obj)
    out_len = options['outdoor_fraction'] * free
    out_start = proto + float(rng.uniform(0.0, max(free - out_len, 0.0)))
    episodes: list[Episode] = []
    t = 0.0

    def add(kind: str, duration: float) -> None:
        nonlocal t
        ep = Episode(kind, t, t + duration)
        mid = t + duration / 2
        ep.outdoor = out_start <= mid < out_start + out_len and kind in KINDS[1:5]
        if kind in ('calibration', 'validation'):
            ep.v = -float(rng.uniform(0.25, 0.4))
        elif kind == 'walk' or rng.random() < profile.walk_fraction:
            ep.v = profile.walk_speed_mps * math.exp(0.1 * rng.normal())
        if kind in ('calibration', 'validation', 'object', 'unlabelled'):
            place_object(rng, ep, options, cam, marker=kind in ('calibration', 'validation'))
        episodes.append(ep)
        t += duration

    if proto:
        add('calibration', proto)
    for k, gap in enumerate(gaps):
        for kind, duration in _gap_parts(rng, profile, gap):
            add(kind, duration)
        if k < len(dwells):
            add('object', dwells[k])
    if proto:
        add('validation', seconds - t)
    return episodes


# ---------------------------------------------------------------------------- motion


class Motion:
    """Head motion of a recording: image translation ``pan(t)`` (px) on a 1 kHz grid."""

    def __init__(self, rng: np.random.Generator, episodes: list[Episode], seconds: float,
                 profile: SubjectProfile, foe: tuple[float, float], cam: Camera) -> None:
        """Draw the head turns, the walking bob and small head movements of a recording."""
        self.foe = foe
        self.cam = cam
        k = cam.scale
        self.grid = np.arange(0.0, seconds + 1.0, 1e-3)
        pan = np.zeros((len(self.grid), 2))
        turns: list[tuple[float, float, float, float]] = []   # t, duration, ax, ay
        for ep in episodes:
            if ep.kind in ('calibration', 'validation'):
                continue
            if ep.kind in ('object', 'unlabelled'):    # bring the new object towards the centre
                ax = -(ep.c0[0] - cam.principal[0]) * profile.head_gain * rng.uniform(0.7, 1.0)
                ay = -(ep.c0[1] - cam.principal[1]) * profile.head_gain * rng.uniform(0.3, 0.6)
                turns.append((ep.t0 + rng.uniform(0.08, 0.25), rng.uniform(0.3, 0.7), ax, ay))
                rate = 0.08
            else:
                rate = 0.35 if ep.kind == 'scan' else 0.25
            for start in rng.uniform(ep.t0, ep.t1, rng.poisson(rate * (ep.t1 - ep.t0))):
                ax, ay = rng.normal(0, 120 * k), rng.normal(0, 30 * k)
                turns.append((start, 0.25 + math.hypot(ax, ay) / cam.px_per_deg * 0.01, ax, ay))
        for start, duration, ax, ay in turns:
            i0, i1 = np.searchsorted(self.grid, [start, start + duration])
            ramp = min_jerk((self.grid[i0:i1] - start) / duration)
            pan[i0:i1] += np.outer(ramp, (ax, ay))
            pan[i1:] += (ax, ay)
        walking = np.zeros(len(self.grid))
        for ep in episodes:
            i0, i1 = np.searchsorted(self.grid, [ep.t0, ep.t1])
            walking[i0:i1] = min(abs(ep.v) / 1.25, 1.3)
        walking = np.convolve(walking, np.ones(301) / 301, mode='same')
        # small head movements come and go: smooth noise under a log-normal envelope
        envelope = np.exp(lowpass(rng, len(self.grid), 1e-3, 1.0, 0.7, 2) - 0.245)
        for axis in (0, 1):
            pan[:, axis] += envelope * lowpass(rng, len(self.grid), 1e-3, 0.25,
                                               profile.head_jitter_px * k, 2)
        step_hz = 1.9 * float(np.exp(0.05 * rng.normal()))
        phase = 2 * math.pi * step_hz * self.grid + rng.uniform(0, 2 * math.pi)
        pan[:, 0] += walking * (6.0 * k) * np.sin(phase / 2)
        pan[:, 1] += walking * (10.0 * k) * np.sin(phase)
        self.pan = pan

    def at(self, t: np.ndarray | float) -> np.ndarray:
        """Pan (..., 2) at times t (seconds), interpolated linearly on the 1 kHz grid."""
        return on_grid(self.pan, t)

    def point(self, p0: np.ndarray, d0: np.ndarray | float, v: np.ndarray | float,
              t0: np.ndarray | float, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Image position (..., 2) and distance of world points seen at p0, d0 at time t0."""
        d = np.maximum(np.asarray(d0) - np.asarray(v) * (np.asarray(t) - np.asarray(t0)), 0.25)
        foe = np.asarray(self.foe)
        scale = (np.asarray(d0) / d)[..., None]
        pos = foe + (np.asarray(p0) - foe) * scale + self.at(t) - self.at(t0)
        return pos, d

    def box(self, ep: Episode, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centre (k, 2), size (k, 2) px and distance (k,) of an episode's object."""
        n = len(t)
        centre, d = self.point(np.tile(ep.c0, (n, 1)), np.full(n, ep.d0), np.full(n, ep.v),
                               np.full(n, ep.t0), t)
        size = self.cam.focal_px * np.asarray(ep.size_m) / d[:, None]
        return centre, size, d


# ---------------------------------------------------------------------------- eye movements

FIX_FACTOR = {'calibration': 2.5, 'validation': 2.5, 'object': 1.15, 'unlabelled': 1.15,
              'walk': 0.9, 'scan': 0.75}


def _step(rng: np.random.Generator, here: np.ndarray, median_deg: float,
          spread: tuple[float, float], centre: tuple[float, float],
          px_per_deg: float) -> np.ndarray:
    """Pick a saccade target relative to ``here``: log-normal amplitude, kept central."""
    amp = lognormal(rng, median_deg, 0.6, 0.5, 25.0) * px_per_deg
    away = (here - centre) / spread
    if math.hypot(*away) > 0.6:      # far from the centre: head back towards it
        angle = math.atan2(-away[1] * spread[1], -away[0] * spread[0]) + rng.normal(0, 0.7)
    else:
        angle = rng.uniform(0, 2 * math.pi)
    return here + amp * np.array([math.cos(angle), 0.8 * math.sin(angle)])


def target(rng: np.random.Generator, ep: Episode, motion: Motion, t: float,
           here: np.ndarray, state: dict[str, Any]) -> tuple[np.ndarray, float]:
    """Where (px) and how far (m) the eye aims next, as seen at time t."""
    foe, cam = motion.foe, motion.cam
    k = cam.scale
    if ep.kind in ('calibration', 'validation', 'object', 'unlabelled'):
        centre, size, dist = motion.box(ep, np.array([t]))
        if ep.kind in ('calibration', 'validation'):
            uv = rng.normal(0.5, 0.04, 2)
        else:
            uv = np.clip([rng.normal(0.5, 0.17), rng.normal(0.42, 0.18)], 0.05, 0.95)
        p = centre[0] + (uv - 0.5) * size[0]
        return np.clip(p, (15.0 * k, 15.0 * k), (cam.width - 15.0 * k, cam.height - 15.0 * k)), \
            float(dist[0])
    if ep.kind == 'walk':
        if state.get('mode') is None or rng.random() < 0.3:
            state['mode'] = 'path' if rng.random() < 0.6 else 'far'
        if state['mode'] == 'path':               # a point on the path a few steps ahead
            d = lognormal(rng, 6.0, 0.35, 2.0, 15.0)
            x = foe[0] + rng.normal(0, 100 * k)
            if state.get('episode') == id(ep):    # stay near the line of the path
                x = 0.5 * x + 0.5 * here[0]
            p = np.array([x, foe[1] + CAMERA_HEIGHT_M * cam.focal_px / d])
        else:                                     # far points near the horizon
            d = (lognormal(rng, 20.0, 0.5, 5.0, 80.0) if ep.outdoor
                 else lognormal(rng, 9.0, 0.4, 3.0, 25.0))
            p = np.array([foe[0] + rng.normal(0, 160 * k), foe[1] + rng.normal(-20 * k, 40 * k)])
            if state.get('episode') == id(ep) and abs(here[1] - foe[1]) < 80 * k:
                p = _step(rng, here, 5.0, (300.0 * k, 80.0 * k), foe, cam.px_per_deg)
        state['episode'] = id(ep)
    else:                                         # scanning the scene
        d = (lognormal(rng, 10.0, 0.6, 1.5, 80.0) if ep.outdoor
             else lognormal(rng, 4.0, 0.5, 0.8, 20.0))
        p = _step(rng, here, 7.0, (330.0 * k, 280.0 * k),
                  (cam.width / 2, cam.height / 2 - 20 * k), cam.px_per_deg)
    return np.clip(p, (20.0 * k, 20.0 * k), (cam.width - 20.0 * k, cam.height - 20.0 * k)), d


def annotate(rng: np.random.Generator, centre: np.ndarray, size: np.ndarray,
             cam: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Boxes (k, 4) of one object's frames as an annotator draws them, and which are kept.

    The annotator's error is 2 px per object and box side plus 0.7 px per frame; boxes are
    clipped to the image, and a box whose visible part is narrower than 16 px is not annotated
    (pixels of the reference camera, scaled to ``cam``).
    """
    k = cam.scale
    box = np.concatenate([centre - size / 2, centre + size / 2], axis=1)
    box += rng.normal(0, 2.0 * k, 4) + rng.normal(0, 0.7 * k, (len(box), 4))   # annotator
    box[:, [0, 2]] = np.clip(box[:, [0, 2]], 0.0, cam.width)
    box[:, [1, 3]] = np.clip(box[:, [1, 3]], 0.0, cam.height)
    keep = (box[:, 2] - box[:, 0] >= 16.0 * k) & (box[:, 3] - box[:, 1] >= 16.0 * k)  # in view
    return box, keep


def boxes(rng: np.random.Generator, episodes: list[Episode], motion: Motion,
          frames_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Annotate the object episodes: frame indices, (m, 4) pixel corners and labels."""
    return annotate_episodes(rng, episodes, motion, frames_s, ('object',))


def annotate_episodes(rng: np.random.Generator, episodes: list[Any], motion: Any,
                      frames_s: np.ndarray,
                      kinds: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Annotate every episode of ``kinds`` (from its first fixation) with :func:`annotate`.

    ``motion.box(ep, t)`` gives the object's centre and size at the frame times ``t``; used
    by every scenario. Returns frame indices, (m, 4) pixel corners and labels.
    """
    index: list[np.ndarray] = []
    boxes: list[np.ndarray] = []
    labels: list[str] = []
    for ep in episodes:
        if ep.kind not in kinds:
            continue
        k = np.flatnonzero((frames_s >= ep.first_fix) & (frames_s < ep.t1))
        if not len(k):
            continue
        centre, size, _ = motion.box(ep, frames_s[k])
        box, keep = annotate(rng, centre, size, motion.cam)
        index.append(k[keep])
        boxes.append(box[keep])
        labels += [ep.label] * int(keep.sum())
    if not index:
        return np.zeros(0, np.int64), np.zeros((0, 4)), []
    return np.concatenate(index), np.concatenate(boxes), labels


def outdoor(ep: Episode) -> bool:
    """Whether an episode takes place outdoors (more drop-outs)."""
    return ep.outdoor


def make_motion(rng: np.random.Generator, episodes: list[Episode], seconds: float,
                profile: SubjectProfile, cam: Camera) -> Motion:
    """Draw the focus of expansion near the principal point, then the head motion."""
    k = cam.scale
    foe = (cam.principal[0] + rng.normal(0, 15 * k),
           cam.principal[1] - 15 * k + rng.normal(0, 20 * k))
    return Motion(rng, episodes, seconds, profile, foe, cam)
