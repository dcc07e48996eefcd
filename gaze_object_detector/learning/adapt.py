"""Adapting a bundle to the user's own labels (``adapt``).

The bundle's recipe (methods, preset, label, stride, protocol phases, seed and the feature
config, all read from the bundle itself) is fitted again on its prior data (re-simulated
from its ``prior`` metadata, read from ``--prior`` datasets, or cached) plus the user's
labelled windows, each of those repeated ``weight`` times. The operating point (threshold,
flag filter) is chosen on the user's data alone, on out-of-fold scores: folds by recording,
or blocked in time when there is one recording (training windows that overlap the test
block in time are left out). The figures of the adapted recipe on those folds stand beside
the unadapted bundle's on the same windows. No ROS.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import dataclasses
import hashlib
import json
import math
from pathlib import Path
from typing import Any, TYPE_CHECKING

from gaze_object_detector.core.errors import BundleError, ModelError, RecordingError
from gaze_object_detector.core.heatmap import FeatureConfig
from gaze_object_detector.core.labels import LabelledWindows
from gaze_object_detector.core.metrics import binary_metrics
from gaze_object_detector.learning.methods import check, make_classifier
from gaze_object_detector.learning.operating import choose_operating, classifier_scores
from gaze_object_detector.learning.prior import check_prior, simulated_windows
from gaze_object_detector.learning.sparse import to_scipy
import numpy as np

if TYPE_CHECKING:
    from gaze_object_detector.core.bundle import Bundle
    from gaze_object_detector.learning.registry import Estimator

#: Default ``--weight``: each user window counts this many times a prior window. Chosen by
#: the weight sweep of docs/learning_curve.md: highest frame AUC on held-out target
#: recordings after 2 minutes of the target scenario (weights 1, 3, 10, 30).
DEFAULT_WEIGHT = 3

#: Default number of folds on the user's data (each costs one fit of the recipe).
DEFAULT_FOLDS = 3

#: Fewest seconds of each frame class ("object", "no object") in the user's data needed to
#: choose a threshold on it (a one-minute recording with a quarter of objects has about 15).
MIN_CLASS_SECONDS = 10.0


@dataclasses.dataclass(frozen=True)
class Recipe:
    """How a bundle was trained, as its metadata says (what ``adapt`` fits again)."""

    classifier: str
    regressor: str
    preset: str
    label: str
    stride: int
    protocol_phases: str
    random_state: int

    @classmethod
    def of(cls, metadata: dict[str, Any], where: str) -> Recipe:
        """Read the recipe from a bundle's metadata.

        Raises:
            BundleError: the metadata names no methods, or unknown ones.
        """
        training = metadata.get('training') or {}
        try:
            clf, reg = metadata['classifier'], metadata['regressor']
            recipe = cls(str(clf['method']), str(reg['method']), str(clf.get('preset', 'paper')),
                         str(clf.get('label', training.get('label', 'window'))),
                         int(metadata.get('training_stride', 1)),
                         str(metadata.get('protocol_phases', 'drop')),
                         int(training.get('random_state', 0)))
            check(recipe.classifier, 'classifier', recipe.preset)
            check(recipe.regressor, 'regressor', recipe.preset)
        except (KeyError, TypeError, ValueError) as err:
            raise BundleError(f'{where}: the metadata names no usable training recipe '
                              f'(classifier/regressor method and preset): {err}') from err
        return recipe


def prior_windows(metadata: dict[str, Any], config: FeatureConfig, recipe: Recipe,
                  where: str, datasets: Sequence[Path] | None = None,
                  cache: Path | None = None, tick: Callable[[], None] | None = None,
                  jobs: int = 1) -> LabelledWindows:
    """Windows of the bundle's prior: re-simulated, read from ``datasets``, or cached.

    Re-simulated in ``jobs`` processes (joblib; -1: every core).

    ``cache`` (a folder) keeps the windows of each (prior, feature config, stride,
    protocol phases) as ``.npz``; a damaged entry is recomputed.

    Raises:
        BundleError: no usable prior (:func:`~.prior.check_prior`) and no ``datasets``.
        FeatureConfigError: the prior datasets' resolution differs from the bundle's.
    """
    from gaze_object_detector.learning.cv import dataset_key, read_recordings
    from gaze_object_detector.learning.training import dataset_windows

    prior = None if datasets else check_prior(metadata, where)
    key = [prior if prior is not None else dataset_key(list(datasets or [])),
           config.to_dict(), recipe.stride, recipe.protocol_phases]
    digest = hashlib.sha256(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()
    path = None if cache is None else \
        cache / f'prior_d{config.dims}_g{config.grid}_t{config.window}_{digest[:16]}.npz'
    if path is not None and path.is_file():
        try:
            return LabelledWindows.load(path)
        except (OSError, ValueError, KeyError):
            pass  # a damaged cache entry is recomputed
    if prior is not None:
        win = simulated_windows(prior['recordings'], config, recipe.protocol_phases, jobs,
                                tick)
    else:
        win = dataset_windows(read_recordings(list(datasets or [])), config,
                              recipe.protocol_phases)
    win = win.take(slice(None, None, recipe.stride))
    expect = (prior or {}).get('expect')
    counts = (len(win), int(win.target(recipe.label).sum()))
    if expect and counts != (expect['windows'], expect['positive']):
        raise BundleError(
            f'{where}: stores no prior recipe, and the documented one (models/README.md) gives '
            f'{counts[0]} windows ({counts[1]} positive), not the '
            f"bundle's {expect['windows']} ({expect['positive']}): it was made otherwise; "
            'give its training datasets with --prior DATASET')
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        win.save(path)
    return win


def user_folds(win: LabelledWindows, k: int) -> tuple[list[tuple[np.ndarray, np.ndarray]],
                                                      str]:
    """Train/test index pairs on the user's windows and the scheme's name.

    Two or more recordings: grouped k-fold by recording (at most one fold per recording).
    One recording: ``k`` blocks contiguous in time; a training window is left out of a fold
    when its span overlaps the test block's (the windows overlap their neighbours).
    """
    from sklearn.model_selection import GroupKFold

    recs = np.unique(win.recording)
    if len(recs) >= 2:
        n = min(k, len(recs))
        split = GroupKFold(n).split(np.zeros(len(win)), groups=win.recording)
        return [(tr, te) for tr, te in split], f'{n} folds by recording'
    order = np.argsort(win.t_end, kind='stable')
    out = []
    for test in np.array_split(order, k):
        if not len(test):
            continue
        lo, hi = win.t_first[test].min(), win.t_end[test].max()
        rest = np.setdiff1d(order, test)
        out.append((rest[(win.t_end[rest] < lo) | (win.t_first[rest] > hi)], test))
    return out, f'{len(out)} folds blocked in time (one recording)'


def combine(prior: LabelledWindows, user: LabelledWindows, rows: np.ndarray,
            weight: int) -> LabelledWindows:
    """Return the prior's windows, then the user's ``rows`` each repeated ``weight`` times."""
    return LabelledWindows.concat([prior, user.take(np.repeat(rows, weight))],
                                  prior.X.shape[1])


def fit_classifier(win: LabelledWindows, recipe: Recipe, config: FeatureConfig,
                   n_jobs: int | None = None) -> Estimator:
    """Fit the recipe's classifier (as ``training.fit_bundle`` does) on ``win``."""
    clf = make_classifier(recipe.classifier, recipe.preset, config.n_features,
                          recipe.random_state, n_jobs, config.shape)
    clf.fit(to_scipy(win.X), win.target(recipe.label))
    return clf


