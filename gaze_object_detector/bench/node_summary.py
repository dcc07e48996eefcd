"""The summary lines of ``gaze-object-detector bench node`` (see :mod:`..bench.node`)."""

from __future__ import annotations

from collections.abc import Sequence
import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from gaze_object_detector.bench.rates import RateResult


def _median(values: list[float]) -> float:
    return float(np.median(values)) if values else math.nan


def paired_gaps(results: Sequence[RateResult], rate: float = 200.0) -> list[float]:
    """Per round, the detector's p50 minus the echo floor's of the same round (ms)."""
    p50 = {(r.target, r.pass_): r.p50_ms for r in results if r.rate == rate}
    return [p50[('detector', k)] - p50[('echo', k)]
            for k in sorted({k for _, k in p50})
            if ('detector', k) in p50 and ('echo', k) in p50]


def summary(results: Sequence[RateResult]) -> list[str]:
    """Compare the targets of ``bench node`` (a list of ``RateResult``).

    The detector with the echo floor (medians over the rounds of the p50 at 200 Hz); then
    the highest sustained rate of every target.
    """
    def at(target: str, rate: float) -> RateResult | None:
        rows = sorted((r for r in results if r.target == target and r.rate == rate),
                      key=lambda r: r.p50_ms)
        return rows[(len(rows) - 1) // 2] if rows else None

    def best(target: str) -> RateResult | None:
        tops = []
        for k in sorted({r.pass_ for r in results}):
            ok = [r for r in results if r.target == target and r.pass_ == k and r.sustained]
            if ok:
                tops.append(ok[-1])
        tops.sort(key=lambda r: r.rate)
        return tops[(len(tops) - 1) // 2] if tops else None

    lines: list[str] = []
    echo, det = at('echo', 200.0), at('detector', 200.0)
    if echo and det:
        lines += ['', f'  at 200 Hz, evaluating every sample: detector p50 {det.p50_ms:.3f} ms '
                      f'= echo floor {echo.p50_ms:.3f} ms {det.p50_ms - echo.p50_ms:+.3f} ms '
                      f'(goal <= +0.5), p99 {det.p99_ms:.3f} ms (goal < 5); CPU '
                      f'{100 * det.cpu_share:.1f}% vs {100 * echo.cpu_share:.1f}% of one core']
        pairs = paired_gaps(results)
        if len(pairs) > 1:
            lines.append('  per round, detector - echo of the same round: ' + ', '.join(
                f'{d:+.3f}' for d in pairs) + f' ms; median {_median(pairs):+.3f} ms (each '
                'pair shares its load: the steadier figure on a shared machine)')
    for name in dict.fromkeys(r.target for r in results):
        last = [r for r in results if r.target == name][-1]
        top = best(name)
        lines.append(f'  sustained {name}: ' + (
            'none' if top is None else
            f'{top.rate:.0f} Hz ({100 * top.input_share:.1f}% taken, p99 {top.p99_ms:.2f} ms, '
            f'CPU {100 * top.cpu_share:.0f}%)' + (
                ' - the highest rate tried' if top.rate == last.rate else
                f'; not {last.rate:.0f} Hz')))
    return lines
