"""The learning curve of ``adapt``: frame AUC on an unseen scenario against minutes of it.

Given a bundle, its recipe (methods and their parameters, preset, feature config, label,
stride, seed, training depth models: all read from the bundle) is trained on simulated
recordings of one *source* scenario only, at the bundle's camera, depth model and the
shipped sizes (models/README.md: 15 recordings of 5 minutes, 5 subjects, seed 0, protocol
phases dropped; each redrawn by the bundle's depth models as ``train --depth-model`` does;
:func:`depth_of`), with its operating point chosen on 3-fold
by-recording out-of-fold scores, as ``train --cv`` does. That one-scenario bundle is scored
on held-out recordings of the *target* scenario (new subjects and seeds), first as it is (0
minutes), then after :func:`~.adapt.adapt_windows` with one new recording of ``m`` minutes
of the target scenario (another new subject; test and adaptation recordings are simulated
with the depth the bundle was trained for and not redrawn, as a user's tracker gives it),
per repeat and per user weight. Every figure
is per scene frame on the held-out target recordings. Simulated data only. No ROS.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import dataclasses
import math
from pathlib import Path
from typing import Any, IO, TYPE_CHECKING

from gaze_object_detector.core.errors import ModelError
from gaze_object_detector.core.metrics import binary_metrics
from gaze_object_detector.learning.adapt import adapt_windows, fit_classifier, Recipe
from gaze_object_detector.learning.operating import choose_operating, classifier_scores
from gaze_object_detector.learning.prior import PRIOR_FORMAT, simulated_windows
from gaze_object_detector.learning.sparse import to_scipy
import numpy as np

if TYPE_CHECKING:
    from gaze_object_detector.core.bundle import Bundle
    from gaze_object_detector.core.heatmap import FeatureConfig
    from gaze_object_detector.core.labels import LabelledWindows

#: Goal of the frame AUC after adapting with 2 minutes of the target scenario.
GOAL_AUC = 0.80
#: Seeds of the held-out target recordings and of the adaptation recordings.
TEST_SEED, ADAPT_SEED = 1000, 2000


@dataclasses.dataclass(frozen=True)
class CurveSizes:
    """How much is simulated (defaults: the shipped sizes, 5 test recordings, 3 repeats)."""

    source_recordings: int = 15
    source_minutes: float = 5.0
    subjects: int = 5
    test_recordings: int = 5
    test_minutes: float = 5.0
    repeats: int = 3


def _entry(rid: str, subject: str, seed: int, minutes: float, scenario: str, camera: str,
           population_seed: int, protocol: bool, depth_model: str) -> dict[str, Any]:
    return {'id': rid, 'subject': subject, 'seed': seed, 'population_seed': population_seed,
            'minutes': float(minutes), 'object_share': 0.27, 'scenario': scenario,
            'camera': camera, 'protocol': protocol, 'depth_model': depth_model}


def source_entries(scenario: str, camera: str, sizes: CurveSizes, seed: int = 0,
                   depth_model: str = 'clean') -> list[dict[str, Any]]:
    """Return the recordings ``simulate --scenario S --camera C --seed SEED`` makes.

    As their ``prior`` entries (:func:`~.prior.prior_recipe`), with the ``depth_model`` they
    were simulated with (``--depth-model clean``: make_models.py's datasets).
    """
    from gaze_object_detector.data.simulate.dataset import recording_seed

    return [_entry(f'rec{k:02d}', f's{k % sizes.subjects}', recording_seed(seed, k),
                   sizes.source_minutes, scenario, camera, seed, True, depth_model)
            for k in range(sizes.source_recordings)]


def depth_of(bundle: Bundle) -> tuple[str, str]:
    """Return the depth models of the source recordings and of the test and user ones.

    The source is simulated as the bundle's prior was (its first entry's model, ``clean``
    without one), then redrawn by the bundle's ``depth_models``; the test and user
    recordings get the first of those (the camera's tracker: make_models.py lists it
    first), or the source's when the bundle has none.
    """
    from gaze_object_detector.learning.prior import LEGACY_DEPTH_MODEL

    entries = (bundle.metadata.get('prior') or {}).get('recordings') or [{}]
    source = str(entries[0].get('depth_model', LEGACY_DEPTH_MODEL))
    models = bundle.metadata.get('depth_models') or []
    return source, str(models[0]) if models else source


def camera_of(bundle: Bundle) -> str:
    """Return a bundle's simulated camera: its prior's, else the one at its resolution."""
    from gaze_object_detector.data.simulate.camera import CAMERAS

    prior = bundle.metadata.get('prior') or {}
    if prior.get('recordings'):
        return str(prior['recordings'][0]['camera'])
    size = (bundle.config.width, bundle.config.height)
    for name, cam in CAMERAS.items():
        if (cam.width, cam.height) == size:
            return name
    raise ModelError(f'learning-curve: no simulated camera is {size[0]}x{size[1]} px '
                     f'(cameras: {", ".join(sorted(CAMERAS))})')


def _operating_point(win: LabelledWindows, recipe: Recipe, config: FeatureConfig,
                     jobs: int) -> dict[str, Any]:
    from gaze_object_detector.learning.cv import folds

    oof = np.full(len(win), math.nan)
    for train, test in folds(len(win), win.recording, 'recording', 3):
        clf = fit_classifier(win.take(train), recipe, config, jobs)
        oof[test] = classifier_scores(clf, to_scipy(win.X.take(test)))
    return choose_operating(win, oof, recipe.label)


def source_bundle(bundle: Bundle, scenario: str, sizes: CurveSizes, jobs: int = 1,
                  tick: Callable[[], None] | None = None) -> tuple[Bundle, LabelledWindows]:
    """Train the bundle's recipe on one scenario; return (bundle, its prior windows)."""
    from gaze_object_detector.data.simulate.simulation import SIMULATOR_VERSION
    from gaze_object_detector.learning.training import fit_bundle

    recipe = Recipe.of(bundle.metadata, 'bundle')
    entries = source_entries(scenario, camera_of(bundle), sizes,
                             depth_model=depth_of(bundle)[0])
    win = simulated_windows(entries, bundle.config, recipe.protocol_phases, jobs, tick,
                            recipe.depth_models, recipe.random_state)
    win = win.take(slice(None, None, recipe.stride))
    meta = {'prior': {'format': PRIOR_FORMAT, 'kind': 'simulated',
                      'simulator_version': SIMULATOR_VERSION, 'recordings': entries},
            'training_stride': recipe.stride, 'protocol_phases': recipe.protocol_phases,
            **recipe.metadata(), **_operating_point(win, recipe, bundle.config, jobs)}
    one = fit_bundle([], bundle.config, recipe.classifier, recipe.regressor, recipe.preset,
                     random_state=recipe.random_state, n_jobs=jobs, metadata=meta,
                     windows=win, label=recipe.label, params=recipe.params)
    return one, win