def class_seconds(win: LabelledWindows) -> tuple[float, float]:
    """Seconds of scene frames with and without an object (each window = its share)."""
    span = sum(float(np.ptp(win.t_end[win.recording == r])) / 1e9
               for r in np.unique(win.recording))
    if not len(win):
        return 0.0, 0.0
    share = float(win.frame_label.mean())
    return share * span, (1.0 - share) * span


def nested_detected(user: LabelledWindows, oof: np.ndarray,
                    folds: list[tuple[np.ndarray, np.ndarray]], label: str) -> np.ndarray:
    """Flag of each fold at the threshold chosen on the other folds' out-of-fold scores."""
    detected = np.zeros(len(user), bool)
    for _, test in folds:
        other = np.setdiff1d(np.arange(len(user)), test)
        t = choose_operating(user.take(other), oof[other], label)['threshold'] \
            if len(other) else 0.5
        detected[test] = oof[test] > t
    return detected


def summary(report: dict[str, Any]) -> str:
    """Return an ``adapt`` report's figures as a short table (text)."""
    def row(name: str, m: dict[str, float]) -> str:
        return (f'  {name:<28} {m["roc_auc"]:6.3f} {m["balanced_accuracy"]:9.3f} '
                f'{m["accuracy"]:9.3f} {m["majority"]:9.3f}')

    lines = [f'adapt: {report["user_windows"]} user windows (weight {report["weight"]}), '
             f'{report["prior_windows"]} prior windows; {report["scheme"]}',
             'per scene frame, pooled over the held-out folds of the user data:',
             f'  {"":<28} {"AUC":>6} {"bal. acc.":>9} {"accuracy":>9} {"majority":>9}',
             row('unadapted bundle', report['unadapted']),
             row('adapted (held-out folds)', report['adapted'])]
    if report['note']:
        lines.append(f'note: {report["note"]}')
    return '\n'.join(lines)


