"""Adapting a bundle to the user's own labels (``adapt``).

The bundle's recipe (methods and their parameters, preset, label, stride, protocol phases,
seed, training depth models and the feature config, all read from the bundle itself) is
fitted again on its prior data (re-simulated from its ``prior`` metadata or read from
``--prior`` datasets, each recording redrawn by the bundle's ``depth_models`` as ``train``
did, or cached; the user's data is never redrawn) plus the user's
labelled windows (every scene frame's), each counting ``weight`` prior windows (a sample
weight; ``auto``: chosen on the user's folds, :mod:`.selection`). The operating point
(threshold rule, flag filter) is chosen on the user's data alone, on out-of-fold scores:
folds by recording, or blocked in time when there is one recording (training windows within
a window's span of the test block are left out). The figures of the adapted recipe on
those folds stand beside the unadapted bundle's on the same windows. No ROS.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import dataclasses
import hashlib
import json
import math
from pathlib import Path
import sys
from typing import Any, TYPE_CHECKING

from gaze_object_detector.core.errors import BundleError, ModelError, RecordingError
from gaze_object_detector.core.flag_filter import DEFAULT_THRESHOLD
from gaze_object_detector.core.heatmap import FeatureConfig
from gaze_object_detector.core.labels import LabelledWindows
from gaze_object_detector.core.metrics import best_threshold, binary_metrics
from gaze_object_detector.learning.methods import check, make_classifier
from gaze_object_detector.learning.operating import choose_operating, classifier_scores
from gaze_object_detector.learning.prior import (check_prior, counts_match, expected_counts,
                                                 simulated_windows)
from gaze_object_detector.learning.selection import (auc, balanced, best_rule, block_flags,
                                                     CANDIDATE_WEIGHTS, choose_weight,
                                                     rule_threshold, time_order, USER_ONLY,
                                                     weight_name)
from gaze_object_detector.learning.sparse import to_scipy
from gaze_object_detector.learning.weighting import fit_weighted, Prepared
import numpy as np

if TYPE_CHECKING:
    from gaze_object_detector.core.bundle import Bundle
    from gaze_object_detector.learning.registry import Estimator

#: ``--weight auto``: the user weight chosen on the user's folds (:mod:`.selection`).
AUTO = 'auto'

#: Default ``--weight``: chosen per run on the user's own held-out folds. On real data the
#: simulated prior can disagree with the user (docs/your_labels.md), so no fixed weight
#: fits every case.
DEFAULT_WEIGHT = AUTO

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
    #: ``train --depth-model``: the prior redrawn by each, with ``random_state``'s streams.
    depth_models: tuple[str, ...] = ()
    #: ``method_params`` (``--depth-summary``, ``--position-free``): classifier, regressor.
    params: tuple[dict[str, Any] | None, dict[str, Any] | None] = (None, None)

    @classmethod
    def of(cls, metadata: dict[str, Any], where: str) -> Recipe:
        """Read the recipe from a bundle's metadata.

        Raises:
            BundleError: the metadata names no methods, or unknown ones.
        """
        training = metadata.get('training') or {}
        try:
            clf, reg = metadata['classifier'], metadata['regressor']
            params = metadata.get('method_params') or {}
            recipe = cls(str(clf['method']), str(reg['method']), str(clf.get('preset', 'paper')),
                         str(clf.get('label', training.get('label', 'window'))),
                         int(metadata.get('training_stride', 1)),
                         str(metadata.get('protocol_phases', 'drop')),
                         int(training.get('random_state', 0)),
                         tuple(str(m) for m in metadata.get('depth_models') or ()),
                         (params.get('classifier'), params.get('regressor')))
            check(recipe.classifier, 'classifier', recipe.preset)
            check(recipe.regressor, 'regressor', recipe.preset)
        except (KeyError, TypeError, ValueError) as err:
            raise BundleError(f'{where}: the metadata names no usable training recipe '
                              f'(classifier/regressor method and preset): {err}') from err
        return recipe

    def metadata(self) -> dict[str, Any]:
        """Return the recipe's depth models and method parameters as bundle metadata."""
        out: dict[str, Any] = {'depth_models': list(self.depth_models)} \
            if self.depth_models else {}
        if any(self.params):
            out['method_params'] = {'classifier': self.params[0], 'regressor': self.params[1]}
        return out


