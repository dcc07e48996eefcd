"""What the online detector returns and counts: :class:`Detection`, :class:`Pushed`, counts.

:meth:`OnlineDetector.push <gaze_object_detector.core.detector.OnlineDetector.push>`
returns a :class:`Pushed` per sample (its :class:`Outcome`, the reset before it, the
:class:`Detection` when the window was evaluated), so a caller reacts to what happened
without comparing counters; :class:`DetectorCounts` holds the running totals that
diagnostics report (its fields, listed once, are the names: ``dataclasses.asdict``).
Pure: the standard library only.
"""

from __future__ import annotations

import dataclasses
import enum

__all__ = ['Detection', 'DetectorCounts', 'Outcome', 'PUSHED', 'Pushed']


@dataclasses.dataclass(frozen=True)
class Detection:
    """The result of one evaluation of the window.

    Attributes:
        stamp_ns: Time (ns) of the newest sample in the window (the one just pushed).
        window_start_ns: Time (ns) of the oldest sample in the window.
        detected: The classifier's decision: the wearer looks at an object.
        score: The classifier's score in [0, 1], NaN if the model gives none.
        box: The regressed box as pixel corners ``(x1, y1, x2, y2)``, clamped to the image
            (``0 <= x1 <= x2 <= width``, same for y); None when not detected or when the
            model returned a non-finite box (counted in ``bad_boxes``).
        samples: Valid samples in the window.
    """

    stamp_ns: int
    window_start_ns: int
    detected: bool
    score: float
    box: tuple[float, float, float, float] | None
    samples: int

    @property
    def center_size(self) -> tuple[float, float, float, float] | None:
        """The box as centre x, centre y, width, height in pixels (None without a box)."""
        if self.box is None:
            return None
        x1, y1, x2, y2 = self.box
        return (x1 + x2) / 2.0, (y1 + y2) / 2.0, x2 - x1, y2 - y1


class Outcome(enum.Enum):
    """What became of one pushed sample (:attr:`Pushed.outcome`)."""

    #: Dropped: older than the previous sample (within the reset gap).
    OUT_OF_ORDER = 'out_of_order'
    #: Dropped: x or y not finite.
    INVALID = 'invalid'
    #: Dropped: finite x/y but no depth, and the model is 3D.
    NO_DEPTH = 'no_depth'
    #: In the window, not evaluated (disabled, window not filled yet, or not yet due).
    KEPT = 'kept'
    #: In the window, and the window was evaluated (:attr:`Pushed.detection`).
    EVALUATED = 'evaluated'


@dataclasses.dataclass(frozen=True, slots=True)
class Pushed:
    """What :meth:`OnlineDetector.push` did with one sample.

    Attributes:
        outcome: Dropped (why), kept, or kept and evaluated.
        detection: The evaluation's result (``outcome`` EVALUATED), else None.
        jump_ns: The time jump (ns; negative: backwards) that reset the window before
            this sample; 0 when it was not reset.
    """

    outcome: Outcome
    detection: Detection | None = None
    jump_ns: int = 0

    @property
    def reset(self) -> bool:
        """Whether the window was emptied before this sample (a time jump)."""
        return self.jump_ns != 0


#: The results without a reset or a detection (shared: they carry nothing else).
PUSHED = {outcome: Pushed(outcome) for outcome in Outcome}


@dataclasses.dataclass(slots=True)
class DetectorCounts:
    """The online detector's counters since it was made (what diagnostics report).

    Attributes:
        received: Samples pushed.
        invalid: Samples dropped because x/y (or z of a 3D model) is not finite.
        no_depth: Of them, samples with finite x/y but no depth (a 3D model).
        out_of_order: Samples older than the previous one (within ``reset_gap_s``) dropped.
        clamped: Valid samples outside the image (binned into the border cells).
        resets: Window resets after a time jump.
        evaluations: Detections returned.
        detections: Of them, detected (the flag after the filter).
        raw_detections: Windows above the threshold (before the flag filter).
        bad_boxes: Detected windows whose regressed box was not finite.
        missed: Samples missing from the timeline: per forward step of more than 1.5
            expected periods (and within the reset gap), the periods it skipped.
    """

    received: int = 0
    invalid: int = 0
    no_depth: int = 0
    out_of_order: int = 0
    clamped: int = 0
    resets: int = 0
    evaluations: int = 0
    detections: int = 0
    raw_detections: int = 0
    bad_boxes: int = 0
    missed: int = 0
