"""One simulated recording with its ground truth: :func:`simulate`.

Ties a scenario (:mod:`.scenarios`), a camera (:mod:`.camera`), a subject
(:mod:`.subjects`), the gaze dynamics (:mod:`.gaze`) and the tracker's depth
(:mod:`.depth`) together. All randomness of a recording comes from one
``numpy.random.Generator`` seeded by the recording's seed, drawn in a fixed order, so a seed
gives the same recording byte for byte. The depth model (other than ``clean``) draws from a
second generator of its own (:data:`DEPTH_STREAM` of the same seed), and the main one makes
the ``clean`` model's draws whatever the model, so x, y, blinks, scene frames and boxes are
the same for every depth model and ``clean`` gives the recordings made before depth models
existed.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from gaze_object_detector.core.errors import SimulationError
from gaze_object_detector.core.ranges import MINUTES
from gaze_object_detector.data.recording import Recording
from gaze_object_detector.data.simulate import gaze
from gaze_object_detector.data.simulate.camera import Camera, camera, DEFAULT_CAMERA
from gaze_object_detector.data.simulate.depth import apply_depth_model, resolve_depth_model
from gaze_object_detector.data.simulate.scenarios import SCENARIOS
from gaze_object_detector.data.simulate.subjects import check_seed, subject_profile
from gaze_object_detector.data.simulate.subjects import SubjectProfile
import numpy as np

SIMULATOR_VERSION = 1

#: Spawn key of the depth model's generator: ``SeedSequence(seed, spawn_key=(DEPTH_STREAM,))``.
DEPTH_STREAM = 0x6465707468          # 'depth'

#: Defaults of the options of :func:`simulate` (documented in docs/simulator.md).
DEFAULT_OPTIONS: dict[str, Any] = {
    'protocol': True,            # calibration phase at the start, validation at the end
    'population_seed': 0,        # seeds the subjects' habits (simulate_recordings: its seed)
    'start_ns': 1_600_000_000_000_000_000,
    'size_median_px': 127.0,     # apparent size sqrt(w * h) at first sight, log-normal
    'size_sigma': 0.71,
    'share_jitter': 0.12,        # per-recording spread of the object share (log scale)
    'outdoor_fraction': 0.4,     # fraction of the free time spent outdoors
    'scenario': 'walk',          # see scenarios.SCENARIOS
    'camera': DEFAULT_CAMERA,    # see camera.CAMERAS
    'depth_model': 'clean',      # see depth.DEPTH_MODELS; 'camera': the camera's tracker's
}


@dataclasses.dataclass(frozen=True)
class Simulation:
    """A simulated recording with its ground truth.

    Attributes:
        recording: The recording as any importer would give it.
        episodes: Structured array (start_ns, end_ns, kind index into the scenario's
            ``KINDS``, label).
        fixations: Structured array (start_ns, end_ns, x, y, depth, episode) of the
            simulated fixations (x, y: the noise-free target at the fixation's start).
        saccades: Structured array (start_ns, end_ns, amplitude_deg).
        blinks: int64 (k, 2) start/end ns of blinks.
        dropouts: int64 (k, 2) start/end ns of tracking drop-outs.
        profile: The subject's habits.
    """

    recording: Recording
    episodes: np.ndarray
    fixations: np.ndarray
    saccades: np.ndarray
    blinks: np.ndarray
    dropouts: np.ndarray
    profile: SubjectProfile


def _number(value: Any, name: str, lo: float, hi: float, what: str) -> None:
    if (isinstance(value, bool) or not isinstance(value, (int, float))
            or not math.isfinite(value) or not lo <= value <= hi):
        raise SimulationError(f'{name} must be {what}, got {value!r}')


def check_parameters(minutes: Any, object_share: Any, options: dict[str, Any]) -> dict[str, Any]:
    """Check the parameters; return the options merged with their defaults."""
    unknown = sorted(set(options) - set(DEFAULT_OPTIONS))
    if unknown:
        raise SimulationError(f'unknown simulator option(s) {unknown}; known: '
                              f'{sorted(DEFAULT_OPTIONS)}')
    merged = {**DEFAULT_OPTIONS, **options}
    if merged['scenario'] not in SCENARIOS:
        raise SimulationError(f"unknown scenario {merged['scenario']!r}; known: "
                              f'{sorted(SCENARIOS)}')
    camera(merged['camera'])
    merged['depth_model'] = resolve_depth_model(merged['depth_model'], merged['camera'])
    check_seed(merged['population_seed'], 'population_seed')
    check_seed(merged['start_ns'], 'start_ns')
    if not 0.0 <= float(merged['outdoor_fraction']) <= 1.0:
        value = merged['outdoor_fraction']
        raise SimulationError(f'outdoor_fraction must be in [0, 1], got {value!r}')
    _number(minutes, 'minutes', MINUTES.lo, MINUTES.hi, MINUTES.describe())
    _number(object_share, 'object_share', 0.0, 1.0, 'in [0, 1]')
    seconds = float(minutes) * 60.0
    free = seconds - 2 * SCENARIOS[merged['scenario']].protocol_seconds(seconds)
    if merged['protocol'] and object_share * seconds > free:
        raise SimulationError(
            f'object_share {object_share} needs {object_share * seconds:.1f} s of objects '
            f'but the calibration and validation phases may leave only {free:.1f} s; lower '
            'it or disable the protocol (protocol=False, --no-protocol)')
    return merged


def _gaze(rng: np.random.Generator, motion: Any, fix: dict[str, np.ndarray],
          profile: SubjectProfile, start_ns: int, seconds: float, cam: Camera,
          depth: tuple[str, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample times, noisy gaze (n, 3) and the calibration offset.

    ``depth`` is (depth model, seed): the main generator draws the ``clean`` model's noise
    whatever the model (so every later draw is the same); another model draws from its own.
    """
    gaze_t = gaze.gaze_times(rng, start_ns, seconds)
    ts = (gaze_t - start_ns) / 1e9
    xyz = gaze.fill(motion, fix, ts)
    offset = gaze.tracker_error(rng, xyz, profile, cam.scale)
    model, seed = depth
    clean = apply_depth_model('clean', rng, xyz[:, 2], ts)
    if model == 'clean':
        xyz[:, 2] = clean
    else:
        own = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(DEPTH_STREAM,)))
        xyz[:, 2] = apply_depth_model(model, own, xyz[:, 2], ts)
    return gaze_t, xyz, offset


