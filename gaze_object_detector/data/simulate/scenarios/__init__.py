"""Simulator scenarios: what a wearer does and what the annotators boxed.

A scenario module provides ``KINDS`` (episode kinds), ``FIX_FACTOR`` (fixation duration
factor per kind), ``PROTOCOL_KINDS``, ``protocol_seconds(seconds)`` (the longest time its
protocol phases may take), ``plan`` (the episode timeline), ``make_motion`` (the head and
scene motion), ``target`` (where the eye aims next), ``outdoor(episode)`` and ``boxes``
(the annotated looked-at boxes), and optionally ``lost(rng, fix, ts, cam)`` (a mask of
samples the tracker loses). :data:`SCENARIOS` lists them by name; adding one is a module
plus a line here.
"""

from __future__ import annotations

from types import ModuleType

from gaze_object_detector.data.simulate.scenarios import sheet, tabletop, walk

SCENARIOS: dict[str, ModuleType] = {'walk': walk, 'tabletop': tabletop, 'sheet': sheet}
