"""Named depth models of the simulator: the depth a tracker reports for the fixated distance.

:func:`apply_depth_model` turns the noise-free fixated distance of every gaze sample into
the depth an eye tracker would report (``PointStamped.z``):

- ``clean``: the simulator's original noise, about 7 % log-normal at every distance (a
  smooth 6 % Ornstein-Uhlenbeck part with a 0.5 s time constant times 3 % white noise);
- ``vergence``: the depth a binocular tracker computes from the vergence angle of the two
  visual axes, with the angular noise measured on the real Neon recording of
  ``test/data/neon_demo_recording`` (``experiments/calibrate_vergence.py``): the depth error grows
  with distance (about sd(angle) / vergence angle) and a measured angle at or below zero
  (the axes parallel or diverging) gives no depth (NaN);
- ``constant``: one distance per recording with a small jitter, as Pupil Core's monocular
  gaze mapper reports (a real recording: 534-633 mm p5-p95 over 86 s);
- ``none``: no depth at all (NaN), as Pupil Invisible;
- ``lognormal:SD``: multiplicative heavy-tailed, correlated noise whose sd of log depth is
  ``SD`` (for depth-noise sweeps).

NaN in the input stays NaN. Everything is drawn from the given generator, so a model is
deterministic for a seed.
"""

from __future__ import annotations

import math

from gaze_object_detector.core.errors import SimulationError
import numpy as np

#: The named models; ``lognormal:SD`` (SD > 0, the sd of log depth) is accepted as well.
DEPTH_MODELS: tuple[str, ...] = ('clean', 'vergence', 'constant', 'none')

#: What each simulated camera's tracker gives (Pupil Core binocular: vergence; its
#: monocular mapper would be ``constant``).
CAMERA_DEFAULT_DEPTH: dict[str, str] = {'pupil-invisible': 'none', 'neon': 'vergence',
                                        'pupil-core': 'vergence'}

#: Prefix of the sweep model ``lognormal:SD``.
LOGNORMAL_PREFIX = 'lognormal:'

# --- vergence: calibrated on the real Neon recording (experiments/calibrate_vergence.py) -----
# The real recording's horizontal vergence angle within its 23 fixations: about 35-50 % of
# its variance is white (the autocorrelation is 0.48 at one 5 ms sample, 0.30 at 5, 0.18 at
# 10); within a fixation it is Gaussian (excess kurtosis 0.00 once scaled by the fixation's
# own sd), but that sd differs between fixations (0.51-1.31 deg), which makes the pooled
# noise heavy-tailed (excess kurtosis 0.78). The model: white plus Ornstein-Uhlenbeck noise
# times a slowly varying log-normal scale (a scale mixture of Gaussians: heavy-tailed and
# correlated). The constants below were chosen on a small grid so that the script's
# statistics of the model match the real ones (docs/simulator.md has the table); the p90 of
# the per-fixation sd stays lower than the real one (1.0 against 1.19 deg): a wider scale
# would overshoot the kurtosis.
#: Inter-eye distance of the model wearer (mm): the recording's ``wearer_ied``.
WEARER_IED_MM = 63.0
#: Stationary sd of the vergence-angle noise (degrees).
VERGENCE_SD_DEG = 0.95
#: Share of its variance that is white (sample to sample); the rest is correlated.
VERGENCE_WHITE_SHARE = 0.35
#: Time constant of the correlated part (s).
VERGENCE_TAU_S = 0.1
#: sd of the log of the noise scale (its spread between fixations; the heavy tail).
VERGENCE_SCALE_SD = 0.2
#: Time constant of the noise scale (s): it holds over several fixations.
VERGENCE_SCALE_TAU_S = 2.0

# --- constant: Pupil Core's monocular mapper (a real recording, 534-633 mm p5-p95) ------
#: Median of the per-recording distance (m): the middle of the real recording's range.
CONSTANT_MEDIAN_M = 0.58
#: Spread of the per-recording distance between recordings (sd of log; an assumption: one
#: real recording shows only one level).
CONSTANT_SPREAD = 0.1
#: Jitter within a recording (sd of log): the real p5-p95 range is 3.3 sd of about 30 mm.
CONSTANT_JITTER = 0.05
#: Time constant of the jitter (s; an assumption).
CONSTANT_TAU_S = 0.5

# --- lognormal:SD: how the sd of log depth is shared -------------------------------------
#: Share of the variance in the slow part; the rest is white Student-t noise.
LOGNORMAL_SLOW_SHARE = 0.5
#: Time constant of the slow part (s).
LOGNORMAL_TAU_S = 0.5
#: Degrees of freedom of the white part.
LOGNORMAL_NU = 4.0


def _allowed() -> str:
    return ', '.join(DEPTH_MODELS) + f', {LOGNORMAL_PREFIX}SD (0 < SD <= 5)'


def lognormal_sd(name: str) -> float | None:
    """Return the SD of ``lognormal:SD`` (``None`` for another name); SimulationError if bad."""
    if not isinstance(name, str) or not name.startswith(LOGNORMAL_PREFIX):
        return None
    text = name[len(LOGNORMAL_PREFIX):]
    try:
        sd = float(text)
    except ValueError:
        sd = math.nan
    if not (math.isfinite(sd) and 0.0 < sd <= 5.0):
        raise SimulationError(f'depth model {name!r}: SD must be a number in (0, 5], got '
                              f'{text!r}; allowed: {_allowed()}')
    return sd


def check_depth_model(name: object) -> str:
    """Return ``name`` if it is a depth model; SimulationError naming the allowed ones."""
    if isinstance(name, str) and (name in DEPTH_MODELS or lognormal_sd(name) is not None):
        return name
    raise SimulationError(f'unknown depth model {name!r}; allowed: {_allowed()}')