def _score(bundle: Bundle, test: LabelledWindows) -> dict[str, float]:
    score, detected, _ = bundle.predict(test.X)
    return binary_metrics(test.frame_label, detected, score)


def learning_curve(bundle_path: Path | str, source: str = 'walk', target: str = 'tabletop',
                   minutes: Sequence[float] = (0, 1, 2, 5),
                   weights: Sequence[int | str] = ('auto',), sizes: CurveSizes = CurveSizes(),
                   folds: int = 3, jobs: int = 1,
                   progress: bool = True) -> list[dict[str, Any]]:
    """Rows ``{minutes, weight, repeat, roc_auc, balanced_accuracy, accuracy, majority}``.

    Raises:
        ModelError: ``source == target``, or no camera fits the bundle.
    """
    from tqdm import tqdm

    from gaze_object_detector.core.bundle import load_bundle

    if source == target:
        raise ModelError(f'learning-curve: the source and target scenario are both {source!r}')
    bundle = load_bundle(bundle_path)
    Recipe.of(bundle.metadata, str(bundle_path))   # a usable recipe, or one clear error
    camera, depth = camera_of(bundle), depth_of(bundle)[1]
    adapt_minutes = [m for m in minutes if m > 0]
    steps = (sizes.source_recordings + 4 + sizes.test_recordings
             + len(adapt_minutes) * sizes.repeats * (1 + len(weights) * (folds + 1)))
    rows: list[dict[str, Any]] = []
    with tqdm(total=steps, desc='learning-curve', unit='step',
              disable=None if progress else True) as bar:
        one, prior = source_bundle(bundle, source, sizes, jobs, bar.update)
        bar.update(4)
        test = simulated_windows(
            [_entry(f'test{k:02d}', f't{k}', TEST_SEED + k, sizes.test_minutes, target,
                    camera, TEST_SEED, False, depth) for k in range(sizes.test_recordings)],
            bundle.config, 'keep', jobs, bar.update)
        if 0 in minutes:
            rows.append({'minutes': 0.0, 'weight': 0, 'repeat': 0, **_score(one, test)})
        for r in range(sizes.repeats):
            for m in adapt_minutes:
                user = simulated_windows(
                    [_entry(f'adapt{r}_{m:g}min', f'a{r}', ADAPT_SEED + 100 * r + int(10 * m),
                            m, target, camera, ADAPT_SEED, False, depth)],
                    bundle.config, 'keep')   # every scene frame's window, as adapt
                bar.update()
                for w in weights:
                    new, report = adapt_windows(one, prior, user, w, folds, bar.update,
                                                str(bundle_path), jobs)
                    rows.append({'minutes': float(m), 'weight': w, 'repeat': r,
                                 'chosen_weight': report['weight'],
                                 'expected_balanced_accuracy':
                                     report['expected']['balanced_accuracy'],
                                 'threshold_chosen': report['threshold_chosen'],
                                 **_score(new, test)})
    return rows