def _operating(user: LabelledWindows, oof: np.ndarray, label: str,
               bundle: Bundle, n_folds: int) -> tuple[dict[str, Any], bool, str]:
    """Return the operating point from the user's out-of-fold scores (or the bundle's), why."""
    pos, neg = class_seconds(user)
    if n_folds >= 2 and min(pos, neg) >= MIN_CLASS_SECONDS and np.isfinite(oof).all():
        return choose_operating(user, oof, label), True, ''
    kept: dict[str, Any] = {k: bundle.metadata[k] for k in ('threshold', 'flag_filter')
                            if k in bundle.metadata}
    note = (f'too little data to choose a threshold: {pos:.1f} s of your frames with an '
            f'object and {neg:.1f} s without, over {n_folds} fold(s) (need '
            f'{MIN_CLASS_SECONDS:g} s of each over 2 or more folds); the adapted bundle keeps '
            "the bundle's operating point (threshold "
            f'{kept.get("threshold", "none: score > 0.5")})')
    return kept, False, note


def adapt_windows(bundle: Bundle, prior: LabelledWindows, user: LabelledWindows,
                  weight: int = DEFAULT_WEIGHT, k: int = DEFAULT_FOLDS,
                  tick: Callable[[], None] | None = None, where: str = 'bundle',
                  n_jobs: int | None = None) -> tuple[Bundle, dict[str, Any]]:
    """Fit the bundle's recipe on prior + weighted user windows; return (bundle, report).

    The report holds the scheme, the pooled figures of the adapted recipe (out of fold,
    each fold's flag at the threshold chosen on the other folds) and of the unadapted
    bundle on the same windows, and whether the threshold was chosen.

    Raises:
        RecordingError: no user window.
        ModelError: the training windows hold one class only.
    """
    from gaze_object_detector.learning.training import fit_bundle

    recipe = Recipe.of(bundle.metadata, where)
    config = bundle.config
    if not len(user):
        raise RecordingError(f'no full window of {config.window} samples in the user data')
    folds, scheme = user_folds(user, k)
    oof = np.full(len(user), math.nan)
    for train, test in folds:
        clf = fit_classifier(combine(prior, user, train, weight), recipe, config, n_jobs)
        oof[test] = classifier_scores(clf, to_scipy(user.X.take(test)))
        if tick:
            tick()
    base_score, base_detected, _ = bundle.predict(user.X)
    operating, chosen, note = _operating(user, oof, recipe.label, bundle, len(folds))
    detected = nested_detected(user, oof, folds, recipe.label) if chosen else \
        oof > (bundle.threshold if bundle.threshold is not None else 0.5)
    report = {'scheme': scheme, 'folds': len(folds), 'weight': weight,
              'user_windows': len(user), 'prior_windows': len(prior),
              'adapted': binary_metrics(user.frame_label, detected, oof),
              'unadapted': binary_metrics(user.frame_label, base_detected, base_score),
              'threshold_chosen': chosen, 'note': note}
    meta = {k: v for k, v in bundle.metadata.items()
            if k in ('prior', 'training_stride', 'protocol_phases')}
    meta.update(operating)
    meta['adapt'] = {**report, 'user_recordings': sorted(set(user.recording.tolist())),
                     'source_bundle': where}
    everything = combine(prior, user, np.arange(len(user)), weight)
    new = fit_bundle([], config, recipe.classifier, recipe.regressor, recipe.preset,
                     random_state=recipe.random_state, n_jobs=n_jobs, metadata=meta,
                     windows=everything, label=recipe.label)
    new.metadata['training'].update(recordings=sorted(set(everything.recording.tolist())),
                                    user_weight=weight)
    if tick:
        tick()
    return new, report


