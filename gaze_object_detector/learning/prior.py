"""A bundle's prior data: what ``train`` stores to re-simulate it, and its cached windows.

``train`` stores, in the bundle's ``prior`` metadata, the simulation parameters of every
training recording when all of them were simulated (``recording.json`` of a simulated
recording holds its seed, population seed, minutes, object share, scenario, camera and
depth model; a recording or entry without ``depth_model`` was simulated with ``clean``, the
only depth there was before the depth models).
:func:`simulate_entry` makes the same recordings again; :func:`simulated_windows` cuts
them into windows (in parallel processes), each redrawn by the bundle's ``depth_models``
first when it has any, as ``train`` did. No ROS.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, TYPE_CHECKING

from gaze_object_detector.core.errors import BundleError

if TYPE_CHECKING:
    from gaze_object_detector.core.heatmap import FeatureConfig
    from gaze_object_detector.core.labels import LabelledWindows
    from gaze_object_detector.data.recording import Recording

#: Version of the ``prior`` metadata layout.
PRIOR_FORMAT = 1

#: Per simulated recording: the ``recording.json`` keys that fix it (with its id, subject).
_SIM_KEYS = ('seed', 'population_seed', 'minutes', 'object_share', 'scenario', 'camera')

#: The depth model of a recording or prior entry that names none (made before depth models).
LEGACY_DEPTH_MODEL = 'clean'

#: The ``simulate`` seeds of models/README.md per scenario (bundles shipped before ``train``
#: stored their prior: 15 x 5 min, 5 subjects, the scenario's seed).
DOCUMENTED_SEEDS = {'walk': 0, 'tabletop': 1}

#: Offset of the depth redraw's random stream from ``train --seed`` (its own stream).
DEPTH_STREAM = 0x6465707468

#: How far a re-simulated stored prior's window counts may be from the bundle's: another
#: CPU changes the last bits of simulated floats, which can move a rare window across a
#: label edge (make_models.py ``COUNT_RTOL``). A documented prior must match exactly.
PRIOR_COUNT_RTOL = 0.001


def prior_recipe(recordings: Sequence[Recording]) -> dict[str, Any] | None:
    """Return what re-simulates the recordings (``None`` unless every one was simulated)."""
    entries = []
    versions = set()
    for rec in recordings:
        meta = getattr(rec, 'meta', {}) or {}
        if meta.get('source') != 'simulated' or any(k not in meta for k in _SIM_KEYS):
            return None
        versions.add(meta.get('simulator_version'))
        entries.append({'id': rec.recording_id, 'subject': rec.subject,
                        'protocol': bool(meta.get('protocol')),
                        'depth_model': str(meta.get('depth_model', LEGACY_DEPTH_MODEL)),
                        **{k: meta[k] for k in _SIM_KEYS}})
    if not entries or len(versions) != 1:
        return None
    return {'format': PRIOR_FORMAT, 'kind': 'simulated',
            'simulator_version': versions.pop(), 'recordings': entries}


def documented_prior(metadata: dict[str, Any]) -> dict[str, Any] | None:
    """Return the prior of a bundle made by models/README.md's commands before ``prior`` existed.

    Its training recordings are named ``<scenario>_<camera>.recNN`` and were simulated with
    the scenario's :data:`DOCUMENTED_SEEDS`, 15 x 5 min, 5 subjects. The entry carries
    ``expect`` (the bundle's stored window counts), which ``adapt`` checks after simulating:
    a bundle made otherwise is refused then, not silently adapted on other data.
    """
    import re

    from gaze_object_detector.data.simulate.camera import CAMERAS
    from gaze_object_detector.data.simulate.dataset import recording_seed
    from gaze_object_detector.data.simulate.simulation import SIMULATOR_VERSION

    training = metadata.get('training') or {}
    ids = training.get('recordings') or []
    if training.get('simulated') is not True or not ids:
        return None
    entries = []
    for rid in ids:
        m = re.fullmatch(r'([a-z]+)_([a-z-]+)\.rec(\d+)', str(rid))
        if not m or m[1] not in DOCUMENTED_SEEDS or m[2] not in CAMERAS:
            return None
        seed, k = DOCUMENTED_SEEDS[m[1]], int(m[3])
        entries.append({'id': rid, 'subject': f's{k % 5}', 'seed': recording_seed(seed, k),
                        'population_seed': seed, 'minutes': 5.0, 'object_share': 0.27,
                        'scenario': m[1], 'camera': m[2], 'protocol': True})
    return {'format': PRIOR_FORMAT, 'kind': 'simulated', 'simulator_version': SIMULATOR_VERSION,
            'recordings': entries, 'documented': True,
            'expect': {'windows': training.get('windows'), 'positive': training.get('positive')}}


def check_prior(metadata: dict[str, Any], where: str) -> dict[str, Any]:
    """Return the bundle's ``prior`` metadata, or raise one clear error why it cannot be used.

    Raises:
        BundleError: no prior stored (a bundle trained before ``adapt`` existed, or on
            recordings that were not simulated), another simulator version, a bad entry.
    """
    from gaze_object_detector.data.simulate.simulation import SIMULATOR_VERSION

    prior = metadata.get('prior') or documented_prior(metadata)
    if not isinstance(prior, dict) or prior.get('kind') != 'simulated':
        raise BundleError(
            f'{where}: the bundle stores no prior recipe (metadata "prior"): it was trained '
            'before adapt existed, or on recordings that were not simulated; give its '
            'training datasets with --prior DATASET [DATASET ...], or retrain it with '
            "this version's train")
    if prior.get('simulator_version') != SIMULATOR_VERSION:
        raise BundleError(
            f'{where}: the prior was simulated by simulator version '
            f'{prior.get("simulator_version")!r}, this is {SIMULATOR_VERSION!r}: it would not '
            'be the same data; give the training datasets with --prior DATASET')
    recs = prior.get('recordings')
    if not isinstance(recs, list) or not recs or not all(
            isinstance(r, dict) and all(k in r for k in ('id', 'subject', *_SIM_KEYS))
            for r in recs):
        raise BundleError(f'{where}: the prior metadata is damaged (recordings: each needs '
                          f'id, subject, {", ".join(_SIM_KEYS)})')
    return prior


def expected_counts(metadata: dict[str, Any],
                    prior: dict[str, Any] | None) -> dict[str, Any] | None:
    """Return the prior's window counts the bundle stores (documented or trained).

    With ``rtol``, the relative difference allowed. An adapted bundle's training counts
    include its user's windows: nothing to check then.
    """
    if prior is None:
        return None
    if prior.get('expect'):
        return {**prior['expect'], 'rtol': 0.0}
    training = metadata.get('training') or {}
    if 'adapt' in metadata or 'windows' not in training or 'positive' not in training:
        return None
    return {'windows': training['windows'], 'positive': training.get('positive'),
            'rtol': PRIOR_COUNT_RTOL}


def counts_match(win: LabelledWindows, label: str, expect: dict[str, Any] | None) -> bool:
    """Return whether ``win`` has the expected window counts (no expectation: it has)."""
    counts = (len(win), int(win.target(label).sum()))
    return not expect or all(abs(c - int(expect[k])) <= expect['rtol'] * int(expect[k])
                             for c, k in zip(counts, ('windows', 'positive')))


def simulate_entry(entry: dict[str, Any]) -> Recording:
    """Simulate the recording of one ``prior`` entry (id, subject, seed, minutes, ...)."""
    from gaze_object_detector.data.simulate.simulation import simulate_recording

    return simulate_recording(
        str(entry['id']), str(entry['subject']), int(entry['seed']),
        minutes=float(entry['minutes']), object_share=float(entry['object_share']),
        population_seed=int(entry['population_seed']), scenario=str(entry['scenario']),
        camera=str(entry['camera']), protocol=bool(entry.get('protocol', True)),
        depth_model=str(entry.get('depth_model', LEGACY_DEPTH_MODEL)))


def redraw_one(rec: Recording, model: str, seed: int, j: int, k: int) -> Recording:
    """Return recording ``k`` of ``train``'s list, its depth redrawn by model ``j`` (``model``).

    The stream (:data:`DEPTH_STREAM`) :func:`~.training.redraw_depth` uses; ``adapt`` redraws
    its re-simulated prior with it.
    """
    import dataclasses

    import numpy as np

    from gaze_object_detector.data.simulate.depth import apply_depth_model

    rng = np.random.default_rng([DEPTH_STREAM, seed, j, k])
    xyz = rec.gaze_xyz.copy()
    xyz[:, 2] = apply_depth_model(model, rng, xyz[:, 2], rec.gaze_t * 1e-9)
    return dataclasses.replace(rec, gaze_xyz=xyz)


def _entry_windows(entry: dict[str, Any], config: FeatureConfig, protocol_phases: str,
                   depth_models: Sequence[str], seed: int, k: int) -> list[LabelledWindows]:
    """Windows of entry ``k``: one part as simulated, or one per redrawn depth model."""
    from gaze_object_detector.core.labels import labelled_windows

    rec = simulate_entry(entry)
    recs = [redraw_one(rec, m, seed, j, k) for j, m in enumerate(depth_models)] or [rec]
    return [labelled_windows([r], config, protocol_phases) for r in recs]


def simulated_windows(entries: Sequence[dict[str, Any]], config: FeatureConfig,
                      protocol_phases: str, jobs: int = 1,
                      tick: Callable[[], None] | None = None,
                      depth_models: Sequence[str] = (), seed: int = 0) -> LabelledWindows:
    """Windows of the simulated recordings ``entries``, in order (``jobs`` processes).

    With ``depth_models`` (a bundle's ``depth_models``; ``seed`` its training seed), every
    recording is redrawn once per model as ``train --depth-model`` does
    (:func:`~.training.redraw_depth`: the same streams, the same order, all recordings
    under the first model, then under the second, ...). ``tick`` is called as each
    recording is done.
    """
    from gaze_object_detector.core.labels import LabelledWindows
    from gaze_object_detector.learning.runner import parallel

    parts = []
    calls = [(e, config, protocol_phases, list(depth_models), seed, k)
             for k, e in enumerate(entries)]
    for part in parallel(_entry_windows, calls, jobs):
        parts.append(part)
        if tick:
            tick()
    ordered = [p[j] for j in range(len(parts[0]) if parts else 0) for p in parts]
    return LabelledWindows.concat(ordered, config.n_features)