def _groups(rows: Sequence[dict[str, Any]]) -> dict[tuple[str, float], list[dict[str, Any]]]:
    out: dict[tuple[str, float], list[dict[str, Any]]] = {}
    for row in rows:
        out.setdefault((str(row['weight']), float(row['minutes'])), []).append(row)

    def order(w: str) -> tuple[int, int]:
        return (1, 0) if not w.isdigit() else (0, int(w))

    return dict(sorted(out.items(), key=lambda kv: (kv[0][1], order(kv[0][0]))))


def curve_table(rows: Sequence[dict[str, Any]]) -> str:
    """Markdown table: per (minutes, weight) the mean and range over repeats."""
    lines = ['| target minutes | weight | repeats | frame AUC (min - max) | balanced accuracy '
             '| accuracy | majority |', '|---:|---:|---:|---:|---:|---:|---:|']
    for (w, m), group in _groups(rows).items():
        def mean(key: str) -> float:
            return float(np.nanmean([g[key] for g in group]))

        auc = [g['roc_auc'] for g in group]
        lines.append(f'| {m:g} | {w if m else "-"} | {len(group)} | {mean("roc_auc"):.3f} '
                     f'({min(auc):.3f} - {max(auc):.3f}) | {mean("balanced_accuracy"):.3f} '
                     f'| {mean("accuracy"):.3f} | {mean("majority"):.3f} |')
    return '\n'.join(lines)


def plot_curve(rows: Sequence[dict[str, Any]], path: Path | str | IO[bytes],
               title: str) -> Path | IO[bytes]:
    """Frame AUC against target minutes, one line per weight, the goal dashed (PNG).

    ``path``: a file name, or a binary file open for writing (``_fs.atomic_files``).
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from gaze_object_detector._fs import output_handle

    groups = _groups(rows)
    start = [g for (w, m), g in groups.items() if m == 0]
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for weight in dict.fromkeys(w for w, m in groups if m > 0):
        pts = [(m, g) for (w, m), g in groups.items() if w == weight]
        if start:
            pts = [(0.0, start[0])] + pts
        xs = [m for m, _ in pts]
        line = ax.plot(xs, [np.nanmean([r['roc_auc'] for r in g]) for _, g in pts],
                       marker='o', label=f'adapted, weight {weight}')[0]
        for m, g in pts:
            ax.plot([m] * len(g), [r['roc_auc'] for r in g], '.', color=line.get_color(),
                    alpha=0.5)
    ax.axhline(GOAL_AUC, ls='--', color='grey', lw=1, label=f'goal at 2 min ({GOAL_AUC})')
    ax.axhline(0.5, ls=':', color='grey', lw=1, label='chance')
    ax.set_xlabel('minutes of the target scenario given to adapt (one recording)')
    ax.set_ylabel('frame ROC AUC, held-out target recordings')
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8, loc='lower right')
    fig.tight_layout()
    target: Path | IO[bytes] = Path(path) if isinstance(path, (str, Path)) else path
    try:
        with output_handle(target) as fh:
            fig.savefig(fh, format='png', dpi=100)
    finally:
        plt.close(fig)
    return target