def adapt_bundle(bundle_path: Path | str, datasets: Sequence[Path | str], out: Path | str,
                 weight: int = DEFAULT_WEIGHT, k: int = DEFAULT_FOLDS,
                 prior_datasets: Sequence[Path] | None = None, prior_cache: Path | None = None,
                 force: bool = False, progress: bool = True, command: str = '',
                 jobs: int = 1) -> tuple[Any, dict[str, Any]]:
    """Run the ``adapt`` command: read, check, fit (:func:`adapt_windows`), save atomically.

    Every input is checked (bundle, user datasets and their resolution, the prior) before
    anything is fitted, and nothing is written unless everything succeeds.

    Raises:
        OutputError: ``out`` exists (without ``force``) or would overwrite an input.
        BundleError: a bad bundle, or no usable prior and no ``prior_datasets``.
        FeatureConfigError: user recordings at another resolution than the bundle's.
        RecordingError: bad or empty user datasets.
    """
    from tqdm import tqdm

    from gaze_object_detector._fs import check_output
    from gaze_object_detector.core.bundle import load_bundle, save_bundle
    from gaze_object_detector.learning.cv import read_recordings
    from gaze_object_detector.learning.training import dataset_windows

    inputs = [bundle_path, *datasets, *(prior_datasets or [])]
    check_output(out, inputs, force, what='bundle')
    check_output(Path(str(out) + '.sha256'), inputs, force, what='checksum file')
    if Path(out).suffix != '.npz':
        raise BundleError(f'--out {out}: a bundle file must end in .npz')
    if weight < 1:
        raise ModelError(f'--weight must be a positive integer, got {weight!r}')
    bundle = load_bundle(bundle_path)
    where = str(bundle_path)
    recipe = Recipe.of(bundle.metadata, where)
    if not prior_datasets:
        bundle.metadata.setdefault('prior', check_prior(bundle.metadata, where))  # fail early
    recs = read_recordings(list(datasets) if len(datasets) > 1 else datasets[0])
    user = dataset_windows(recs, bundle.config, recipe.protocol_phases, bundle_path, datasets)
    if not len(user):
        raise RecordingError(f'{", ".join(str(d) for d in datasets)}: no scene frame has a '
                             f'full window of {bundle.config.window} samples; nothing to '
                             f'adapt on, {out} not written')
    # Apart from the prior's ids in the final fit's metadata (both may say rec00).
    user = dataclasses.replace(user.take(slice(None, None, recipe.stride)),
                               recording=np.char.add('user.', user.recording[::recipe.stride]
                                                     .astype(str)))
    n_sim = 0 if prior_datasets else len(bundle.metadata['prior']['recordings'])
    with tqdm(total=n_sim + k + 1, desc='adapt', unit='step',
              disable=None if progress else True) as bar:
        prior = prior_windows(bundle.metadata, bundle.config, recipe, where, prior_datasets,
                              prior_cache, tick=lambda: bar.update(), jobs=jobs)
        bar.n = n_sim
        bar.refresh()
        new, report = adapt_windows(bundle, prior, user, weight, k, lambda: bar.update(),
                                    where, jobs)
    new.metadata['training']['simulated'] = bool(
        not prior_datasets and all(r.meta.get('source') == 'simulated' for r in recs))
    if command:
        new.metadata['command'] = command
    save_bundle(new, out)
    return new, report
