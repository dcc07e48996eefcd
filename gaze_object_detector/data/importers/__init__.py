"""Importers of real recording formats into the native layout: one module per format.

:data:`IMPORTERS` maps each ``FORMAT`` name to its module (:class:`.base.Importer` is what a
module provides). ``gaze-object-detector import FORMAT`` and ``convert --from FORMAT`` both
read this table, so a format added here is available to both.
"""

from __future__ import annotations

import argparse
from typing import Any

from gaze_object_detector.core.errors import RecordingError
from gaze_object_detector.data.importers import (box_tracks, neon_recording, pupil_cloud,
                                                 pupil_cloud_face_mapper,
                                                 pupil_cloud_marker_mapper, pupil_core,
                                                 pupil_player_surface)
from gaze_object_detector.data.importers.base import Importer

_MODULES: tuple[Importer, ...] = (pupil_cloud, pupil_core, pupil_player_surface,
                                  pupil_cloud_marker_mapper, pupil_cloud_face_mapper, box_tracks,
                                  neon_recording)
IMPORTERS: dict[str, Importer] = {module.FORMAT: module for module in _MODULES}


def option_defaults(module: Importer) -> dict[str, Any]:
    """Return the options of an importer as its ``add_arguments`` defaults them.

    ``convert --from FORMAT`` reads a source with these.

    Raises:
        RecordingError: the format has a required option (naming it).
    """
    parser = argparse.ArgumentParser(add_help=False)
    actions: list[argparse.Action] = []
    add = parser.add_argument

    def recording_add(*args: Any, **kwargs: Any) -> argparse.Action:
        action = add(*args, **kwargs)
        actions.append(action)
        return action

    parser.add_argument = recording_add  # type: ignore[method-assign]
    module.add_arguments(parser)
    required = [a.option_strings[0] for a in actions if a.required and a.option_strings]
    if required:
        raise RecordingError(f'{module.FORMAT} needs {" ".join(required)}, which convert --from '
                             f'cannot pass: run `gaze-object-detector import {module.FORMAT} '
                             '...` first, then convert the dataset')
    return {a.dest: a.default for a in actions}
