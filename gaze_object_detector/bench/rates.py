"""What ``bench node`` and ``bench bridge`` share: one target at one rate, and its report.

Each bench measures targets (a floor and the node under test) at rising rates until one is
not sustained, and prints one row per (target, rate) and one "sustained" line per target.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
import contextlib
import dataclasses
import math
from pathlib import Path
import subprocess
import sys
import tempfile

from gaze_object_detector.core.errors import GazeDetectorError
import numpy as np


@dataclasses.dataclass
class RateResult:
    """One target at one rate.

    Attributes:
        target: What was measured (``echo``, ``detector``, ``relay``, ``bridge``, ...).
        rate: Input rate in Hz.
        sent: Samples sent.
        answered: Answers received (with a latency).
        p50_ms: Median latency in ms (NaN without answers).
        p99_ms: 99th percentile latency in ms.
        expected: Answers expected (default: one per sample sent).
        received: Samples the target counted itself (None: not known; ``answered`` counts).
        cpu_share: CPU share of one core of the target's process (NaN: not measured).
        min_share: Sustained if at least this share of the input was taken ...
        max_p99_ms: ... and p99 stays under this.
        pass_: The round (interleaved passes of `bench node --rounds`) it was measured in.
    """

    target: str
    rate: float
    sent: int
    answered: int
    p50_ms: float
    p99_ms: float
    expected: float | None = None
    received: int | None = None
    cpu_share: float = math.nan
    min_share: float = 1.0
    max_p99_ms: float = math.inf
    pass_: int = 0

    @property
    def share(self) -> float:
        """Answered share of the expected answers."""
        expected = self.sent if self.expected is None else self.expected
        return min(self.answered / expected, 1.0) if expected else 0.0

    @property
    def input_share(self) -> float:
        """Share of the sent samples the target counted (unknown: the answered share)."""
        if self.received is None:
            return self.share
        return self.received / self.sent if self.sent else 0.0

    @property
    def sustained(self) -> bool:
        """Input taken and answered (``min_share``, answers 2 points less) and p99 bounded."""
        answers = self.min_share - 0.02 if self.min_share < 1.0 else 1.0
        return (self.input_share >= self.min_share and self.share >= answers
                and self.p99_ms < self.max_p99_ms)


def percentiles_ms(latency_s: np.ndarray) -> tuple[float, float]:
    """p50 and p99 in ms of the finite latencies (s); NaN, NaN without any."""
    lat = latency_s[np.isfinite(latency_s)]
    if not len(lat):
        return math.nan, math.nan
    p50, p99 = np.percentile(lat, [50, 99]) * 1e3
    return float(p50), float(p99)


def until_not_sustained(rates: Sequence[float],
                        measure: Callable[[float], RateResult]) -> list[RateResult]:
    """Measure each rate in turn; stop after the first above 200 Hz that is not sustained."""
    results = []
    for rate in rates:
        results.append(measure(rate))
        if rate > 200.0 and not results[-1].sustained:
            break
    return results


@contextlib.contextmanager
def child_log(prefix: str) -> Iterator[Path]:
    """Run a bench: yield the log file of its children, with a short GIL switch interval.

    The thread that receives the answers must not wait 5 ms for the GIL. A
    :class:`GazeDetectorError` inside gets the log's tail appended; a clean run removes it.
    """
    switch = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)
    log = Path(tempfile.mkstemp(prefix=prefix, suffix='.log')[1])
    try:
        yield log
    except GazeDetectorError as err:
        raise GazeDetectorError(f'{err}; its log: {log.read_text()[-2000:]}') from None
    finally:
        sys.setswitchinterval(switch)
    log.unlink(missing_ok=True)


def stop(child: subprocess.Popen) -> None:
    """Terminate a target's child process (kill it after 10 s)."""
    child.terminate()
    try:
        child.wait(timeout=10)
    except subprocess.TimeoutExpired:
        child.kill()
        child.wait()


def at(results: list[RateResult], target: str, rate: float) -> RateResult | None:
    """Return the result of ``target`` at ``rate`` (None: not measured)."""
    return next((r for r in results if r.target == target and r.rate == rate), None)


def sustained_lines(results: list[RateResult], describe: Callable[[RateResult], str],
                    goals: dict[str, str] | None = None) -> list[str]:
    """One line per target: the highest sustained rate (``describe``), and the next tried."""
    lines = []
    for name in dict.fromkeys(r.target for r in results):
        tried = [r for r in results if r.target == name]
        ok = [r for r in tried if r.sustained]
        top = ok[-1] if ok else None
        lines.append(f'  sustained {name}: ' + (
            'none' if top is None else f'{top.rate:.0f} Hz ({describe(top)})' + (
                ' - the highest rate tried' if top is tried[-1] else
                f'; not {tried[-1].rate:.0f} Hz ({tried[-1].answered} of '
                f'{tried[-1].sent} answered)')) + (goals or {}).get(name, ''))
    return lines
