"""Training and using bundles: ``fit_bundle`` and the ``train`` / ``predict`` commands.

No ROS.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import csv
from pathlib import Path
import time
from typing import Any, TYPE_CHECKING
import warnings

from gaze_object_detector._fs import atomic_file
from gaze_object_detector.core.errors import ModelError
from gaze_object_detector.core.heatmap import FeatureConfig
from gaze_object_detector.core.labels import labelled_windows, LabelledWindows
from gaze_object_detector.learning.cv import folds, groups_of, read_recordings
from gaze_object_detector.learning.methods import (check, describe_estimator, export_model,
                                                   make, make_classifier, make_regressor,
                                                   regression_rows, TARGETS, with_events)
from gaze_object_detector.learning.operating import (choose_operating, CLASSIFIER_METRICS,
                                                     classifier_scores, fold_metrics)
from gaze_object_detector.learning.prior import prior_recipe, redraw_one
from gaze_object_detector.learning.scoring import predict_recording, Predictions
from gaze_object_detector.learning.sparse import to_scipy
from gaze_object_detector.learning.weighting import fit_weighted
import numpy as np

if TYPE_CHECKING:
    from gaze_object_detector.core.bundle import Bundle
    from gaze_object_detector.data.recording import Recording


def _training_meta(recordings: list[Recording], win: LabelledWindows, n_reg: int,
                   random_state: int, label: str) -> dict[str, Any]:
    return {'recordings': list(dict.fromkeys(r.recording_id for r in recordings)),
            'subjects': sorted({r.subject for r in recordings}),
            'windows': int(len(win)), 'positive': int(win.target(label).sum()),
            'label': label,
            'regression_windows': int(n_reg),
            'simulated': all(r.meta.get('source') == 'simulated' for r in recordings)
            if recordings else False,
            'random_state': random_state}


def _versions() -> dict[str, str]:
    import sklearn

    from gaze_object_detector import __version__

    return {'gaze_object_detector': __version__, 'scikit-learn': sklearn.__version__,
            'numpy': np.__version__}


# Over 60 lines: the docstring documents each of its twelve arguments.
def fit_bundle(recordings: list[Recording], config: FeatureConfig, classifier: str = 'knn',
               regressor: str = 'tree', preset: str = 'paper', random_state: int = 0,
               n_jobs: int | None = None, metadata: dict[str, Any] | None = None,
               windows: LabelledWindows | None = None, label: str = 'window',
               sample_weight: np.ndarray | None = None,
               params: tuple[dict[str, Any] | None, dict[str, Any] | None] = (None, None)
               ) -> Bundle:
    """Train a classifier and a regressor on the recordings' windows; return a Bundle.

    Args:
        recordings: Recordings with box annotations.
        config: The :class:`~gaze_object_detector.core.heatmap.FeatureConfig`.
        classifier: Classification method (``registry.CLASSIFIERS``).
        regressor: Regression method (``registry.REGRESSORS``).
        preset: ``paper`` or ``tuned``.
        random_state: Seed of bagging and subsampling.
        n_jobs: Parallel jobs while fitting.
        metadata: Extra metadata to store (e.g. cross-validation figures, the command).
        windows: Precomputed ``labels.labelled_windows(recordings, config)``.
        label: The classifier's target (``labels.TARGET_LABELS``): ``window`` (the paper's)
            or ``frame`` (the newest frame's box flag). The regressor learns the box of the
            paper's rule either way.
        sample_weight: How many times each window counts (``adapt``'s user weight;
            :func:`~.weighting.fit_weighted`); None: once each.
        params: The classifier's and the regressor's parameters over the preset's (None:
            the preset's).

    Raises:
        ModelError: no windows, only one class, or no window with an object.
    """
    from gaze_object_detector.core.bundle import Bundle

    check(classifier, 'classifier', preset)
    check(regressor, 'regressor', preset)
    config = with_events(config, classifier, regressor)
    win = windows if windows is not None else labelled_windows(recordings, config)
    if len(win) == 0:
        raise ModelError(f'no full window of {config.window} samples in the recordings')
    target = win.target(label)
    if len(set(np.unique(target).tolist())) < 2:
        raise ModelError('training windows hold only one class; need windows with and '
                         'without an object')
    reg_rows = regression_rows(win.label, win.box)
    n, X = config.n_features, to_scipy(win.X)
    clf = make_classifier(classifier, preset, n, random_state, n_jobs, config.shape, params[0])
    fit_weighted(clf, X, target, sample_weight)
    reg = make_regressor(regressor, preset, n, random_state, n_jobs, config.shape, params[1])
    fit_weighted(reg, X[reg_rows], win.box[reg_rows],
                 None if sample_weight is None else sample_weight[reg_rows])
    meta = {
        'classifier': {'method': classifier, 'preset': preset, 'label': label,
                       'estimator': describe_estimator(clf)},
        'regressor': {'method': regressor, 'preset': preset, 'targets': list(TARGETS),
                      'estimator': describe_estimator(reg)},
        'training': _training_meta(recordings, win, len(reg_rows), random_state, label),
        'versions': _versions(),
    }
    meta.update(metadata or {})
    bundle = Bundle(config=config, classifier=export_model(clf, n),
                    regressor=export_model(reg, n), metadata=meta)
    bundle.estimators = (clf, reg)
    return bundle


def fold_scores(win: LabelledWindows, role: str, method: str, scheme: str, k: int,
                preset: str = 'paper', params: dict[str, Any] | None = None,
                shape: tuple[int, ...] | None = None,
                fit_seconds: list[float] | None = None, full: bool = False,
                oof: np.ndarray | None = None, label: str = 'window') -> list[list[float]]:
    """Per fold: ``[accuracy]`` (classifier) or the four MAE x 100 (regressor).

    The classifier learns ``win.target(label)``; its figures are given against both labels
    either way (``operating.fold_metrics``), its plain accuracy against ``label``.

    With ``full``, a classifier fold gives every figure of
    ``operating.CLASSIFIER_METRICS`` (accuracy first). ``fit_seconds``, if given, receives
    the time each fit took; ``oof`` (float array, one per window), the classifier's
    out-of-fold scores.
    """
    X = to_scipy(win.X)
    n_cells = win.X.shape[1]
    rows = (np.arange(len(win)) if role == 'classifier'
            else regression_rows(win.label, win.box))
    target = win.target(label)
    scores = []
    for train, test in folds(len(rows), groups_of(win, scheme)[rows], scheme, k):
        tr, te = rows[train], rows[test]
        est = make(method, role, preset, n_cells, shape=shape, params=params)
        t0 = time.perf_counter()
        est.fit(X[tr], target[tr] if role == 'classifier' else win.box[tr])
        if fit_seconds is not None:
            fit_seconds.append(time.perf_counter() - t0)
        if role == 'classifier':
            detected = est.predict(X[te]) == 1
            if full or oof is not None:
                score = classifier_scores(est, X[te])
                if oof is not None:
                    oof[te] = score
            scores.append(fold_metrics(win.take(te), score, detected, scheme != 'none')
                          if full else [float((detected == target[te]).mean())])
        else:
            scores.append((np.abs(est.predict(X[te]) - win.box[te]).mean(axis=0)
                           * 100).tolist())
    return scores


def cv_summary(win: LabelledWindows, classifier: str, regressor: str, preset: str, k: int,
               config: FeatureConfig,
               oof: np.ndarray | None = None, label: str = 'window',
               params: tuple[dict[str, Any] | None, dict[str, Any] | None] = (None, None)
               ) -> dict[str, dict[str, float]]:
    """Random and by-recording k-fold figures of one classifier/regressor pair.

    Each has the mean over folds of every ``operating.CLASSIFIER_METRICS`` figure (per
    window and per frame, at the classifier's own rule ``score > 0.5``), ``accuracy_sd``
    and the four MAE x 100. ``oof``, if given, receives the by-recording out-of-fold scores;
    ``params``: as :func:`fit_bundle`'s.
    """
    out = {}
    for scheme in ('none', 'recording'):
        folds_ = fold_scores(win, 'classifier', classifier, scheme, k, preset,
                             shape=config.shape, full=True,
                             oof=oof if scheme == 'recording' else None, label=label,
                             params=params[0])
        table = np.asarray(folds_, dtype=np.float64)
        with np.errstate(all='ignore'):
            means = [float(np.nanmean(c)) if np.isfinite(c).any() else float('nan')
                     for c in table.T]
        mae = fold_scores(win, 'regressor', regressor, scheme, k, preset, shape=config.shape,
                          params=params[1])
        m = np.mean(mae, axis=0)
        out['random' if scheme == 'none' else 'by_recording'] = {
            'folds': k, **dict(zip(CLASSIFIER_METRICS, means)),
            'accuracy_sd': float(np.std(table[:, 0])),
            **{f'mae100_{t}': float(v) for t, v in zip(TARGETS, m)}}
    return out


def dataset_windows(recs: list[Recording], config: FeatureConfig,
                    protocol_phases: str = 'drop', bundle: Path | str | None = None,
                    datasets: Sequence[Path | str] = ()) -> LabelledWindows:
    """Windows of every recording; one error naming every recording of another resolution.

    ``bundle``: the config is that bundle's (``adapt``, the prior): the error names it, and
    the ``datasets`` the recordings come from, instead of advising to train.

    Raises:
        FeatureConfigError: recordings differ in resolution from the config's.
    """
    from gaze_object_detector.core.errors import FeatureConfigError

    other = [f'{r.recording_id} ({r.width}x{r.height})' for r in recs
             if (r.width, r.height) != (config.width, config.height)]
    more = f' and {len(other) - 10} more' if len(other) > 10 else ''
    if other and bundle is not None:
        where = f' in {", ".join(str(d) for d in datasets)}' if datasets else ''
        raise FeatureConfigError(
            f'bundle {bundle} is at resolution {config.width}x{config.height} but recordings '
            f'{", ".join(other[:10])}{more}{where} are not: give recordings of the '
            "bundle's camera, or a bundle of theirs")
    if other:
        raise FeatureConfigError(
            f'recordings differ in resolution: {config.width}x{config.height} (from '
            f'{recs[0].recording_id}) but {", ".join(other[:10])}{more}; train on one '
            'resolution per bundle')
    return labelled_windows(recs, config, protocol_phases)


def redraw_depth(recs: list[Recording], models: list[str], seed: int) -> list[Recording]:
    """Each recording once per depth model, its depth redrawn (``train --depth-model``).

    The recorded depth is taken as the noise-free fixated distance and measured again by
    the named model of ``data/simulate/depth.py``; every copy keeps its recording's id and
    subject, so grouped folds keep the copies of a recording together. Recording ``k``
    under model ``j`` draws from its own stream of ``seed`` (:func:`~.prior.redraw_one`).

    Raises:
        SimulationError: an unknown model name.
    """
    from gaze_object_detector.data.simulate.depth import check_depth_model

    for name in models:
        check_depth_model(name)
    return [redraw_one(rec, name, seed, j, k)
            for j, name in enumerate(models) for k, rec in enumerate(recs)]


def _with_depth_models(recs: list[Recording], depth_models: list[str] | None, seed: int,
                       meta: dict[str, Any]) -> list[Recording]:
    """Return ``recs`` redrawn by ``depth_models`` (if any), noted in ``meta``."""
    if not depth_models:
        return recs
    meta['depth_models'] = list(depth_models)
    return redraw_depth(recs, list(depth_models), seed)


def train_bundle(dataset: Path | str | list[Path],
                 make_config: Callable[[int, int], FeatureConfig], classifier: str,
                 regressor: str, preset: str, out: Path | str, cv: int = 0, seed: int = 0,
                 command: str = '', stride: int = 1, protocol_phases: str = 'drop',
                 force: bool = False, label: str = 'frame', depth_models: list[str] | None = None,
                 params: tuple[dict[str, Any] | None, dict[str, Any] | None] = (None, None)
                 ) -> Bundle:
    """Train on every recording of a dataset (or several) and save the bundle (``train``).

    ``label`` is the classifier's target (:func:`fit_bundle`); ``frame`` by default, the
    question the node answers.

    ``stride`` keeps every k-th window (neighbouring windows overlap almost entirely, so a
    stride of a few frames loses little and keeps the bundle small). With ``cv`` >= 2 the
    bundle also stores the cross-validated figures and the operating point (``threshold``,
    ``flag_filter``) chosen on the by-recording out-of-fold scores
    (:func:`~.operating.choose_operating`); without, no threshold is stored and the
    classifier's own rule applies. When every recording was simulated, the bundle also
    stores what re-simulates them (``prior``, :func:`~.prior.prior_recipe`) for ``adapt``.
    ``depth_models`` (if given) redraws the depth first (:func:`redraw_depth`; stored as
    ``depth_models``); ``params``: as :func:`fit_bundle`'s.

    Raises:
        OutputError: ``out`` exists (without ``force``) or equals/contains/lies inside the
            dataset.
    """
    from gaze_object_detector._fs import check_output
    from gaze_object_detector.core.bundle import save_bundle

    inputs = [dataset] if isinstance(dataset, (str, Path)) else list(dataset)
    check_output(out, inputs, force, what='bundle')
    check_output(Path(str(out) + '.sha256'), inputs, force, what='checksum file')
    recs = read_recordings(dataset)
    config = with_events(make_config(recs[0].width, recs[0].height), classifier, regressor)
    meta: dict[str, Any] = {'command': command} if command else {}
    meta.update(training_stride=stride, protocol_phases=protocol_phases)
    prior = prior_recipe(recs)
    if prior is not None:
        meta['prior'] = prior  # what ``adapt`` re-simulates (the recordings as read)
    recs = _with_depth_models(recs, depth_models, seed, meta)
    if any(params):   # train --depth-summary / --position-free
        meta['method_params'] = {'classifier': params[0], 'regressor': params[1]}
    win = dataset_windows(recs, config, protocol_phases)
    if stride > 1:
        win = win.take(slice(None, None, stride))
    if cv:
        oof = np.full(len(win), np.nan)
        meta['cv'] = cv_summary(win, classifier, regressor, preset, cv, config, oof, label,
                                params)
        meta.update(choose_operating(win, oof, label))
    bundle = fit_bundle(recs, config, classifier, regressor, preset, random_state=seed,
                        metadata=meta, windows=win, label=label, params=params)
    save_bundle(bundle, out)
    return bundle


#: The columns of ``predict``'s CSV (:func:`predict_csv`).
PREDICT_COLUMNS = ('recording', 't_end', 'score', 'detected', 'cx', 'cy', 'w', 'h',
                   'true_label', 'true_cx', 'true_cy', 'true_w', 'true_h',
                   'true_frame_label', 'flag', 'protocol')


def _prediction_rows(p: Predictions, width: int, height: int) -> list[list[object]]:
    scale = np.array([width, height, width, height], np.float64)
    px, truth = p.box * scale, p.true_box * scale
    return [[p.recording[i], int(p.t_end[i]), f'{p.score[i]:.6f}', int(p.detected[i]),
             *(f'{v:.2f}' for v in px[i]), int(p.label[i]),
             *('' if not np.isfinite(v) else f'{v:.2f}' for v in truth[i]),
             int(p.frame_label[i]), int(p.flag[i]), int(p.protocol[i])]
            for i in range(len(p))]


def _check_depth(bundle: Bundle, recs: list[Recording], dataset: str, bundle_path: str,
                 out: str) -> None:
    """Raise FeatureConfigError when a 3D bundle meets recordings without any depth."""
    from gaze_object_detector.core.errors import FeatureConfigError

    if bundle.config.dims == 3 and recs and all(
            not np.isfinite(r.gaze_xyz[:, 2]).any() for r in recs):
        raise FeatureConfigError(
            f'{dataset}: the recordings have no depth (z) but bundle {bundle_path} is 3D; '
            f"use a 2D bundle (e.g. models/gaze_2d.npz) or its fallback (--fallback-bundle '' "
            f"or a path, not 'none'); nothing to predict, {out} not written")


def _fallback_bundle(bundle: Bundle, setting: str, max_bytes: int | None) -> Bundle | None:
    """Return the 2D bundle that answers for a 3D ``bundle`` without usable depth (or None)."""
    from gaze_object_detector.core.depth_fallback import load_fallback
    from gaze_object_detector.resources import fallback_bundle_for

    if bundle.config.dims != 3:
        return None
    cfg = bundle.config
    return load_fallback(bundle, fallback_bundle_for(setting, cfg.width, cfg.height), max_bytes)


def _note_fallback(parts: list[Predictions], recs: list[Recording], bundle_path: Path | str,
                   setting: str, warn: Callable[[str], None]) -> None:
    """Say once how many windows the 2D fallback answered, and which depth each recording has."""
    from gaze_object_detector.core.depth_signal import depth_kind

    answered = sum(int(p.fallback.sum()) for p in parts)
    total = sum(len(p) for p in parts)
    if not answered:
        return
    kinds = [f'{r.recording_id} ({depth_kind(r.gaze_xyz[:, 2])})'
             for r, p in zip(recs, parts) if p.fallback.any()]
    warn(f'bundle {bundle_path} is 3D: its 2D fallback ({setting or "the shipped one"}) '
         f'answered {answered} of {total} windows, where the gaze had no usable depth '
         f'(none, constant, or the first seconds): {", ".join(kinds[:5])}'
         f'{" ..." if len(kinds) > 5 else ""}')


def _predict_all(recs: list[Recording], bundle: Bundle, second: Bundle | None,
                 threshold: float | None, allow_mismatch: bool, bundle_path: Path | str
                 ) -> tuple[list[list[Any]], list[Predictions], list[str]]:
    """Return the CSV rows, the predictions and the mismatched recordings of ``recs``.

    Raises:
        FeatureConfigError: a recording's resolution is not the bundle's (and not allowed).
    """
    from gaze_object_detector.core.errors import FeatureConfigError

    trained = f'{bundle.config.width}x{bundle.config.height}'
    rows: list[list[Any]] = []
    parts: list[Predictions] = []
    mismatched: list[str] = []
    for rec in recs:
        if f'{rec.width}x{rec.height}' != trained:
            if not allow_mismatch:
                raise FeatureConfigError(
                    f'recording {rec.recording_id!r} is {rec.width}x{rec.height} px but bundle '
                    f'{bundle_path} was trained on {trained}; use a bundle of this camera, or '
                    '--allow-resolution-mismatch (gaze binned relative to the recording)')
            mismatched.append(f'{rec.recording_id} ({rec.width}x{rec.height})')
        parts.append(predict_recording(rec, bundle, threshold, second))
        rows += _prediction_rows(parts[-1], rec.width, rec.height)
    return rows, parts, mismatched


def predict_csv(bundle_path: Path | str, dataset: Path | str, out: Path | str,
                max_bytes: int | None = None, force: bool = False,
                threshold: float | None = None, allow_resolution_mismatch: bool = False,
                warn: Callable[[str], None] | None = None,
                fallback: str = '') -> Predictions:
    """Predict every window of a dataset with a bundle; write one CSV row per window.

    Columns :data:`PREDICT_COLUMNS`: boxes in pixels (true_*: empty where none); flag is
    what the node publishes (``detected`` through the bundle's flag filter); protocol 1:
    the window overlaps a calibration/validation phase. ``detected`` is ``score >
    threshold`` (``threshold``, else the bundle's, else the classifier's rule). Returns
    the predictions (``learning.scoring``; ``predict`` prints their summary).

    A recording at another resolution than the bundle's is refused unless
    ``allow_resolution_mismatch``: then its gaze is binned relative to its own size (the
    model sees the same normalised positions) and boxes are scaled to it, and ``warn``
    (default: :func:`warnings.warn`) is called once with the mismatched recordings.

    A 3D bundle answers as the node does: while a recording's gaze has no usable depth
    (none, or constant) its 2D sibling answers (``fallback``: a 2D bundle's path, '' = the
    shipped one of the bundle's camera, 'none' = no fallback); ``warn`` is then called
    once with the share of windows it answered and each such recording's kind of depth.

    Raises:
        OutputError: ``out`` exists (without ``force``) or equals, contains or is in an input.
        RecordingError: no recording has a full window (nothing to write; no file is made).
        FeatureConfigError: a recording's resolution differs from the bundle's (without
            ``allow_resolution_mismatch``), or the bundle is 3D, no recording has depth
            and ``fallback`` is 'none'.
        BundleError: the fallback bundle is missing, not 2D or of another camera.
    """
    from gaze_object_detector._fs import check_output
    from gaze_object_detector.core.bundle import DEFAULT_MAX_BYTES, load_bundle
    from gaze_object_detector.core.errors import RecordingError
    from gaze_object_detector.data.recording import read_dataset

    check_output(out, [dataset, bundle_path], force, what='output')
    bundle = load_bundle(bundle_path, max_bytes=max_bytes or DEFAULT_MAX_BYTES)
    second = _fallback_bundle(bundle, fallback, max_bytes)
    trained = f'{bundle.config.width}x{bundle.config.height}'
    recs = read_dataset(dataset)
    rows, parts, mismatched = _predict_all(recs, bundle, second, threshold,
                                           allow_resolution_mismatch, bundle_path)
    if mismatched:
        (warn or warnings.warn)(
            f'resolution mismatch allowed: bundle {bundle_path} was trained on {trained}; '
            f'{len(mismatched)} recording(s) binned relative to their own size: '
            f'{", ".join(mismatched[:5])}{" ..." if len(mismatched) > 5 else ""}')
    if second is not None:
        _note_fallback(parts, recs, bundle_path, fallback, warn or warnings.warn)
    if not rows:
        _check_depth(bundle, recs, f'{dataset}', f'{bundle_path}', f'{out}')
        raise RecordingError(f'{dataset}: no scene frame has a full window of '
                             f'{bundle.config.window} samples ({bundle.config.describe()}); '
                             f'nothing to predict, {out} not written')
    with atomic_file(Path(out), 'w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(PREDICT_COLUMNS)
        w.writerows(rows)
    return Predictions.concat(parts)
