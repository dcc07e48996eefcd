"""Recordings compared within stated tolerances: the one rule for "the same run".

A fresh run of the simulator, or a bag written from it, is "the same" as a shipped or
pinned one when its values agree within :data:`FLOAT_RTOL` / :data:`FLOAT_ATOL` and its
timestamps within :data:`TIME_ATOL_NS`, never by their bits: vectorised NumPy math and
the BLAS kernel (chosen per CPU: x86 generations, ARM) change the last bits of computed
floats (about 5e-13 m of depth between an AVX-512 and an AVX2 machine), and a timestamp
computed from such a float can move by a nanosecond. Invalid samples (NaN) must be NaN
in both. Pure Python and NumPy.
"""

from __future__ import annotations

import math
from typing import Any

from gaze_object_detector.data.recording import Recording
import numpy as np

#: Relative tolerance of computed floats (pixels, metres).
FLOAT_RTOL = 1e-9
#: Absolute tolerance of computed floats (pixels, metres).
FLOAT_ATOL = 1e-9
#: Tolerance of timestamps computed from floats (int64 nanoseconds).
TIME_ATOL_NS = 1000
_ARRAYS = ('gaze_t', 'frame_t', 'box_t', 'gaze_xyz', 'boxes')


def array_difference(name: str, a: Any, b: Any) -> str | None:
    """Return how two arrays differ beyond the tolerances (None when they agree)."""
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape:
        return f'{name}: shape {a.shape} != {b.shape}'
    if a.dtype.kind in 'iu' and b.dtype.kind in 'iu':
        bad = np.abs(a.astype(np.int64) - b.astype(np.int64)) > TIME_ATOL_NS
        what = f'more than {TIME_ATOL_NS} ns apart'
    else:
        a, b = a.astype(np.float64), b.astype(np.float64)
        nan_a, nan_b = np.isnan(a), np.isnan(b)
        close = np.isclose(a, b, rtol=FLOAT_RTOL, atol=FLOAT_ATOL) | (nan_a & nan_b)
        bad = ~close
        what = f'beyond rtol {FLOAT_RTOL:g} / atol {FLOAT_ATOL:g}'
    if not bad.any():
        return None
    first = tuple(int(i) for i in np.argwhere(bad)[0])
    return (f'{name}: {int(bad.sum())} of {bad.size} values {what} '
            f'(first at {first}: {a[first]!r} != {b[first]!r})')


def value_difference(name: str, a: Any, b: Any) -> str | None:
    """Compare JSON-like values: floats within tolerance, int times within a microsecond."""
    if isinstance(a, dict) and isinstance(b, dict):
        if sorted(a) != sorted(b):
            return f'{name}: keys {sorted(a)} != {sorted(b)}'
        for key in a:
            problem = value_difference(f'{name}.{key}', a[key], b[key])
            if problem:
                return problem
        return None
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b):
            return f'{name}: length {len(a)} != {len(b)}'
        for i, (x, y) in enumerate(zip(a, b)):
            problem = value_difference(f'{name}[{i}]', x, y)
            if problem:
                return problem
        return None
    numbers = (int, float)
    if isinstance(a, numbers) and isinstance(b, numbers) and \
            not isinstance(a, bool) and not isinstance(b, bool):
        if isinstance(a, int) and isinstance(b, int):
            return None if abs(a - b) <= TIME_ATOL_NS else f'{name}: {a} != {b}'
        if math.isclose(a, b, rel_tol=FLOAT_RTOL, abs_tol=FLOAT_ATOL):
            return None
        return f'{name}: {a!r} != {b!r}'
    return None if a == b else f'{name}: {a!r} != {b!r}'


def recording_differences(a: Recording, b: Recording) -> list[str]:
    """Every way two recordings differ beyond the tolerances (empty: the same run)."""
    problems = []
    for field in ('recording_id', 'width', 'height', 'subject', 'box_labels'):
        if getattr(a, field) != getattr(b, field):
            problems.append(f'{field}: {getattr(a, field)!r} != {getattr(b, field)!r}')
    for field in _ARRAYS:
        problem = array_difference(field, getattr(a, field), getattr(b, field))
        if problem:
            problems.append(problem)
    problem = value_difference('meta', a.meta, b.meta)
    if problem:
        problems.append(problem)
    return [f'{a.recording_id}: {p}' for p in problems]
