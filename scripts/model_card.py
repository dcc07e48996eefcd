"""Print the model card's score table from bundles' own ``--cv`` figures (models/README.md).

    .venv/bin/python scripts/model_card.py models/*.npz

One row per bundle, from what ``train --cv K`` stored: the operating threshold and the flag
filter, then, on the by-recording out-of-fold scores they were chosen on (so slightly
optimistic), the unfiltered flag at that threshold per window (the paper's label) and per
scene frame, the filtered flag's flips per minute beside the truth's, and the by-recording
MAE x 100 of the regressor. Reads the metadata only (``core.bundle.load_bundle``).
"""

from __future__ import annotations

from pathlib import Path
import sys

from gaze_object_detector.core.bundle import load_bundle

COLUMNS = ('file | label | threshold | filter on / off (s) | majority | accuracy | bal. acc. | '
           'AUC | precision | recall | frame majority | frame acc. | frame bal. acc. | '
           'frame AUC | frame precision | frame recall | flips/min filtered flag (truth) | '
           'MAE x 100 x, y, w, h')


def row(path: str) -> str:
    """Return the table row of one bundle."""
    bundle = load_bundle(path)
    meta = bundle.metadata
    cv = meta.get('cv', {}).get('by_recording')
    chosen = meta.get('chosen_on', {})
    if not cv or 'at_threshold' not in chosen:
        return f'| `{Path(path).name}` | no operating-point figures stored (train --cv) |'
    flt = meta.get('flag_filter') or {}
    window, frame = chosen['at_threshold'], chosen['frame_at_threshold']

    def figures(m: dict) -> list[str]:
        return [f'{100 * m[k]:.1f}' for k in ('majority', 'accuracy', 'balanced_accuracy')] \
            + [f"{m['roc_auc']:.3f}"] + [f'{100 * m[k]:.1f}' for k in ('precision', 'recall')]

    return ' | '.join([
        f'| `{Path(path).name}`', meta.get('classifier', {}).get('label', 'window'),
        f'{bundle.threshold:.3f}', f"{flt.get('min_on_s', 0):g} / {flt.get('min_off_s', 0):g}",
        *figures(window), *figures(frame),
        f"{chosen['flips_per_min']:.0f} ({chosen['truth_flips_per_min']:.0f})",
        ', '.join(f"{cv[f'mae100_{t}']:.1f}" for t in ('cx', 'cy', 'w', 'h')) + ' |'])


def main(paths: list[str]) -> None:
    """Print the header and one row per bundle."""
    print(f'| {COLUMNS} |')
    print('|' + '|'.join('---' if i < 2 else '---:' for i in range(COLUMNS.count('|') + 1))
          + '|')
    for path in paths:
        print(row(path))


if __name__ == '__main__':
    main(sys.argv[1:] or sorted(str(p) for p in Path('models').glob('*.npz')))
