"""Argument types and the feature options shared by several verbs."""

from __future__ import annotations

import argparse
from typing import NoReturn, TYPE_CHECKING

from gaze_object_detector.core.errors import GazeDetectorError
from gaze_object_detector.core.ranges import POSITIVE, POSITIVE_INT

if TYPE_CHECKING:
    from gaze_object_detector.core.heatmap import FeatureConfig


class Parser(argparse.ArgumentParser):
    """The command line's parser: a usage error is one ``error:`` line (exit 2), like others.

    Sub-command parsers are of this class too (argparse makes them of the parent's class).
    """

    def error(self, message: str) -> NoReturn:
        """Print ``error: MESSAGE (see PROG --help)`` and exit with 2."""
        self.exit(2, f'error: {message} (see {self.prog} --help)\n')


#: Argparse type: an integer in [1, 1_000_000] (counts, sizes, depths).
positive_int = POSITIVE_INT
#: Argparse type: a finite number in (0, 1e9] (durations, rates).
positive_float = POSITIVE


def add_feature_args(parser: argparse.ArgumentParser, window_default: int | None = 300,
                     grid_default: int | None = 10) -> None:
    """Arguments that define a heatmap feature (shared by features/train/...)."""
    from gaze_object_detector.core.heatmap import BINNINGS

    parser.add_argument('--window', type=positive_int, default=window_default,
                        required=window_default is None,
                        help='window length T in gaze samples (200 Hz: T/200 s)')
    parser.add_argument('--grid', type=positive_int, default=grid_default,
                        required=grid_default is None, help='grid cells per image axis G')
    parser.add_argument('--dims', type=int, choices=(2, 3), default=3,
                        help='2D (x, y) or 3D (x, y, depth) heatmap (default 3)')
    parser.add_argument('--grid-z', type=positive_int, default=None,
                        help='depth cells in 3D (default: --grid)')
    parser.add_argument('--depth-max', type=positive_float, default=10.0,
                        help='depth in metres mapped to the last depth cell (default 10)')
    parser.add_argument('--binning', choices=BINNINGS, default=BINNINGS[0],
                        help="equal-width cells ('floor', default) or the paper's rounding")


def feature_config(args: argparse.Namespace, width: int, height: int) -> FeatureConfig:
    """Build the :class:`FeatureConfig` of the parsed feature options at a resolution."""
    from gaze_object_detector.core.heatmap import FeatureConfig

    return FeatureConfig(dims=args.dims, grid=args.grid, grid_z=args.grid_z,
                         window=args.window, binning=args.binning, width=width,
                         height=height, depth_max=args.depth_max)


def split_methods(methods: list[str] | None) -> tuple[list[str], list[str]]:
    """Split ``--methods`` names into (classifiers, regressors); ``clf:``/``reg:`` prefix one."""
    from gaze_object_detector.learning.registry import CLASSIFIERS, REGRESSORS

    if not methods:
        return ['knn', 'tree', 'svm'], ['gpr', 'tree', 'svm']
    clf, reg = [], []
    for m in methods:
        role, _, name = m.rpartition(':')
        if role not in ('', 'clf', 'reg'):
            raise GazeDetectorError(f'--methods: bad role in {m!r}; use clf:NAME or reg:NAME')
        if name not in CLASSIFIERS + REGRESSORS:
            raise GazeDetectorError(f'--methods: unknown method {name!r}; use one of '
                                    f'{sorted(set(CLASSIFIERS + REGRESSORS))}')
        if role in ('', 'clf') and name in CLASSIFIERS:
            clf.append(name)
        if role in ('', 'reg') and name in REGRESSORS:
            reg.append(name)
    return clf, reg