def resolve_depth_model(name: object, camera: str) -> str:
    """Resolve ``camera`` (the tracker's own, :data:`CAMERA_DEFAULT_DEPTH`) or check ``name``."""
    if name == 'camera':
        if camera not in CAMERA_DEFAULT_DEPTH:
            raise SimulationError(f'depth model camera: no default for camera {camera!r}; '
                                  f'known: {sorted(CAMERA_DEFAULT_DEPTH)}')
        return CAMERA_DEFAULT_DEPTH[camera]
    return check_depth_model(name)


def ou(rng: np.random.Generator, t_s: np.ndarray, tau_s: float, sd: float) -> np.ndarray:
    """Stationary Ornstein-Uhlenbeck noise (sd ``sd``, time constant ``tau_s``) at ``t_s``.

    Exact on irregular times: each step decays by ``exp(-dt / tau)``.
    """
    n = len(t_s)
    out = np.empty(n)
    if n == 0:
        return out
    dt = np.diff(np.asarray(t_s, dtype=np.float64), prepend=t_s[0])
    decay = np.exp(-np.maximum(dt, 0.0) / tau_s)
    step = np.sqrt(1.0 - decay * decay) * sd
    e = rng.standard_normal(n)
    prev = e[0] * sd
    out[0] = prev
    for i in range(1, n):           # a recursion: no vectorised form that stays stable
        prev = float(decay[i]) * prev + float(step[i]) * float(e[i])
        out[i] = prev
    return out


def student_t(rng: np.random.Generator, n: int, nu: float, sd: float) -> np.ndarray:
    """White Student-t noise with ``nu`` (> 2) degrees of freedom scaled to sd ``sd``."""
    return rng.standard_t(nu, n) * (sd * math.sqrt((nu - 2.0) / nu))


def _clean(rng: np.random.Generator, depth: np.ndarray) -> np.ndarray:
    """Apply the simulator's original depth noise, draw for draw (5 ms steps, as it was)."""
    from gaze_object_detector.data.simulate.gaze import lowpass

    n = len(depth)
    return depth * np.exp(lowpass(rng, n, 0.005, 0.5, 0.06) + rng.normal(0, 0.03, n))


def vergence_depth(depth: np.ndarray, noise_deg: np.ndarray,
                   ied_mm: float = WEARER_IED_MM) -> np.ndarray:
    """Depth (m) from the true vergence angle of ``depth`` plus ``noise_deg``; NaN if <= 0."""
    half = ied_mm / 2000.0
    angle = 2.0 * np.arctan2(half, depth) + np.radians(noise_deg)
    with np.errstate(divide='ignore', invalid='ignore'):
        return np.where(angle > 0.0, half / np.tan(angle / 2.0), np.nan)


def vergence_noise(rng: np.random.Generator, t_s: np.ndarray) -> np.ndarray:
    """Vergence-angle noise (degrees) at ``t_s``: white plus correlated, a varying scale."""
    white = rng.standard_normal(len(t_s)) * math.sqrt(VERGENCE_WHITE_SHARE)
    slow = ou(rng, t_s, VERGENCE_TAU_S, math.sqrt(1.0 - VERGENCE_WHITE_SHARE))
    lam = VERGENCE_SCALE_SD
    scale = np.exp(ou(rng, t_s, VERGENCE_SCALE_TAU_S, lam) - lam * lam)   # E[scale^2] = 1
    return VERGENCE_SD_DEG * scale * (white + slow)


def _constant(rng: np.random.Generator, depth: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    level = CONSTANT_MEDIAN_M * math.exp(CONSTANT_SPREAD * float(rng.standard_normal()))
    return level * np.exp(ou(rng, t_s, CONSTANT_TAU_S, CONSTANT_JITTER)) + depth * 0.0


def _lognormal(rng: np.random.Generator, depth: np.ndarray, t_s: np.ndarray,
               sd: float) -> np.ndarray:
    slow = ou(rng, t_s, LOGNORMAL_TAU_S, sd * math.sqrt(LOGNORMAL_SLOW_SHARE))
    white = student_t(rng, len(t_s), LOGNORMAL_NU, sd * math.sqrt(1.0 - LOGNORMAL_SLOW_SHARE))
    return depth * np.exp(slow + white)


def apply_depth_model(name: str, rng: np.random.Generator, depth_m: np.ndarray,
                      t_s: np.ndarray) -> np.ndarray:
    """Return the measured depth (m) for the noise-free fixated distance ``depth_m`` at ``t_s``.

    Pure (a new array; the inputs are not changed) and deterministic given ``rng``. NaN in
    ``depth_m`` stays NaN.

    Raises:
        SimulationError: an unknown model name, or ``depth_m`` and ``t_s`` differ in shape.
    """
    check_depth_model(name)
    depth = np.asarray(depth_m, dtype=np.float64)
    t = np.asarray(t_s, dtype=np.float64)
    if depth.ndim != 1 or depth.shape != t.shape:
        raise SimulationError(f'depth model {name!r}: depth_m {depth.shape} and t_s '
                              f'{t.shape} must be 1-D of one length')
    if name == 'clean':
        return _clean(rng, depth)
    if name == 'none':
        return np.full(depth.shape, np.nan)
    if name == 'vergence':
        return vergence_depth(depth, vergence_noise(rng, t))
    if name == 'constant':
        return _constant(rng, depth, t)
    sd = lognormal_sd(name)
    assert sd is not None
    return _lognormal(rng, depth, t, sd)