def prior_windows(metadata: dict[str, Any], config: FeatureConfig, recipe: Recipe,
                  where: str, datasets: Sequence[Path] | None = None,
                  cache: Path | None = None, tick: Callable[[], None] | None = None,
                  jobs: int = 1, note: Callable[[str], None] | None = None) -> LabelledWindows:
    """Windows of the bundle's prior: re-simulated, read from ``datasets``, or cached.

    Re-simulated in ``jobs`` processes (joblib; -1: every core).

    ``cache`` (a folder) keeps the windows of each (prior, feature config, stride,
    protocol phases, depth models and seed, method parameters) as ``.npz``; a damaged entry
    (:func:`~.cv.read_cached`) is recomputed, with one line to ``note`` saying so. The
    re-simulated prior must give the bundle's stored window counts.

    Raises:
        BundleError: no usable prior (:func:`~.prior.check_prior`) and no ``datasets``,
            or a re-simulated prior with other window counts than the bundle's.
        FeatureConfigError: the prior datasets' resolution differs from the bundle's.
    """
    from gaze_object_detector.learning.cv import dataset_key, read_cached, read_recordings
    from gaze_object_detector.learning.training import dataset_windows, redraw_depth

    prior = None if datasets else check_prior(metadata, where)
    key = [prior if prior is not None else dataset_key(list(datasets or [])),
           config.to_dict(), recipe.stride, recipe.protocol_phases]
    if recipe.depth_models or any(recipe.params):   # older keys unchanged without them
        key += [list(recipe.depth_models), recipe.random_state, recipe.metadata()]
    digest = hashlib.sha256(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()
    path = None if cache is None else \
        cache / f'prior_d{config.dims}_g{config.grid}_t{config.window}_{digest[:16]}.npz'
    expect = expected_counts(metadata, prior)
    if path is not None:
        cached = read_cached(path, config.n_features, note)
        if cached is not None and counts_match(cached, recipe.label, expect):
            return cached
    if prior is not None:
        win = simulated_windows(prior['recordings'], config, recipe.protocol_phases, jobs,
                                tick, recipe.depth_models, recipe.random_state)
    else:
        recs = read_recordings(list(datasets or []))
        if recipe.depth_models:
            recs = redraw_depth(recs, list(recipe.depth_models), recipe.random_state)
        win = dataset_windows(recs, config, recipe.protocol_phases)
    win = win.take(slice(None, None, recipe.stride))
    if not counts_match(win, recipe.label, expect):
        what = ('stores no prior recipe, and the documented one (models/README.md)'
                if (prior or {}).get('documented') else 'its re-simulated prior')
        raise BundleError(
            f'{where}: {what} gives {len(win)} windows ({int(win.target(recipe.label).sum())} '
            f"positive), not the bundle's {(expect or {})['windows']} "
            f"({(expect or {})['positive']}): it was made otherwise; "
            'give its training datasets with --prior DATASET')
    if not len(win):
        raise BundleError(f'{where}: its prior gives no window; nothing to adapt from')
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        win.save(path)
    return win


def user_folds(win: LabelledWindows, k: int) -> tuple[list[tuple[np.ndarray, np.ndarray]],
                                                      str]:
    """Train/test index pairs on the user's windows and the scheme's name.

    Two or more recordings: grouped k-fold by recording (at most one fold per recording).
    ``k`` below 2 raises :class:`ModelError` (the ``--folds`` rule, ``ranges.FOLDS``).
    One recording: ``k`` blocks contiguous in time; a training window is left out of a fold
    when its span comes within one window span of the test block's (the windows overlap
    their neighbours, and the gap keeps the flag filter's memory out of the test block).
    """
    from sklearn.model_selection import GroupKFold

    if k < 2:
        raise ModelError(f'folds on your data: {k} is not an integer in [2, 100] (one fold '
                         'leaves nothing to test the choices on)')
    recs = np.unique(win.recording)
    if len(recs) >= 2:
        n = min(k, len(recs))
        split = GroupKFold(n).split(np.zeros(len(win)), groups=win.recording)
        return [(tr, te) for tr, te in split], f'{n} folds by recording'
    order = np.argsort(win.t_end, kind='stable')
    gap = int(np.median(win.t_end - win.t_first)) if len(win) else 0
    out = []
    for test in np.array_split(order, k):
        if not len(test):
            continue
        lo, hi = win.t_first[test].min() - gap, win.t_end[test].max() + gap
        rest = np.setdiff1d(order, test)
        out.append((rest[(win.t_end[rest] < lo) | (win.t_first[rest] > hi)], test))
    return out, f'{len(out)} folds blocked in time (one recording)'


def user_weights(prior_n: int, user_n: int, weight: int) -> np.ndarray:
    """Sample weights of the prior's windows (1 each), then the user's (``weight`` each)."""
    return np.concatenate([np.ones(prior_n), np.full(user_n, float(weight))])


def fit_classifier(win: LabelledWindows, recipe: Recipe, config: FeatureConfig,
                   n_jobs: int | None = None,
                   sample_weight: np.ndarray | None = None) -> Estimator:
    """Fit the recipe's classifier (as ``training.fit_bundle`` does) on ``win``."""
    clf = make_classifier(recipe.classifier, recipe.preset, config.n_features,
                          recipe.random_state, n_jobs, config.shape, recipe.params[0])
    return fit_weighted(clf, to_scipy(win.X), win.target(recipe.label), sample_weight)


def class_seconds(win: LabelledWindows) -> tuple[float, float]:
    """Seconds of scene frames with and without an object (each window = its share)."""
    span = sum(float(np.ptp(win.t_end[win.recording == r])) / 1e9
               for r in np.unique(win.recording))
    if not len(win):
        return 0.0, 0.0
    share = float(win.frame_label.mean())
    return share * span, (1.0 - share) * span


def nested_detected(target: np.ndarray, oof: np.ndarray,
                    folds: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Flag of each fold at the threshold chosen on the other folds' out-of-fold scores."""
    detected = np.zeros(len(oof), bool)
    for _, test in folds:
        other = np.setdiff1d(np.arange(len(oof)), test)
        t = best_threshold(target[other], oof[other], DEFAULT_THRESHOLD) if len(other) \
            else DEFAULT_THRESHOLD
        detected[test] = oof[test] > t
    return detected


def summary(report: dict[str, Any]) -> str:
    """Return an ``adapt`` report's figures as a short table (text)."""
    def row(name: str, m: dict[str, float]) -> str:
        return (f'  {name:<28} {m["roc_auc"]:6.3f} {m["balanced_accuracy"]:9.3f} '
                f'{m["accuracy"]:9.3f} {m["majority"]:9.3f}')

    lines = [f'adapt: {report["user_windows"]} user windows (stride 1, weight '
             f'{weight_name(report["weight"])}), {report["prior_windows"]} prior windows; '
             f'{report["scheme"]}']
    if len(report['candidates']) > 1:
        lines += ['user weight (--weight auto), out-of-fold scores pooled over your folds:',
                  f'  {"weight":<12} {"AUC":>6} {"bal. acc.":>9}']
        lines += [f'  {weight_name(int(w)):<12} {c["roc_auc"]:6.3f} '
                  f'{c["balanced_accuracy"]:9.3f}'
                  + ('   <- chosen (selected on these folds: its figure is optimistic)'
                     if int(w) == report['weight'] else '')
                  for w, c in report['candidates'].items()]
    rules = report['rules']
    lines += ['threshold rules, balanced accuracy on later blocks (chosen on earlier ones): '
              + ', '.join(f'{r} {v:.3f}' for r, v in rules['later_blocks'].items())
              + f'; shipped: {rules["shipped"]}',
              'per scene frame, pooled over the held-out folds of the user data:',
              f'  {"":<28} {"AUC":>6} {"bal. acc.":>9} {"accuracy":>9} {"majority":>9}',
              row('unadapted bundle', report['unadapted']),
              row('adapted (held-out folds)', report['adapted'])]
    later = report['expected']
    lines.append(f'expected on a later block (weight, threshold and flag filter chosen on '
                 f'earlier blocks only, {later["blocks"]} block(s)): AUC '
                 f'{later["roc_auc"]:.3f}, balanced accuracy {later["balanced_accuracy"]:.3f}')
    if report['note']:
        lines.append(f'note: {report["note"]}')
    return '\n'.join(lines)


def _too_little(user: LabelledWindows, n_folds: int) -> str:
    """Why no threshold can be chosen on the user's data ('' if one can)."""
    pos, neg = class_seconds(user)
    if n_folds >= 2 and min(pos, neg) >= MIN_CLASS_SECONDS:
        return ''
    return (f'too little data to choose a threshold: {pos:.1f} s of your frames with an '
            f'object and {neg:.1f} s without, over {n_folds} fold(s) (need '
            f'{MIN_CLASS_SECONDS:g} s of each over 2 or more folds)')


def _candidate_scores(prepared: Prepared, y: np.ndarray, n_prior: int,
                      folds: list[tuple[np.ndarray, np.ndarray]], candidates: Sequence[int],
                      tick: Callable[[], None] | None) -> dict[int, np.ndarray]:
    """Out-of-fold scores of the user's windows for each candidate weight."""
    n_user = len(y) - n_prior
    out: dict[int, np.ndarray] = {}
    for w in candidates:
        oof = np.full(n_user, math.nan)
        for train, test in folds:
            rows = n_prior + train if w == USER_ONLY else \
                np.concatenate([np.arange(n_prior), n_prior + train])
            if len(np.unique(y[rows])) < 2:
                break     # this candidate cannot be fitted on this fold: left out
            clf = prepared.fit(rows, y[rows], None if w == USER_ONLY else
                               user_weights(n_prior, len(train), w))
            oof[test] = classifier_scores(*prepared.scoring(clf, n_prior + test))
            if tick:
                tick()
        else:
            out[w] = oof
    return out


def _expected(user: LabelledWindows, target: np.ndarray, oofs: dict[int, np.ndarray],
              folds: list[tuple[np.ndarray, np.ndarray]], rule: str,
              label: str) -> dict[str, Any]:
    """Figures on each later block of the weight, threshold and filter chosen before it."""
    order = time_order(user, folds)
    aucs, bals = [], []
    for j in range(1, len(order)):
        before = np.concatenate([folds[i][1] for i in order[:j]])
        test = folds[order[j]][1]
        oof = oofs[choose_weight(user.frame_label, oofs, before)]
        t = rule_threshold(rule, target[before], oof[before])
        if t is None:
            continue
        flags = block_flags(user, oof, before, test, t, label)
        aucs.append(auc(user.frame_label[test], oof[test]))
        bals.append(balanced(user.frame_label[test].astype(bool), flags))
    return {'blocks': len(bals), 'roc_auc': float(np.nanmean(aucs)) if aucs else math.nan,
            'balanced_accuracy': float(np.nanmean(bals)) if bals else math.nan}


def _candidates(user: LabelledWindows, target: np.ndarray, oofs: dict[int, np.ndarray],
                folds: list[tuple[np.ndarray, np.ndarray]]) -> dict[str, dict[str, float]]:
    """Pooled out-of-fold frame AUC and held-out balanced accuracy of each candidate."""
    truth = user.frame_label.astype(bool)
    return {str(w): {'roc_auc': auc(truth, s),
                     'balanced_accuracy': balanced(truth, nested_detected(target, s, folds))}
            for w, s in oofs.items()}


def _final_fit(config: FeatureConfig, recipe: Recipe, prior: LabelledWindows,
               user: LabelledWindows, everything: LabelledWindows, chosen: int,
               meta: dict[str, Any], n_jobs: int | None) -> Bundle:
    """Fit the adapted bundle on the prior plus all the user's windows (or theirs alone)."""
    from gaze_object_detector.learning.training import fit_bundle

    final = user if chosen == USER_ONLY else everything
    new = fit_bundle([], config, recipe.classifier, recipe.regressor, recipe.preset,
                     random_state=recipe.random_state, n_jobs=n_jobs, metadata=meta,
                     windows=final, label=recipe.label,
                     sample_weight=None if chosen == USER_ONLY else
                     user_weights(len(prior), len(user), chosen), params=recipe.params)
    new.metadata['training'].update(recordings=sorted(set(final.recording.tolist())),
                                    user_weight=int(chosen))
    return new


def _operating(bundle: Bundle, user: LabelledWindows, target: np.ndarray, oof: np.ndarray,
               folds: list[tuple[np.ndarray, np.ndarray]],
               label: str) -> tuple[dict[str, Any], np.ndarray, dict[str, Any], str]:
    """Return the operating point, the held-out flag, the rules' figures and a note.

    The threshold rule that holds best on later blocks, with the flag filter chosen on the
    pooled out-of-fold scores; with too little data, the bundle's own operating point.
    """
    note = _too_little(user, len(folds))
    rule, rule_means = best_rule(user, target, oof, folds, label)
    rules: dict[str, Any] = {'later_blocks': rule_means,
                             'shipped': rule if not note else 'none', 'rule': rule}
    operating: dict[str, Any]
    if note:
        operating = {k: bundle.metadata[k] for k in ('threshold', 'flag_filter')
                     if k in bundle.metadata}
        note += ("; the adapted bundle keeps the bundle's operating point (threshold "
                 f'{operating.get("threshold", "none: score > 0.5")})')
        return (operating, oof > (bundle.threshold if bundle.threshold is not None else 0.5),
                rules, note)
    operating = choose_operating(user, oof, label, rule_threshold(rule, target, oof))
    operating['chosen_on']['rule'] = rule
    return operating, nested_detected(target, oof, folds), rules, note


def adapt_windows(bundle: Bundle, prior: LabelledWindows, user: LabelledWindows,
                  weight: int | str = DEFAULT_WEIGHT, k: int = DEFAULT_FOLDS,
                  tick: Callable[[], None] | None = None, where: str = 'bundle',
                  n_jobs: int | None = None) -> tuple[Bundle, dict[str, Any]]:
    """Fit the bundle's recipe on prior + weighted user windows; return (bundle, report).

    ``weight``: a count (each user window counts that many prior windows, as a sample
    weight), or ``'auto'``: the best of :data:`~.selection.CANDIDATE_WEIGHTS` and "user
    only" by pooled out-of-fold frame AUC. The threshold rule (:data:`~.selection.RULES`)
    that holds best on later blocks is shipped, with the flag filter chosen on the pooled
    out-of-fold scores. The report holds every candidate's and rule's figures, the pooled
    held-out figures of the adapted recipe (each fold's flag at the threshold chosen on the
    other folds) and of the unadapted bundle, and the expected figures on a later block.

    Raises:
        RecordingError: no user window.
        ModelError: the training windows hold one class only.
    """
    recipe = Recipe.of(bundle.metadata, where)
    config = bundle.config
    if not len(user):
        raise RecordingError(f'no full window of {config.window} samples in the user data')
    folds, scheme = user_folds(user, k)
    everything = LabelledWindows.concat([prior, user], config.n_features)
    y = everything.target(recipe.label)
    clf0 = make_classifier(recipe.classifier, recipe.preset, config.n_features,
                           recipe.random_state, n_jobs, config.shape, recipe.params[0])
    prepared = Prepared.of(clf0, to_scipy(everything.X))
    candidates = [*CANDIDATE_WEIGHTS, USER_ONLY] if weight == AUTO else [int(weight)]
    oofs = _candidate_scores(prepared, y, len(prior), folds, candidates, tick)
    if not oofs:
        raise ModelError('the user folds leave a training part with one class only; give '
                         'more data or fewer --folds')
    target = user.target(recipe.label)
    chosen = choose_weight(user.frame_label, oofs)
    oof = oofs[chosen]
    operating, detected, rules, note = _operating(bundle, user, target, oof, folds,
                                                  recipe.label)
    base_score, base_detected, _ = bundle.predict(user.X)
    report = {'scheme': scheme, 'folds': len(folds), 'weight': int(chosen),
              'weight_option': str(weight), 'user_windows': len(user),
              'prior_windows': len(prior) if chosen != USER_ONLY else 0,
              'candidates': _candidates(user, target, oofs, folds),
              'rules': rules,
              'adapted': binary_metrics(user.frame_label, detected, oof),
              'unadapted': binary_metrics(user.frame_label, base_detected, base_score),
              'expected': _expected(user, target, oofs, folds, rules['rule'], recipe.label),
              'threshold_chosen': not note, 'note': note}
    meta = {k: v for k, v in bundle.metadata.items()
            if k in ('prior', 'training_stride', 'protocol_phases')}
    meta.update(recipe.metadata())
    meta.update(operating)
    meta['adapt'] = {**report, 'user_recordings': sorted(set(user.recording.tolist())),
                     'source_bundle': where}
    new = _final_fit(config, recipe, prior, user, everything, chosen, meta, n_jobs)
    if tick:
        tick()
    return new, report


def choose_dims(bundle_path: Path | str, bundle: Bundle, recs: Sequence[Any],
                dims: str) -> tuple[Path, Bundle, str]:
    """Return the bundle to adapt for ``--dims`` (``auto``, ``2``, ``3``) and a line saying why.

    ``auto``: a 3D bundle on recordings whose depth is missing or constant (a monocular
    mapper) is swapped for the shipped 2D bundle of its resolution
    (:func:`~gaze_object_detector.resources.bundle_for`): the depth axis carries nothing.
    ``2`` swaps a 3D bundle always; ``3`` keeps it (and says when the depth is flat).
    """
    from gaze_object_detector.core.bundle import load_bundle
    from gaze_object_detector.core.depth_signal import depth_kind
    from gaze_object_detector.resources import bundle_for

    z = np.concatenate([np.asarray(r.gaze_xyz)[:, 2] for r in recs]) if recs else np.zeros(0)
    kind = depth_kind(z)
    if bundle.config.dims != 3 or dims == '3' or (dims == AUTO and kind == 'varying'):
        flat = bundle.config.dims == 3 and kind != 'varying'
        return Path(bundle_path), bundle, (f'your depth is {kind}, kept the 3D bundle '
                                           '(--dims 3)' if flat else '')
    path = bundle_for(bundle.config.width, bundle.config.height, dims=2)
    why = f'your depth is {kind}' if dims == AUTO else '--dims 2'
    return path, load_bundle(path), (f'{why}: adapting the 2D bundle of this camera, {path}, '
                                     f'instead of the 3D {bundle_path} (--dims 3 keeps it)')


def check_cache_place(cache: Path | None, datasets: Sequence[Path | str]) -> None:
    """Refuse a ``--prior-cache`` inside one of the datasets read (adapt writes no data there).

    Raises:
        OutputError: the cache folder is one of ``datasets`` or inside one.
    """
    from gaze_object_detector.core.errors import OutputError

    if cache is None:
        return
    where = Path(cache).resolve()
    for d in datasets:
        root = Path(d).resolve()
        if where == root or root in where.parents:
            raise OutputError(f'--prior-cache {cache} is inside the dataset {d}: adapt '
                              'never writes into your data; give a folder outside it')


def user_windows(recs: Sequence[Any], config: FeatureConfig, recipe: Recipe,
                 datasets: Sequence[Path | str], out: Path | str,
                 bundle_path: Path | str | None = None) -> LabelledWindows:
    """Every scene frame's window of the user's recordings (stride 1), ids ``user.<id>``.

    ``bundle_path``: the bundle whose config this is (a resolution error names it).

    Raises:
        RecordingError: no scene frame has a full window.
    """
    from gaze_object_detector.learning.training import dataset_windows

    user = dataset_windows(list(recs), config, recipe.protocol_phases, bundle_path, datasets)
    if not len(user):
        raise RecordingError(f'{", ".join(str(d) for d in datasets)}: no scene frame has a '
                             f'full window of {config.window} samples; nothing to '
                             f'adapt on, {out} not written')
    # Apart from the prior's ids in the final fit's metadata (both may say rec00).
    return dataclasses.replace(user, recording=np.char.add('user.', user.recording.astype(str)))


def _check_outputs(bundle_path: Path | str, datasets: Sequence[Path | str], out: Path | str,
                   weight: int | str, prior_datasets: Sequence[Path] | None,
                   prior_cache: Path | None, force: bool) -> None:
    """Check where ``adapt`` writes (and the weight) before anything is read or fitted."""
    from gaze_object_detector._fs import check_output

    inputs = [bundle_path, *datasets, *(prior_datasets or [])]
    check_output(out, inputs, force, what='bundle')
    check_output(Path(str(out) + '.sha256'), inputs, force, what='checksum file')
    check_cache_place(prior_cache, [*datasets, *(prior_datasets or [])])
    if Path(out).suffix != '.npz':
        raise BundleError(f'--out {out}: a bundle file must end in .npz')
    if weight != AUTO and (not isinstance(weight, int) or weight < 1):
        raise ModelError(f'--weight must be a positive integer or auto, got {weight!r}')


def adapt_bundle(bundle_path: Path | str, datasets: Sequence[Path | str], out: Path | str,
                 weight: int | str = DEFAULT_WEIGHT, k: int = DEFAULT_FOLDS,
                 prior_datasets: Sequence[Path] | None = None, prior_cache: Path | None = None,
                 force: bool = False, progress: bool = True, command: str = '',
                 jobs: int = 1, dims: str = AUTO,
                 note: Callable[[str], None] = print) -> tuple[Any, dict[str, Any]]:
    """Run the ``adapt`` command: read, check, fit (:func:`adapt_windows`), save atomically.

    Every input is checked (bundle, user datasets and their resolution, the prior, where
    the cache goes) before anything is fitted, and nothing is written unless everything
    succeeds. ``dims``: :func:`choose_dims`. ``note`` gets the lines about choices made.

    Raises:
        OutputError: ``out`` exists (without ``force``) or would overwrite an input; the
            prior cache is inside a dataset.
        BundleError: a bad bundle, or no usable prior and no ``prior_datasets``.
        FeatureConfigError: user recordings at another resolution than the bundle's.
        RecordingError: bad or empty user datasets.
    """
    from tqdm import tqdm

    from gaze_object_detector.core.bundle import load_bundle, save_bundle
    from gaze_object_detector.learning.cv import read_recordings

    _check_outputs(bundle_path, datasets, out, weight, prior_datasets, prior_cache, force)
    recs = read_recordings(list(datasets) if len(datasets) > 1 else datasets[0])
    bundle_path, bundle, why = choose_dims(bundle_path, load_bundle(bundle_path), recs, dims)
    if why:
        note(f'adapt: {why}')
    where = str(bundle_path)
    recipe = Recipe.of(bundle.metadata, where)
    if not prior_datasets:
        bundle.metadata.setdefault('prior', check_prior(bundle.metadata, where))  # fail early
    user = user_windows(recs, bundle.config, recipe, datasets, out, bundle_path)
    n_sim = 0 if prior_datasets else len(bundle.metadata['prior']['recordings'])
    fits = k * (len(CANDIDATE_WEIGHTS) + 1 if weight == AUTO else 1)
    with tqdm(total=n_sim + fits + 1, desc='adapt', unit='step',
              disable=None if progress else True) as bar:
        prior = prior_windows(bundle.metadata, bundle.config, recipe, where, prior_datasets,
                              prior_cache, tick=lambda: bar.update(), jobs=jobs,
                              note=lambda line: bar.write(f'warning: {line}', file=sys.stderr))
        bar.n = n_sim
        bar.refresh()
        new, report = adapt_windows(bundle, prior, user, weight, k, lambda: bar.update(),
                                    where, jobs)
    report['dims_note'] = why
    new.metadata['adapt']['dims_note'] = why
    new.metadata['training']['simulated'] = bool(
        not prior_datasets and all(r.meta.get('source') == 'simulated' for r in recs))
    if command:
        new.metadata['command'] = command
    save_bundle(new, out)
    return new, report
