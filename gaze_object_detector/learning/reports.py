"""Reports of the evaluation grid: a CSV, Markdown tables like the paper's, a Figure 4.

No ROS.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

from gaze_object_detector._fs import atomic_file, atomic_write_text
from gaze_object_detector.learning.methods import TARGETS
from gaze_object_detector.learning.report_metrics import metrics_table, NOTE, scheme_order
import numpy as np


def _label(r: dict[str, Any]) -> str:
    return f"{r['dims']}D G={r['grid']} T={r['window']} ({r['seconds']:g} s)"


def write_csv(results: list[dict[str, Any]], path: Path) -> None:
    """One row per task: configuration, method, scheme, mean and sd per metric."""
    with atomic_file(path, 'w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(['dims', 'grid', 'window_T', 'seconds', 'role', 'method', 'scheme',
                    'preset', 'n_windows', 'n_folds', 'metric', 'mean', 'sd', 'fit_seconds'])
        for r in results:
            metrics = r.get('metrics') or (['accuracy'] if r['role'] == 'classifier' else
                                           [f'mae100_{t}' for t in TARGETS])
            for i, m in enumerate(metrics):
                if 'missing' in r:  # a task that failed or never ran: marked, not dropped
                    w.writerow([r['dims'], r['grid'], r['window'], r['seconds'], r['role'],
                                r['method'], r['scheme'], r['preset'], '', '', m,
                                f"n/a ({r['missing']})", '', ''])
                    continue
                w.writerow([r['dims'], r['grid'], r['window'], r['seconds'], r['role'],
                            r['method'], r['scheme'], r['preset'], r['n_windows'],
                            r['n_folds'], m, f"{r['mean'][i]:.6f}", f"{r['sd'][i]:.6f}",
                            r['fit_seconds']])


def _paper_table(results: list[dict[str, Any]], role: str, columns: list[str],
                 cells: Any) -> str:
    """Markdown table with one row per dims x method and ``columns`` per CV scheme.

    ``cells(sel)`` turns the results of one dims x method x scheme into the cell texts.
    """
    rows = [r for r in results if r['role'] == role]
    schemes = sorted({r['scheme'] for r in rows}, key=scheme_order)
    head = '| dims | method | ' + ' | '.join(
        ' | '.join(f'{s}: {c}' for c in columns) for s in schemes) + ' |'
    lines = [head, '|' + '---|' * (2 + len(columns) * len(schemes))]
    for d in sorted({r['dims'] for r in rows}):
        for m in sorted({r['method'] for r in rows if r['dims'] == d}):
            texts: list[str] = []
            for s in schemes:
                sel = [r for r in rows if (r['dims'], r['method'], r['scheme']) == (d, m, s)]
                texts += gap_cells(sel, cells, len(columns))
            lines.append(f'| {d}D | {m} | ' + ' | '.join(texts) + ' |')
    return '\n'.join(lines)


def gap_cells(sel: list[dict[str, Any]], cells: Any, n: int) -> list[str]:
    """``cells`` of the results present; configurations failed or missing are marked."""
    if not sel:
        return [''] * n
    ok = [r for r in sel if 'missing' not in r]
    gaps: dict[str, int] = {}
    for r in sel:
        if 'missing' in r:
            gaps[r['missing']] = gaps.get(r['missing'], 0) + 1
    note = ', '.join(f'{v} of {len(sel)} configs {k}' for k, v in sorted(gaps.items()))
    if not ok:
        return [f'n/a ({note})'] + ['n/a'] * (n - 1)
    texts = list(cells(ok))
    if gaps:
        texts[-1] += f' [{note}]'
    return texts


def classification_table(results: list[dict[str, Any]]) -> str:
    """Markdown like the paper's classification table, random vs grouped CV side by side."""
    def cells(sel: list[dict[str, Any]]) -> list[str]:
        acc = np.array([r['mean'][0] for r in sel]) * 100
        lo, hi = sel[int(acc.argmin())], sel[int(acc.argmax())]
        return [f'{acc.min():.1f} ({_label(lo)})', f'{acc.max():.1f} ({_label(hi)})',
                f'{acc.mean():.1f} +- {acc.std():.1f}']

    return _paper_table(results, 'classifier', ['worst', 'best', 'mean +- sd'], cells)


def regression_table(results: list[dict[str, Any]]) -> str:
    """Markdown like the paper's regression table: MAE x 100 of x, y, w, h (best config)."""
    def cells(sel: list[dict[str, Any]]) -> list[str]:
        best = min(sel, key=lambda r: float(np.mean(r['mean'])))
        return [f'{v:.1f}' for v in best['mean']] + [_label(best)]

    return _paper_table(results, 'regressor', ['x', 'y', 'w', 'h', 'best config'], cells)


