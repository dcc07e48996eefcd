"""The simulator's ``vergence`` depth model beside the real Neon recording it is calibrated on.

    .venv/bin/python experiments/calibrate_vergence.py \
        [--recording test/data/neon_demo_recording] [--repeats 40] [--seed 0]

Reads the real Neon recording (Pupil Labs' demo recording, MIT; see its README) through
``pupil_labs.neon_recording``: the eye state (eyeball centres, optical axes) of both eyes at
200 Hz and Neon's own fixations. The horizontal angle between the two visual axes
(``core.vergence``: optical axes turned nasally by kappa) is taken within each fixation
(samples in a blink or not worn left out), and these statistics are printed:

- sd of the angle within a fixation: median and p90 over the fixations (>= 10 samples);
- sample to sample: sd of the successive differences over sqrt(2) (white-noise sd);
- tail weight: excess kurtosis of the deviations from each fixation's mean (0: Gaussian);
- the pooled autocorrelation of those deviations at 1, 5 and 10 samples, and the lag at
  which it falls below 1/e (ms);
- the depth error this implies, sd(angle) / vergence angle, at 0.5, 0.8, 1.5 and 3 m for the
  wearer's inter-eye distance;
- the median vergence depth within the fixations.

Beside them, the same statistics of the simulator's ``vergence`` model
(``data/simulate/depth.py``) on simulated held fixations: the real fixations' durations,
each ``--repeats`` times, at the real median depth, 200 Hz; the simulated depth is turned
back into the angle it implies. And the model's own relative depth sd at each distance.
The constants of the ``vergence`` model are chosen so that the two columns agree; the
table in docs/simulator.md is this script's output.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from gaze_object_detector.core.vergence import horizontal_vergence_deg, vergence_z
from gaze_object_detector.data.simulate.depth import apply_depth_model, WEARER_IED_MM
import numpy as np

REPO = Path(__file__).resolve().parents[1]
DISTANCES_M = (0.5, 0.8, 1.5, 3.0)
MIN_SAMPLES = 10


def segment_stats(segments: list[np.ndarray], dt_s: float) -> dict[str, float]:
    """Statistics of the angle (degrees) within held fixations (one array per fixation)."""
    segs = [s[np.isfinite(s)] for s in segments]
    segs = [s for s in segs if len(s) >= MIN_SAMPLES]
    sds = np.array([s.std(ddof=1) for s in segs])
    diffs = np.concatenate([np.diff(s) for s in segs])
    dev = np.concatenate([s - s.mean() for s in segs])
    lags = np.arange(1, 40)
    acf = np.array([np.mean(np.concatenate([(s - s.mean())[:-k] * (s - s.mean())[k:]
                                            for s in segs if len(s) > k])) for k in lags])
    acf = acf / np.mean(dev * dev)
    below = np.flatnonzero(acf < math.exp(-1.0))
    if len(below) == 0:
        tau = math.nan
    elif below[0] == 0:
        tau = dt_s * (1.0 - math.exp(-1.0)) / (1.0 - acf[0])   # within the first lag
    else:
        k = below[0]
        frac = (acf[k - 1] - math.exp(-1.0)) / (acf[k - 1] - acf[k])
        tau = dt_s * (lags[k - 1] + frac)
    return {'fixations': float(len(segs)), 'sd_median': float(np.median(sds)),
            'sd_p90': float(np.percentile(sds, 90)),
            'step_sd': float(diffs.std() / math.sqrt(2.0)),
            'kurtosis': float(np.mean(dev ** 4) / np.mean(dev ** 2) ** 2 - 3.0),
            'tau_ms': 1e3 * tau, 'acf1': float(acf[0]), 'acf5': float(acf[4]),
            'acf10': float(acf[9])}


def depth_error(sd_deg: float, distance_m: float, ied_mm: float) -> float:
    """Relative depth error sd(angle) / vergence angle at ``distance_m``."""
    return math.radians(sd_deg) / (2.0 * math.atan(ied_mm / 2000.0 / distance_m))


def real_segments(folder: Path) -> tuple[list[np.ndarray], float, float, list[float], float]:
    """Return the angle per fixation, median depth, sample step, durations, wearer's IED."""
    import pupil_labs.neon_recording as nr

    rec = nr.open(folder)
    eye = rec.eyeball
    t = np.asarray(eye.time, dtype=np.int64)
    angle = horizontal_vergence_deg(np.asarray(eye.optical_axis_left),
                                    np.asarray(eye.optical_axis_right))
    z = vergence_z(np.asarray(eye.center_left), np.asarray(eye.optical_axis_left),
                   np.asarray(eye.center_right), np.asarray(eye.optical_axis_right))
    bad = np.zeros(len(t), bool)
    for lo, hi in zip(np.asarray(rec.blinks.start_time), np.asarray(rec.blinks.stop_time)):
        bad |= (t >= lo) & (t <= hi)
    worn = rec.worn
    bad |= np.asarray(worn.worn)[np.clip(np.searchsorted(worn.time, t, 'right') - 1, 0,
                                         len(worn.time) - 1)] == 0
    angle[bad], z[bad] = np.nan, np.nan
    segs, depths, durations = [], [], []
    for lo, hi in zip(np.asarray(rec.fixations.start_time), np.asarray(rec.fixations.stop_time)):
        inside = (t >= lo) & (t <= hi)
        segs.append(angle[inside])
        depths.append(z[inside])
        durations.append((hi - lo) / 1e9)
    step = float(np.median(np.diff(t))) / 1e9
    ied = float(rec.info.get('wearer_ied') or WEARER_IED_MM)
    return segs, float(np.nanmedian(np.concatenate(depths))), step, durations, ied