def _ground_truth(episodes: list[Any], kinds: tuple[str, ...], fix: dict[str, np.ndarray],
                  start_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Episodes, fixations and saccades as structured arrays in ns."""
    def ns(s: np.ndarray | float) -> np.ndarray:
        return start_ns + np.round(np.asarray(s) * 1e9).astype(np.int64)

    ep_dtype = [('start_ns', 'i8'), ('end_ns', 'i8'), ('kind', 'i8'), ('label', 'U24')]
    ep_arr = np.array([(ns(ep.t0), ns(ep.t1), kinds.index(ep.kind), ep.label)
                       for ep in episodes], dtype=ep_dtype)
    fix_arr = np.zeros(len(fix['start']), dtype=[
        ('start_ns', 'i8'), ('end_ns', 'i8'), ('x', 'f8'), ('y', 'f8'), ('depth', 'f8'),
        ('episode', 'i8')])
    fix_arr['start_ns'], fix_arr['end_ns'] = ns(fix['start']), ns(fix['end'])
    fix_arr['x'], fix_arr['y'] = fix['p0'][:, 0], fix['p0'][:, 1]
    fix_arr['depth'], fix_arr['episode'] = fix['d0'], fix['episode']
    has = fix['start'] > fix['sacc_start']
    sac_arr = np.zeros(int(has.sum()), dtype=[('start_ns', 'i8'), ('end_ns', 'i8'),
                                              ('amplitude_deg', 'f8')])
    sac_arr['start_ns'], sac_arr['end_ns'] = ns(fix['sacc_start'][has]), ns(fix['start'][has])
    sac_arr['amplitude_deg'] = fix['amplitude'][has]
    return ep_arr, fix_arr, sac_arr


def _meta(seed: int, opts: dict[str, Any], minutes: float, object_share: float,
          protocol: dict[str, list[int]], offset: np.ndarray, cam: Camera) -> dict[str, Any]:
    return {'source': 'simulated', 'simulator_version': SIMULATOR_VERSION, 'seed': seed,
            'population_seed': int(opts['population_seed']), 'minutes': float(minutes),
            'object_share': float(object_share), 'protocol': protocol,
            'calibration_offset_px': [round(float(v), 3) for v in offset],
            'focal_px': cam.focal_px, 'scenario': opts['scenario'], 'camera': cam.name,
            'depth_model': opts['depth_model'],
            'note': 'simulated by gaze_object_detector.simulate, not a real recording'}


def simulate(recording_id: str, subject: str, seed: int, minutes: float = 5.0,
             object_share: float = 0.27, **options: Any) -> Simulation:
    """Simulate one recording and keep its ground truth (events, profile).

    Args:
        recording_id: Recording id (folder name).
        subject: Subject id; with ``population_seed`` it fixes the subject's habits.
        seed: Seed of this recording (non-negative integer).
        minutes: Length in minutes (at least 0.1).
        object_share: Fraction of scene frames with an annotated object, in [0, 1].
        **options: See ``DEFAULT_OPTIONS`` (protocol, population_seed, start_ns, scenario,
            camera, depth_model...). ``depth_model='camera'`` is the camera's tracker's
            (``depth.CAMERA_DEFAULT_DEPTH``); the recording's metadata names the model used.

    Raises:
        SimulationError: invalid parameters.
    """
    seed = check_seed(seed, 'seed')
    opts = check_parameters(minutes, object_share, options)
    scenario, cam = SCENARIOS[opts['scenario']], camera(opts['camera'])
    profile = subject_profile(subject, int(opts['population_seed']))
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    seconds = float(minutes) * 60.0
    episodes = scenario.plan(rng, profile, seconds, float(object_share), opts, cam)
    motion = scenario.make_motion(rng, episodes, seconds, profile, cam)
    fix = gaze.eye_movements(rng, episodes, motion, profile, scenario.target,
                             scenario.FIX_FACTOR, cam)
    start_ns = int(opts['start_ns'])
    gaze_t, xyz, offset = _gaze(rng, motion, fix, profile, start_ns, seconds, cam,
                                (opts['depth_model'], seed))
    ts = (gaze_t - start_ns) / 1e9
    outdoor = np.zeros(len(ts), bool)
    for ep in episodes:
        if scenario.outdoor(ep):
            outdoor[(ts >= ep.t0) & (ts < ep.t1)] = True
    blinks, drops = gaze.blink_and_drop(rng, xyz, ts, seconds, profile, outdoor)
    frames_s = gaze.scene_frames(rng, seconds, ts[-1])
    frame_t = start_ns + np.round(frames_s * 1e9).astype(np.int64)
    k, boxes, labels = scenario.boxes(rng, episodes, motion, frames_s)
    if hasattr(scenario, 'lost'):     # samples the tracker loses (after every other draw)
        xyz[scenario.lost(rng, fix, ts, cam)] = np.nan
    protocol = {ep.kind: [start_ns + round(ep.t0 * 1e9), start_ns + round(ep.t1 * 1e9)]
                for ep in episodes if ep.kind in scenario.PROTOCOL_KINDS}
    recording = Recording(recording_id=recording_id, width=cam.width, height=cam.height,
                          subject=subject, gaze_t=gaze_t, gaze_xyz=xyz, frame_t=frame_t,
                          box_t=frame_t[k], boxes=boxes, box_labels=tuple(labels),
                          meta=_meta(seed, opts, minutes, object_share, protocol, offset, cam))
    ep_arr, fix_arr, sac_arr = _ground_truth(episodes, scenario.KINDS, fix, start_ns)

    def ns(s: np.ndarray) -> np.ndarray:
        return start_ns + np.round(np.asarray(s) * 1e9).astype(np.int64)

    return Simulation(recording=recording, episodes=ep_arr, fixations=fix_arr,
                      saccades=sac_arr, blinks=ns(blinks).reshape(-1, 2),
                      dropouts=ns(drops).reshape(-1, 2), profile=profile)


def simulate_recording(recording_id: str, subject: str, seed: int, minutes: float = 5.0,
                       object_share: float = 0.27, **options: Any) -> Recording:
    """Simulate one recording (deterministic for a seed); see :func:`simulate`."""
    return simulate(recording_id, subject, seed, minutes, object_share, **options).recording
