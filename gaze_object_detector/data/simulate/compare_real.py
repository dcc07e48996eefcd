"""Compare simulated gaze dynamics with a real Pupil Invisible export.

Two kinds of event come into the table, and the table says which is which:

* *reported events*: the real export's own ``fixations.csv`` / ``blinks.csv`` (Pupil Cloud's
  detectors) and, for the simulation, its ground-truth event list (what the simulator
  generated);
* *I-VT events*: one simple velocity-threshold detector (:func:`ivt`) applied in the same
  way to the real and to the simulated gaze, which is the fair comparison.

Pure NumPy (matplotlib, Agg backend, only for the optional figure).
"""

from __future__ import annotations

from collections.abc import Sequence
import dataclasses
import math
from pathlib import Path
from typing import Any

from gaze_object_detector.data.importers.pupil_cloud import import_pupil_cloud
from gaze_object_detector.data.readers import CsvTable
from gaze_object_detector.data.recording import Recording
from gaze_object_detector.data.simulate.camera import PUPIL_INVISIBLE
from gaze_object_detector.data.simulate.dataset import simulate_many
from gaze_object_detector.data.simulate.simulation import Simulation
import numpy as np

PX_PER_DEG = PUPIL_INVISIBLE.px_per_deg

QUANTILES = (5, 25, 50, 75, 95)
#: Columns read from the export's ``fixations.csv``.
FIXATION_COLUMNS = ('start timestamp [ns]', 'end timestamp [ns]', 'fixation x [px]',
                    'fixation y [px]')


@dataclasses.dataclass(frozen=True)
class Events:
    """Fixations and saccades found in (or generated for) a gaze stream.

    Attributes:
        fixation_s: Fixation durations in seconds.
        saccade_deg: Saccade amplitudes in degrees.
        blink_s: Blink (or gap) durations in seconds.
    """

    fixation_s: np.ndarray
    saccade_deg: np.ndarray
    blink_s: np.ndarray


def velocity_deg_s(t_ns: np.ndarray, xy: np.ndarray, px_per_deg: float = PX_PER_DEG,
                   half: int = 2) -> np.ndarray:
    """Gaze speed (deg/s) per sample by central differences over ``2 * half`` intervals.

    NaN where a neighbour is invalid or at the ends.
    """
    n = len(t_ns)
    speed = np.full(n, np.nan)
    if n <= 2 * half:
        return speed
    dt = (t_ns[2 * half:] - t_ns[:-2 * half]) / 1e9
    dist = np.hypot(*(xy[2 * half:] - xy[:-2 * half]).T) / px_per_deg
    with np.errstate(invalid='ignore', divide='ignore'):
        speed[half:-half] = np.where(dt > 0, dist / dt, np.nan)
    return speed


def _runs(mask: np.ndarray) -> np.ndarray:
    """(k, 2) start/stop indices of the runs of True in ``mask``."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return np.stack([np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)], axis=1)


def ivt(t_ns: np.ndarray, xy: np.ndarray, threshold_deg_s: float = 50.0,
        min_fixation_s: float = 0.06, px_per_deg: float = PX_PER_DEG) -> Events:
    """Identification by velocity threshold (Salvucci and Goldberg 2000), kept simple.

    Samples slower than ``threshold_deg_s`` (speed over about 20 ms) are fixation samples;
    runs of them lasting at least ``min_fixation_s`` are fixations. A saccade is a run of
    fast samples between two fixations with no invalid sample; its amplitude is the
    distance from the last sample of one fixation to the first of the next. Gaps are runs of
    invalid samples.
    """
    valid = np.isfinite(xy).all(axis=1)
    speed = velocity_deg_s(t_ns, xy, px_per_deg)
    slow = valid & (speed < threshold_deg_s)
    runs = _runs(slow)
    duration = (t_ns[np.maximum(runs[:, 1] - 1, 0)] - t_ns[runs[:, 0]]) / 1e9
    fix = runs[duration >= min_fixation_s]
    amps = []
    for (_, stop), (start, _) in zip(fix[:-1], fix[1:]):
        if valid[stop - 1:start + 1].all():
            amps.append(math.hypot(*(xy[start] - xy[stop - 1])) / px_per_deg)
    gaps = _runs(~valid)
    gap_s = np.array([(t_ns[min(b, len(t_ns) - 1)] - t_ns[max(a - 1, 0)]) / 1e9
                      for a, b in gaps if a > 0 and b < len(t_ns)])
    fix_s = (t_ns[fix[:, 1] - 1] - t_ns[fix[:, 0]]) / 1e9 if len(fix) else np.zeros(0)
    return Events(np.asarray(fix_s, float), np.asarray(amps, float), gap_s)


def real_events(export_dir: Path | str) -> tuple[Recording, Events]:
    """Read the real export and its own (Pupil Cloud) fixations and blinks.

    Saccade amplitudes of the export are the distances between successive fixation
    centres (``fixation x/y [px]``) of fixations less than 100 ms apart.

    Raises:
        RecordingError: the export is missing or malformed.
    """
    export_dir = Path(export_dir)
    recording = import_pupil_cloud(export_dir)
    fix = CsvTable(export_dir / 'fixations.csv', FIXATION_COLUMNS)
    start, _ = fix.times('start timestamp [ns]')
    end, _ = fix.times('end timestamp [ns]')
    centre = np.column_stack([fix.floats('fixation x [px]'),
                              fix.floats('fixation y [px]')]).reshape(-1, 2)
    blinks = CsvTable(export_dir / 'blinks.csv', ['duration [ms]']).floats('duration [ms]') / 1e3
    close = (start[1:] - end[:-1]) < 100e6
    amps = np.hypot(*(centre[1:] - centre[:-1]).T)[close] / PX_PER_DEG
    return recording, Events((end - start) / 1e9, amps, blinks)


def simulated_events(sim: Simulation) -> Events:
    """Return the simulator's ground truth: generated fixations, saccades and blinks."""
    fix = sim.fixations
    return Events((fix['end_ns'] - fix['start_ns']) / 1e9, sim.saccades['amplitude_deg'],
                  (sim.blinks[:, 1] - sim.blinks[:, 0]) / 1e9)