def simulated_segments(durations: list[float], depth_m: float, step_s: float, repeats: int,
                       seed: int, ied_mm: float) -> list[np.ndarray]:
    """Return the ``vergence`` model's angle on held fixations of the given durations."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(repeats):
        for seconds in durations:
            t = np.arange(0.0, seconds, step_s)
            z = apply_depth_model('vergence', rng, np.full(len(t), depth_m), t)
            out.append(np.degrees(2.0 * np.arctan2(ied_mm / 2000.0, z)))
    return out


def model_depth_sd(distance_m: float, seed: int) -> tuple[float, float]:
    """Return the sd of log depth and the share without depth (diverging) of the model.

    Over 60 s held at ``distance_m``.
    """
    t = np.arange(0.0, 60.0, 0.005)
    z = apply_depth_model('vergence', np.random.default_rng(seed), np.full(len(t), distance_m),
                          t)
    ok = np.isfinite(z)
    return float(np.std(np.log(z[ok]))), float(1.0 - ok.mean())


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--recording', type=Path,
                        default=REPO / 'test' / 'data' / 'neon_demo_recording')
    parser.add_argument('--repeats', type=int, default=40,
                        help='simulated copies of each real fixation (40)')
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args()
    segs, depth, step, durations, ied = real_segments(args.recording)
    real = segment_stats(segs, step)
    sim = segment_stats(simulated_segments(durations, depth, step, args.repeats, args.seed,
                                           ied), step)
    print(f'{args.recording.name}: {len(durations)} fixations, median vergence depth within '
          f'them {depth:.3f} m, IED {ied:g} mm; simulated: {args.repeats} x each fixation '
          f'held at {depth:.3f} m (seed {args.seed})\n')
    print('| statistic | real | simulated `vergence` |\n|---|---:|---:|')
    rows = [('fixations with >= 10 samples', 'fixations', '{:.0f}'),
            ('sd of the angle within a fixation, median (deg)', 'sd_median', '{:.2f}'),
            ('sd within a fixation, p90 (deg)', 'sd_p90', '{:.2f}'),
            ('sample to sample, sd(diff)/sqrt(2) (deg)', 'step_sd', '{:.2f}'),
            ('excess kurtosis of the deviations', 'kurtosis', '{:.2f}'),
            ('', 'acf1', '{:.2f}'),
            ('', 'acf5', '{:.2f}'), ('', 'acf10', '{:.2f}'),
            ('autocorrelation time, 1/e (ms)', 'tau_ms', '{:.1f}')]
    for label, key, fmt in rows:
        label = label or f'autocorrelation at {key[3:]} samples'
        print(f'| {label} | {fmt.format(real[key])} | {fmt.format(sim[key])} |')
    for d in DISTANCES_M:
        print(f'| depth error at {d:g} m, sd(angle)/vergence | '
              f'{100 * depth_error(real["sd_median"], d, ied):.0f}% | '
              f'{100 * depth_error(sim["sd_median"], d, ied):.0f}% |')
    for d in DISTANCES_M:
        sd, lost = model_depth_sd(d, args.seed)
        print(f'| `vergence` model over 60 s at {d:g} m: sd of log depth; share without '
              f'depth | | {100 * sd:.0f}%; {100 * lost:.1f}% |')
    print(f'| median depth within fixations (m) | {depth:.3f} | |')


if __name__ == '__main__':
    main()
