"""The ``tabletop`` scenario: a person seated at a table beside a robot.

What a recording holds (all randomness from the recording's generator; every number is a
modelling choice explained in docs/simulator.md, "The tabletop scenario"):

1. Optional calibration phase: the Pupil Core single-marker choreography, gaze kept on a
   marker on the table (0.6-0.9 m) while the head moves slowly in a circle; validation at
   the end, the same.
2. Annotated episodes (``object_share`` of the scene frames): a table **object** (cup,
   bottle, book, ... at 0.35-1.2 m), a **handover** (an object moving from the robot towards
   the wearer's hand or back, the box growing or shrinking), the robot's **gripper** (moving
   slowly) and the robot's **face**. The gripper and the face are annotated objects.
3. Not annotated: **reading** (a sheet on the table: small rightward saccades along a line,
   regressions, return sweeps), **idle** gaze (long fixations wandering over the table and
   the room) and **away** glances out of the scene camera's view (down to the lap, or far to
   the side), where the gaze leaves the image or the tracker loses the eye.

Angles are converted with the camera's focal length, so every camera sees the same world.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from gaze_object_detector.data.simulate.camera import Camera
from gaze_object_detector.data.simulate.gaze import (lognormal, lowpass, min_jerk, on_grid,
                                                     split_seconds)
from gaze_object_detector.data.simulate.scenarios.walk import (annotate, annotate_episodes,
                                                               protocol_seconds)
from gaze_object_detector.data.simulate.subjects import SubjectProfile
import numpy as np

__all__ = ['annotate', 'boxes', 'FIX_FACTOR', 'KINDS', 'make_motion', 'plan',
           'plan_timeline', 'PROTOCOL_KINDS', 'protocol_seconds', 'target', 'TABLE_OBJECTS',
           'outdoor']

KINDS = ('calibration', 'object', 'handover', 'gripper', 'face', 'reading', 'idle', 'away',
         'validation')
PROTOCOL_KINDS = ('calibration', 'validation')
ANNOTATED = ('object', 'handover', 'gripper', 'face')
FIX_FACTOR = {'calibration': 2.5, 'validation': 2.5, 'object': 1.15, 'handover': 1.15,
              'gripper': 1.15, 'face': 1.15, 'reading': 0.85, 'idle': 1.3, 'away': 1.0}
#: Share of each annotated kind, and of each kind filling the time between them.
ANNOTATED_P = {'object': 0.5, 'handover': 0.2, 'gripper': 0.15, 'face': 0.15}
GAP_P = {'reading': 0.35, 'idle': 0.5, 'away': 0.15}
#: name, width m, height m (as seen from the chair), min and max distance m
TABLE_OBJECTS: tuple[tuple[str, float, float, float, float], ...] = (
    ('cup', 0.08, 0.10, 0.35, 1.2), ('mug', 0.12, 0.10, 0.35, 1.2),
    ('bottle', 0.07, 0.22, 0.35, 1.2), ('plate', 0.25, 0.10, 0.35, 1.0),
    ('bowl', 0.16, 0.08, 0.35, 1.0), ('book', 0.17, 0.12, 0.35, 1.0),
    ('phone', 0.075, 0.10, 0.35, 0.9), ('box', 0.20, 0.15, 0.35, 1.2),
    ('apple', 0.08, 0.08, 0.35, 1.2), ('scissors', 0.20, 0.08, 0.35, 0.9),
)
ROBOT = {'robot face': (0.25, 0.20, 0.9, 1.5), 'robot gripper': (0.12, 0.15, 0.4, 1.2)}


@dataclasses.dataclass
class Episode:
    """One episode and, for the annotated kinds, its object and how it moves (3D, metres)."""

    kind: str
    t0: float
    t1: float
    v: float = 0.0                     # unused here (the gaze loop passes it on)
    label: str = ''
    size_m: tuple[float, float] = (0.0, 0.0)
    c0: tuple[float, float] = (0.0, 0.0)
    d0: float = 0.0
    first_fix: float = math.nan
    disp: tuple[float, float, float] = (0.0, 0.0, 0.0)   # displacement of the object, m
    move: tuple[float, float] = (0.0, 1.0)               # start s, duration s of the move


def _deg(cam: Camera, dx: float, dy: float) -> tuple[float, float]:
    """Image point at (dx, dy) degrees from the principal point."""
    return (cam.principal[0] + dx * cam.px_per_deg, cam.principal[1] + dy * cam.px_per_deg)


def _back(cam: Camera, p: tuple[float, float], d: float) -> np.ndarray:
    return np.array([(p[0] - cam.principal[0]) / cam.focal_px * d,
                     (p[1] - cam.principal[1]) / cam.focal_px * d, d])


def _place(rng: np.random.Generator, ep: Episode, cam: Camera) -> None:
    """Give an annotated or protocol episode its object: label, size, distance, place, motion."""
    if ep.kind in PROTOCOL_KINDS:
        ep.label, ep.size_m, ep.d0 = 'marker', (0.08, 0.08), float(rng.uniform(0.6, 0.9))
        ep.c0 = _deg(cam, rng.normal(0, 1.0), rng.normal(0, 1.0))
        return
    if ep.kind == 'reading':         # a sheet on the table; its text block 0.15 x 0.2 m
        ep.size_m, ep.d0 = (0.15, 0.2), float(rng.uniform(0.4, 0.6))
        ep.c0 = _deg(cam, rng.normal(0, 5), rng.normal(12, 5))
        return
    if ep.kind in ('face', 'gripper'):
        ep.label = f'robot {ep.kind}'
        w, h, lo, hi = ROBOT[ep.label]
    else:
        ep.label, w, h, lo, hi = TABLE_OBJECTS[rng.integers(len(TABLE_OBJECTS))]
    scale = math.exp(0.15 * rng.normal())
    ep.size_m = (w * scale, h * scale)
    ep.d0 = float(rng.uniform(lo, hi))
    up = -3.0 if ep.kind == 'face' else 8.0           # table things lie below eye level
    ep.c0 = _deg(cam, float(np.clip(rng.normal(0, 10), -25, 25)),
                 float(np.clip(rng.normal(up, 7), -20, 20)))
    if ep.kind == 'handover':        # robot -> wearer's hand (box grows) or back (shrinks)
        near = float(rng.uniform(0.35, 0.5))
        far = float(rng.uniform(0.8, 1.2))
        to_wearer = bool(rng.random() < 0.5)
        ep.d0 = far if to_wearer else near
        end = _deg(cam, rng.normal(0, 5), rng.normal(15, 5)) if to_wearer else ep.c0
        if not to_wearer:
            ep.c0 = _deg(cam, rng.normal(0, 5), rng.normal(15, 5))
            end = _deg(cam, rng.normal(0, 10), rng.normal(5, 5))
        ep.disp = tuple(_back(cam, end, near if to_wearer else far)
                        - _back(cam, ep.c0, ep.d0))
        duration = float(rng.uniform(0.8, 1.5))
        start = ep.t0 + float(rng.uniform(0.2, max(0.2, ep.t1 - ep.t0 - duration - 0.3)))
        ep.move = (start, duration)
    elif ep.kind == 'gripper':       # the arm repositions: 0.1-0.3 m sideways in 1-2 s
        side = float(rng.uniform(0.1, 0.3)) * (1 if rng.random() < 0.5 else -1)
        ep.disp = (side, float(rng.normal(0, 0.05)), float(rng.normal(0, 0.05)))
        ep.move = (ep.t0 + float(rng.uniform(0.0, 0.5)), float(rng.uniform(1.0, 2.0)))


def _split(rng: np.random.Generator, total: float, pick: dict[str, float],
           median: dict[str, float], lo: float, hi: float) -> list[tuple[str, float]]:
    """Fill ``total`` seconds with episodes of kinds drawn from ``pick``."""
    kinds = list(pick)

    def draw() -> tuple[str, float]:
        kind = kinds[rng.choice(len(kinds), p=list(pick.values()))]
        return kind, lognormal(rng, median[kind], 0.5, lo, hi)

    return split_seconds(total, draw)


def plan(rng: np.random.Generator, profile: SubjectProfile, seconds: float, share: float,
         options: dict[str, Any], cam: Camera) -> list[Episode]:
    """Plan the episode timeline (seconds from the start of the recording)."""
    dwell = profile.dwell_median_s
    return plan_timeline(rng, seconds, share, options, cam, ANNOTATED_P,
                         {'object': dwell, 'handover': 2.5, 'gripper': dwell, 'face': dwell},
                         GAP_P, {'reading': 4.0, 'idle': 2.0, 'away': 0.7})


def plan_timeline(rng: np.random.Generator, seconds: float, share: float,
                  options: dict[str, Any], cam: Camera, looks_p: dict[str, float],
                  looks_median: dict[str, float], gaps_p: dict[str, float],
                  gaps_median: dict[str, float], looks_max_s: float = 8.0) -> list[Episode]:
    """Plan a seated timeline: ``share`` of the time in episodes of ``looks_p``'s kinds.

    The rest is filled with episodes of ``gaps_p``'s kinds (each kind's median duration in
    the ``*_median`` tables; a look lasts 0.3 s to ``looks_max_s``); the calibration and
    validation phases when
    ``options['protocol']``. Every table thing and sheet gets its place (:func:`_place`).
    """
    proto = float(rng.uniform(8.0, 12.0)) * min(1.0, 0.15 * seconds / 12.0)
    proto = proto if options['protocol'] else 0.0
    free = seconds - 2 * proto
    t_obj = min(share * math.exp(options['share_jitter'] * rng.normal()), 1.0) * seconds
    t_obj = min(t_obj, free) if share > 0 else 0.0
    looks = _split(rng, t_obj, looks_p, looks_median, 0.3, looks_max_s)
    gaps = rng.dirichlet(np.full(len(looks) + 1, 1.5)) * (free - t_obj)
    timeline: list[tuple[str, float]] = [('calibration', proto)] if proto else []
    for k, gap in enumerate(gaps):
        timeline += _split(rng, gap, gaps_p, gaps_median, 0.3, 15.0)
        if k < len(looks):
            timeline.append(looks[k])
    episodes: list[Episode] = []
    t = 0.0
    for kind, duration in timeline:
        episodes.append(Episode(kind, t, t + duration))
        t += duration
    if proto:
        episodes.append(Episode('validation', t, seconds))
    for ep in episodes:
        if ep.kind in (*ANNOTATED, *PROTOCOL_KINDS, 'reading'):
            _place(rng, ep, cam)
    return episodes


# ---------------------------------------------------------------------------- motion


class Motion:
    """Head motion (image translation ``pan(t)``, px, 1 kHz grid) and the objects' motion.

    A world point seen at ``p0`` (px), depth ``d0`` (m) at time ``t0`` belongs to the episode
    running at ``t0``; it moves with that episode's object (``disp`` along a minimum-jerk
    profile; zero for static things) and the whole image moves with the head.
    """

    def __init__(self, rng: np.random.Generator, episodes: list[Episode], seconds: float,
                 profile: SubjectProfile, cam: Camera) -> None:
        """Draw the head turns, the protocol's head circles and small head movements."""
        self.cam = cam
        self.starts = np.array([ep.t0 for ep in episodes])
        self.disp = np.array([ep.disp for ep in episodes], dtype=np.float64)
        self.move = np.array([ep.move for ep in episodes], dtype=np.float64)
        self.grid = np.arange(0.0, seconds + 1.0, 1e-3)
        pan = np.zeros((len(self.grid), 2))
        deg = cam.px_per_deg
        for ep in episodes:
            i0, i1 = np.searchsorted(self.grid, [ep.t0, ep.t1])
            if ep.kind in PROTOCOL_KINDS:      # slow head circle, gaze kept on the marker
                period, radius = rng.uniform(3.0, 5.0), rng.uniform(8.0, 12.0) * deg
                phase = 2 * math.pi * (self.grid[i0:i1] - ep.t0) / period
                ramp = np.minimum(1.0, (self.grid[i0:i1] - ep.t0) / 1.0)
                pan[i0:i1] += ramp[:, None] * radius * np.column_stack(
                    [np.sin(phase), 0.7 * (1 - np.cos(phase))])
                continue
            turns = []
            if ep.kind in ANNOTATED or ep.kind == 'reading':   # bring it towards the centre
                gain = profile.head_gain * rng.uniform(0.7, 1.0)
                turns.append((ep.t0 + rng.uniform(0.08, 0.25), rng.uniform(0.3, 0.6),
                              -(ep.c0[0] - cam.principal[0]) * gain,
                              -(ep.c0[1] - cam.principal[1]) * gain * 0.5))
            for start in rng.uniform(ep.t0, ep.t1, rng.poisson(0.1 * (ep.t1 - ep.t0))):
                turns.append((start, 0.3, rng.normal(0, 5.0) * deg, rng.normal(0, 2.0) * deg))
            for start, duration, ax, ay in turns:
                j0, j1 = np.searchsorted(self.grid, [start, start + duration])
                pan[j0:j1] += np.outer(min_jerk((self.grid[j0:j1] - start) / duration),
                                       (ax, ay))
                pan[j1:] += (ax, ay)
        envelope = np.exp(lowpass(rng, len(self.grid), 1e-3, 1.0, 0.7, 2) - 0.245)
        for axis in (0, 1):
            pan[:, axis] += envelope * lowpass(rng, len(self.grid), 1e-3, 0.25,
                                               profile.head_jitter_px * cam.scale, 2)
        self.pan = pan

    def at(self, t: np.ndarray | float) -> np.ndarray:
        """Pan (..., 2) at times t (seconds), interpolated linearly on the 1 kHz grid."""
        return on_grid(self.pan, t)

    def point(self, p0: Any, d0: Any, v: Any, t0: Any,
              t: Any) -> tuple[np.ndarray, np.ndarray]:
        """Image position (..., 2) and depth at ``t`` of the point seen at p0, d0 at t0."""
        p0, d0 = np.asarray(p0, np.float64), np.asarray(d0, np.float64)
        t0, t = np.asarray(t0, np.float64), np.asarray(t, np.float64)
        e = np.clip(np.searchsorted(self.starts, t0, side='right') - 1, 0, len(self.starts) - 1)
        start, duration = self.move[e, 0], self.move[e, 1]

        def progress(time: np.ndarray) -> np.ndarray:
            return min_jerk((time - start) / duration)

        f, c = self.cam.focal_px, np.asarray(self.cam.principal)
        shift = (progress(t) - progress(t0))[..., None] * self.disp[e]
        xyz = np.concatenate([(p0 - c) / f * d0[..., None], d0[..., None]], axis=-1) + shift
        depth = np.maximum(xyz[..., 2], 0.2)
        pos = c + f * xyz[..., :2] / depth[..., None] + self.at(t) - self.at(t0)
        return pos, depth

    def box(self, ep: Episode, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centre (k, 2), size (k, 2) px and depth (k,) of an episode's object."""
        n = len(t)
        centre, d = self.point(np.tile(ep.c0, (n, 1)), np.full(n, ep.d0), np.zeros(n),
                               np.full(n, ep.t0), t)
        return centre, self.cam.focal_px * np.asarray(ep.size_m) / d[:, None], d


def make_motion(rng: np.random.Generator, episodes: list[Episode], seconds: float,
                profile: SubjectProfile, cam: Camera) -> Motion:
    """Draw the head motion of a recording."""
    return Motion(rng, episodes, seconds, profile, cam)


# ---------------------------------------------------------------------------- eye movements


def _reading(rng: np.random.Generator, ep: Episode, motion: Motion, t: float,
             state: dict[str, Any]) -> np.ndarray:
    """Next fixation while reading: ~2 deg forward, 10% regressions, return sweeps."""
    centre, size, _ = motion.box(ep, np.array([t]))
    deg = motion.cam.px_per_deg
    if state.get('episode') != id(ep):
        state.update(episode=id(ep), line=0, x=0.0)
    elif state['x'] > size[0, 0] - 1.5 * deg:               # end of the line: next line
        state.update(line=state['line'] + 1, x=float(rng.uniform(0.0, 1.0)) * deg)
    elif rng.random() < 0.1:                                  # regression
        state['x'] = max(0.0, state['x'] - lognormal(rng, 1.5, 0.4, 0.5, 4.0) * deg)
    else:
        state['x'] += lognormal(rng, 2.0, 0.3, 0.8, 4.0) * deg
    line_px = 0.6 * deg                                       # line spacing
    y = centre[0, 1] - size[0, 1] / 2 + (state['line'] * line_px) % size[0, 1]
    return np.array([centre[0, 0] - size[0, 0] / 2 + state['x'], y])


def _idle(rng: np.random.Generator, here: np.ndarray, cam: Camera) -> tuple[np.ndarray, float]:
    """Idle gaze: steps of ~4 deg, drawn back towards the centre, table or room depth."""
    amp = lognormal(rng, 4.0, 0.6, 0.5, 20.0) * cam.px_per_deg
    away = (here - np.asarray(cam.principal)) / (12.0 * cam.px_per_deg)
    angle = (math.atan2(-away[1], -away[0]) + rng.normal(0, 0.8)
             if math.hypot(*away) > 1.0 else rng.uniform(0, 2 * math.pi))
    d = (float(rng.uniform(0.5, 1.2)) if rng.random() < 0.6
         else lognormal(rng, 3.0, 0.3, 1.5, 6.0))
    return here + amp * np.array([math.cos(angle), math.sin(angle)]), d


def _away(rng: np.random.Generator, cam: Camera, state: dict[str, Any],
          ep: Episode) -> tuple[np.ndarray, float]:
    """Aim a glance out of the scene: eye-in-head 20-55 deg down (lap) or to the side."""
    if state.get('away') != id(ep):
        state.update(away=id(ep), down=bool(rng.random() < 0.6), side=rng.choice([-1, 1]))
    ecc = float(np.clip(rng.normal(35.0, 8.0), 20.0, 55.0))
    if state['down']:
        return np.array(_deg(cam, rng.normal(0, 8), ecc)), float(rng.uniform(0.4, 0.7))
    return (np.array(_deg(cam, state['side'] * ecc, rng.normal(0, 5))),
            lognormal(rng, 3.0, 0.4, 1.0, 8.0))


def target(rng: np.random.Generator, ep: Episode, motion: Motion, t: float,
           here: np.ndarray, state: dict[str, Any]) -> tuple[np.ndarray, float]:
    """Where (px) and how far (m) the eye aims next, as seen at time t."""
    cam = motion.cam
    lo = np.array([15.0, 15.0]) * cam.scale
    hi = np.array([cam.width, cam.height]) - lo
    if ep.kind == 'away':
        return _away(rng, cam, state, ep)
    if ep.kind == 'idle':
        p, d = _idle(rng, here, cam)
        return np.clip(p, lo, hi), d
    if ep.kind == 'reading':
        return np.clip(_reading(rng, ep, motion, t, state), lo, hi), ep.d0
    centre, size, dist = motion.box(ep, np.array([t]))
    if ep.kind in PROTOCOL_KINDS:
        uv = rng.normal(0.5, 0.04, 2)
    elif ep.kind == 'face':                  # eyes and mouth: the upper-middle of the face
        uv = np.clip([rng.normal(0.5, 0.15), rng.normal(0.4, 0.12)], 0.05, 0.95)
    else:
        uv = np.clip([rng.normal(0.5, 0.17), rng.normal(0.42, 0.18)], 0.05, 0.95)
    return np.clip(centre[0] + (uv - 0.5) * size[0], lo, hi), float(dist[0])


def boxes(rng: np.random.Generator, episodes: list[Episode], motion: Motion,
          frames_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Annotate the annotated kinds (as walk does): frame indices, (m, 4) corners, labels."""
    return annotate_episodes(rng, episodes, motion, frames_s, ANNOTATED)


def lost(rng: np.random.Generator, fix: dict[str, np.ndarray], ts: np.ndarray,
         cam: Camera) -> np.ndarray:
    """Return the samples the tracker loses: half the fixations over 30 deg down (eyelid)."""
    down = fix['p0'][:, 1] > cam.principal[1] + 30.0 * cam.px_per_deg
    gone = down & (rng.random(len(down)) < 0.5)
    mask = np.zeros(len(ts), bool)
    for start, end in zip(fix['start'][gone], fix['end'][gone]):
        mask[np.searchsorted(ts, start):np.searchsorted(ts, end)] = True
    return mask


def outdoor(ep: Episode) -> bool:
    """Whether an episode takes place outdoors: never at the table."""
    return False
