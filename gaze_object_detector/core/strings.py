"""Bounds on strings that arrive from outside and are echoed into outputs (``frame_id``).

A message's ``header.frame_id`` is copied into every output the node publishes; an unbounded
one (10 MB) would be copied into each, and held. The rule, applied where a message is
converted: a ``frame_id`` of more than :data:`MAX_FRAME_ID_CHARS` characters makes the
message bad (dropped and counted, like a NaN sample), never truncated (a truncated frame
would name another frame). Stdlib only.
"""

from __future__ import annotations

from gaze_object_detector.core.errors import GazeDetectorError

#: Longest ``frame_id`` accepted (characters); tf2 frame names are a few dozen.
MAX_FRAME_ID_CHARS = 256


def frame_id_problem(frame_id: str) -> str | None:
    """Return why ``frame_id`` is refused (None when it is accepted)."""
    if len(frame_id) > MAX_FRAME_ID_CHARS:
        return (f'frame_id of {len(frame_id)} characters; at most {MAX_FRAME_ID_CHARS} are '
                'accepted')
    return None


def checked_frame_id(frame_id: str) -> str:
    """Return ``frame_id`` if it is at most :data:`MAX_FRAME_ID_CHARS` characters.

    Raises:
        GazeDetectorError: naming the length and the limit (not the text).
    """
    problem = frame_id_problem(frame_id)
    if problem:
        raise GazeDetectorError(problem)
    return frame_id
