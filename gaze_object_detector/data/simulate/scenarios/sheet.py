"""The ``sheet`` scenario: seated at the table, one labelled surface, a sheet being read.

The tabletop world (:mod:`.tabletop`: the same table, objects, robot, head motion and eye
movements), labelled the way a Pupil Player surface tracker labels a real recording: the
one tracked surface, a sheet of paper, is the object; everything else is "no object",
including looks at the cup, the bottle, a handover, the robot's gripper and face (no
surface is defined on them). ``object_share`` of the time the wearer reads the sheet (the
tabletop reading: saccades along lines, regressions, return sweeps, 0.4-0.6 m); the rest is
tabletop's looks at things, idle gaze and glances away.

This is the case where a prior trained on ``walk`` and ``tabletop`` is wrong: there,
reading a sheet is never annotated and looking at table things is. It is a modelling
choice of what a user labels (docs/simulator.md, "The sheet scenario"), not a change of
the world, and nothing in it is tuned to what ``adapt`` or any bundle does on it.
"""

from __future__ import annotations

from typing import Any

from gaze_object_detector.data.simulate.camera import Camera
from gaze_object_detector.data.simulate.scenarios.tabletop import (
    annotate, FIX_FACTOR, KINDS, lost, make_motion, Motion, outdoor, plan_timeline,
    PROTOCOL_KINDS, protocol_seconds, target)
from gaze_object_detector.data.simulate.scenarios.walk import annotate_episodes
from gaze_object_detector.data.simulate.subjects import SubjectProfile
import numpy as np

__all__ = ['annotate', 'boxes', 'FIX_FACTOR', 'KINDS', 'make_motion', 'outdoor', 'plan',
           'PROTOCOL_KINDS', 'protocol_seconds', 'target', 'LABELLED', 'lost']

#: The one labelled kind, and what its box is called.
LABELLED, SURFACE = ('reading',), 'sheet'
#: What fills the time between reading: tabletop's looks at things (not labelled here),
#: idle gaze and glances away, with tabletop's median durations.
GAP_P = {'object': 0.25, 'handover': 0.1, 'gripper': 0.075, 'face': 0.075, 'idle': 0.38,
         'away': 0.12}


def plan(rng: np.random.Generator, profile: SubjectProfile, seconds: float, share: float,
         options: dict[str, Any], cam: Camera) -> list[Any]:
    """Plan the timeline: reading the sheet for ``share`` of the time, the rest as above."""
    dwell = profile.dwell_median_s
    episodes = plan_timeline(rng, seconds, share, options, cam, {'reading': 1.0},
                             {'reading': 4.0}, GAP_P,
                             {'object': dwell, 'handover': 2.5, 'gripper': dwell,
                              'face': dwell, 'idle': 2.0, 'away': 0.7}, looks_max_s=15.0)
    for ep in episodes:
        if ep.kind in LABELLED:
            ep.label = SURFACE
    return episodes


def boxes(rng: np.random.Generator, episodes: list[Any], motion: Motion,
          frames_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Annotate the sheet while it is read: frame indices, (m, 4) corners, labels."""
    return annotate_episodes(rng, episodes, motion, frames_s, LABELLED)