def _protocol_parts(rec: Recording) -> list[tuple[np.ndarray, np.ndarray]]:
    """Cut out the calibration and validation phases of a simulated recording."""
    parts = []
    for lo, hi in rec.meta.get('protocol', {}).values():
        keep = (rec.gaze_t >= lo) & (rec.gaze_t < hi)
        parts.append((rec.gaze_t[keep], rec.gaze_xyz[keep, :2]))
    return parts


def _merge(events: Sequence[Events]) -> Events:
    return Events(*(np.concatenate([getattr(e, f.name) for e in events])
                    for f in dataclasses.fields(Events)))


def _quantiles(values: np.ndarray, scale: float = 1.0, digits: int = 0) -> str:
    values = np.asarray(values, float)
    values = values[np.isfinite(values)]
    if not len(values):
        return 'n/a'
    q = np.percentile(values, QUANTILES) * scale
    return ' / '.join(f'{v:.{digits}f}' for v in q) + f' (n={len(values)})'


def _table(cols: Sequence[str], rows: Sequence[tuple[str, Sequence[Any], float, int]]
           ) -> list[str]:
    lines = ['| measure (p5 / p25 / p50 / p75 / p95) | ' + ' | '.join(cols) + ' |',
             '|---|' + '---|' * len(cols)]
    for name, values, scale, digits in rows:
        cells = ['' if v is None else _quantiles(v, scale, digits) for v in values]
        lines.append(f'| {name} | ' + ' | '.join(cells) + ' |')
    return lines


def _footer(rec: Recording, sims: Sequence[Simulation], proto: Sequence[tuple[Any, Any]],
            recordings: int, minutes: float, seed: int) -> str:
    rates = [f'{(len(s.recording.gaze_t) - 1) / s.recording.duration_s:.1f}' for s in sims]
    real_rate = (len(rec.gaze_t) - 1) / rec.duration_s
    return (f'Real: {rec.duration_s:.1f} s, {len(rec.gaze_t)} samples '
            f'({real_rate:.1f} Hz). Simulated: {recordings} x {minutes:g} min '
            f'(seed {seed}; {", ".join(rates)} Hz); calibration phases: '
            f'{sum(len(t) for t, _ in proto)} samples. I-VT: 50 deg/s over ~20 ms, '
            f'fixations >= 60 ms; {PX_PER_DEG:.2f} px/deg (focal 758 px).')