def write_figure(results: list[dict[str, Any]], path: Path) -> None:
    """Accuracy over grid per window and method (the paper's Figure 4), both CV schemes."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    rows = [r for r in results if r['role'] == 'classifier' and 'missing' not in r]
    if not rows:
        return
    dims = sorted({r['dims'] for r in rows})
    methods = sorted({r['method'] for r in rows})
    fig, axes = plt.subplots(len(dims), len(methods), squeeze=False, sharey=True,
                             figsize=(max(7.0, 4.2 * len(methods)), 3.4 * len(dims) + 0.6))
    windows = sorted({r['window'] for r in rows})
    colours = plt.cm.viridis(np.linspace(0, 0.9, len(windows)))
    for i, d in enumerate(dims):
        for j, m in enumerate(methods):
            ax = axes[i][j]
            _majority_lines(ax, [r for r in rows if (r['dims'], r['method']) == (d, m)],
                            windows, colours)
            for w, colour in zip(windows, colours):
                for s, style, mark in (('none', '-', 'o'), ('recording', '--', 's'),
                                       ('subject', ':', '^')):
                    sel = sorted((r for r in rows if (r['dims'], r['method'], r['window'],
                                                      r['scheme']) == (d, m, w, s)),
                                 key=lambda r: r['grid'])
                    if sel:
                        ax.plot([r['grid'] for r in sel], [100 * r['mean'][0] for r in sel],
                                style, marker=mark, ms=3, color=colour,
                                label=f'T={w} ({w / 200:g} s), {s}')
            ax.set_title(f'{m}, {d}D')
            ax.set_xlabel('grid G')
            ax.grid(alpha=0.3)
            if j == 0:
                ax.set_ylabel('accuracy %')
    axes[0][-1].legend(fontsize=6, loc='lower right')
    fig.suptitle('Classification accuracy on simulated data\nsolid: random k-fold (the '
                 "paper's protocol)\ndashed: recordings held out, dotted: subjects held out; "
                 "thin dash-dot: each window's majority baseline", fontsize=8)
    fig.tight_layout()
    with atomic_file(path, 'wb') as fh:
        fig.savefig(fh, format='png', dpi=110)
    plt.close(fig)


def _majority_lines(ax: Any, rows: list[dict[str, Any]], windows: list[int],
                    colours: Any) -> None:
    """Draw each window's majority baseline (mean over its results that store it)."""
    for w, colour in zip(windows, colours):
        values = [100 * r['mean'][r['metrics'].index('majority')] for r in rows
                  if r['window'] == w and 'majority' in r.get('metrics', [])]
        if values:
            ax.axhline(float(np.mean(values)), color=colour, lw=0.8, ls='-.', alpha=0.7,
                       zorder=0)


def _labels(results: list[dict[str, Any]]) -> str:
    """Which label the classifiers learned, in words (results before the option: window)."""
    names = {'window': "paper's window label (an annotated frame in the window)",
             'frame': "frame label (the newest frame's box flag)"}
    return ' / '.join(names.get(k, k) for k in sorted({r.get('label', 'window')
                                                       for r in results}))


def write_reports(results: list[dict[str, Any]], out: Path) -> list[Path]:
    """``results.csv``, ``tables.md`` and ``accuracy.png`` in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    csv_path, md_path, png_path = out / 'results.csv', out / 'tables.md', out / 'accuracy.png'
    write_csv(results, csv_path)
    windows = sorted({r['window'] for r in results})
    text = ('# Evaluation (window T in gaze samples at 200 Hz; seconds = T / 200: '
            + ', '.join(f'T={w} = {w / 200:g} s' for w in windows) + ')\n\n'
            "`none` = random k-fold (the paper's protocol; overlapping windows leak between "
            'folds), `recording` / `subject` = whole recordings / subjects held out. '
            'Classifiers learned the ' + _labels(results) + '.\n\n'
            '## Classification accuracy %\n\n' + classification_table(results)
            + '\n\n## Classification: accuracy beside baselines, % (best configuration)\n\n'
            + NOTE + '\n\n' + metrics_table(results)
            + '\n\n## Regression: mean absolute error x 100 of normalised x, y, w, h\n\n'
            + regression_table(results) + '\n')
    atomic_write_text(md_path, text)
    write_figure(results, png_path)
    return [csv_path, md_path, png_path] if png_path.exists() else [csv_path, md_path]