def compare(real: Path | str, seed: int = 0, recordings: int = 5, minutes: float = 5.0,
            figure: Path | str | None = None) -> str:
    """Compare the real export with simulated recordings in a Markdown table.

    Each cell gives the 5th / 25th / 50th / 75th / 95th percentile and the count. The
    simulated recordings are those of ``simulate_recordings(recordings, minutes, seed=seed)``
    (one per subject for the default 5). With ``figure``, also write a PNG of the
    distributions.
    """
    rec, real_reported = real_events(real)
    real_xy = rec.gaze_xyz[:, :2]
    sims = simulate_many(recordings, minutes, seed=seed)
    sim_reported = _merge([simulated_events(s) for s in sims])
    sim_ivt = _merge([ivt(s.recording.gaze_t, s.recording.gaze_xyz[:, :2]) for s in sims])
    proto = [part for s in sims for part in _protocol_parts(s.recording)]
    proto_ivt = _merge([ivt(t, xy) for t, xy in proto if len(t)])
    real_ivt = ivt(rec.gaze_t, real_xy)

    def speeds(t: np.ndarray, xy: np.ndarray) -> np.ndarray:
        return velocity_deg_s(t, xy, half=1)

    def intervals(t: np.ndarray) -> np.ndarray:
        return np.diff(t) / 1e6

    sim_speed = np.concatenate([speeds(s.recording.gaze_t, s.recording.gaze_xyz[:, :2])
                                for s in sims])
    proto_speed = np.concatenate([speeds(t, xy) for t, xy in proto if len(t)])
    sim_dt = np.concatenate([intervals(s.recording.gaze_t) for s in sims])
    cols = ('real: Pupil Cloud events', 'real: I-VT', 'sim: ground truth', 'sim: I-VT',
            'sim calibration phases: I-VT')
    rows = [
        ('fixation duration [ms]', (real_reported.fixation_s, real_ivt.fixation_s,
                                    sim_reported.fixation_s, sim_ivt.fixation_s,
                                    proto_ivt.fixation_s), 1e3, 0),
        ('saccade amplitude [deg]', (real_reported.saccade_deg, real_ivt.saccade_deg,
                                     sim_reported.saccade_deg, sim_ivt.saccade_deg,
                                     proto_ivt.saccade_deg), 1.0, 1),
        ('blink [ms] (sim: generated blinks; I-VT: NaN gaps)',
         (real_reported.blink_s, real_ivt.blink_s, sim_reported.blink_s, sim_ivt.blink_s,
          proto_ivt.blink_s), 1e3, 0),
        ('sample-to-sample speed [deg/s]', (None, speeds(rec.gaze_t, real_xy), None,
                                            sim_speed, proto_speed), 1.0, 1),
        ('inter-sample interval [ms]', (None, intervals(rec.gaze_t), None, sim_dt, None),
         1.0, 2),
    ]
    lines = _table(cols, rows)
    long_real = np.mean(np.abs(intervals(rec.gaze_t) - 8) < 2) * 100
    long_sim = np.mean(np.abs(sim_dt - 8) < 2) * 100
    lines.append(f'| inter-sample intervals of 6-10 ms [%] | | {long_real:.1f} | | '
                 f'{long_sim:.1f} | |')
    lines += ['', _footer(rec, sims, proto, recordings, minutes, seed)]
    if figure is not None:
        _figure(Path(figure), (real_reported, real_ivt, sim_reported, sim_ivt),
                (speeds(rec.gaze_t, real_xy), sim_speed, proto_speed))
    return '\n'.join(lines)


def _figure(path: Path, events: Sequence[Events], speeds: Sequence[np.ndarray]) -> None:
    """Histograms (fraction per logarithmic bin) of the compared distributions."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    def hist(ax: Any, values: np.ndarray, bins: np.ndarray, label: str) -> None:
        values = values[np.isfinite(values)]
        if len(values):
            ax.hist(values, bins=bins, weights=np.full(len(values), 1.0 / len(values)),
                    histtype='step', label=label)

    names = ('real (Pupil Cloud)', 'real (I-VT)', 'sim (ground truth)', 'sim (I-VT)')
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    panels = (('fixation duration [ms]', 'fixation_s', 1e3, np.geomspace(40, 8000, 25)),
              ('saccade amplitude [deg]', 'saccade_deg', 1.0, np.geomspace(0.3, 60, 25)))
    for ax, (title, field, scale, bins) in zip(axes, panels):
        for name, ev in zip(names, events):
            hist(ax, getattr(ev, field) * scale, bins, name)
        ax.set_xlabel(title)
    bins = np.geomspace(0.3, 1000, 40)
    for name, speed in zip(('real', 'sim (all)', 'sim (calibration phases)'), speeds):
        hist(axes[2], speed, bins, name)
    axes[2].set_xlabel('sample-to-sample speed [deg/s]')
    for ax in axes:
        ax.set_xscale('log')
        ax.set_ylabel('fraction per bin')
        ax.legend(fontsize=7)
    fig.suptitle('Simulated (gaze_object_detector simulate, seed 0) vs a real Pupil Invisible '
                 'export (17 s, poster task)')
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f'.{path.name}.tmp.png')
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


__all__ = ['Events', 'compare', 'ivt', 'real_events', 'simulated_events',
           'velocity_deg_s']
