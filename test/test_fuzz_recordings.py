"""Fuzzing the native reader through every reading verb, in-process (issue 10's proof).

Hypothesis corrupts one file of a small native dataset (byte flips, truncation, huge numbers,
bad JSON, inserted bytes) and runs ``inspect``, ``features``, ``train`` and ``convert`` on it
through ``cli.main.main``. Whatever the corruption, the verb ends with exit 0 (the corruption
was harmless) or exit 1 with exactly one ``error:`` line and no traceback; an output folder
holds nothing after a failure, and the inputs are byte-identical afterwards.
"""

import contextlib
import hashlib
import io
from pathlib import Path
import shutil
import tempfile

from gaze_object_detector.cli.main import main
from gaze_object_detector.data.recording import Recording, write_recording
from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest

FILES = ('gaze.csv', 'boxes.csv', 'recording.json')
HUGE = ('1e308', '-1e308', '1e400', 'inf', 'nan', '9' * 25, '-' + '9' * 25, str(2**63),
        '0', '-1', '1e-300', '"x"', 'null', '[]', '{}', '[[[[[[[[', '"' * 3)


def _recording(rid: str, seed: int) -> Recording:
    rng = np.random.default_rng(seed)
    n = 240
    t = 1_600_000_000_000_000_000 + np.arange(n, dtype=np.int64) * 5_000_000
    xyz = np.column_stack([rng.uniform(0, 1088, n), rng.uniform(0, 1080, n),
                           rng.uniform(0.5, 5, n)])
    frames = t[::7]
    box_t = frames[10:25]
    boxes = np.tile([300.0, 300.0, 500.0, 520.0], (len(box_t), 1)) + rng.uniform(0, 9, (15, 1))
    return Recording(rid, 1088, 1080, f's{seed}', t, xyz, frames, box_t, boxes,
                     ('cup',) * len(box_t))


@pytest.fixture(scope='module')
def pristine(tmp_path_factory):
    folder = tmp_path_factory.mktemp('fuzz') / 'ds'
    for k in range(2):
        write_recording(_recording(f'rec{k}', k), folder)
    return folder


def _digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob('*')) if p.is_file()}


@st.composite
def corruptions(draw):
    name = draw(st.sampled_from(FILES))
    kind = draw(st.sampled_from(('flip', 'truncate', 'number', 'insert', 'json')))
    return name, kind, draw(st.integers(0, 10**6)), draw(st.sampled_from(HUGE)), \
        draw(st.binary(min_size=1, max_size=4))


def _corrupt(path: Path, kind: str, where: int, number: str, blob: bytes) -> None:
    data = bytearray(path.read_bytes())
    i = where % max(len(data), 1)
    if kind == 'flip':
        data[i] ^= 1 << (where % 8)
    elif kind == 'truncate':
        del data[i:]
    elif kind == 'insert':
        data[i:i] = blob
    elif kind == 'number':        # replace the i-th number-like token by a huge/odd value
        text = data.decode('utf-8')
        tokens = [k for k, c in enumerate(text) if c.isdigit() and (k == 0 or not
                                                                    text[k - 1].isdigit())]
        k = tokens[where % len(tokens)]
        end = k
        while end < len(text) and (text[end].isdigit() or text[end] in '.e-'):
            end += 1
        data = bytearray((text[:k] + number + text[end:]).encode('utf-8'))
    else:                         # structural JSON/CSV damage: drop or double a delimiter
        for c in b'{}[],:"\n':
            j = data.find(bytes([c]), i)
            if j >= 0:
                data[j:j + 1] = b'' if where % 2 else bytes([c, c])
                break
    path.write_bytes(bytes(data))


VERBS = (
    lambda ds, out: ['inspect', str(ds)],
    lambda ds, out: ['features', str(ds), '--window', '40', '--grid', '4', '--dims', '3',
                     '--out', str(out / 'f.npz')],
    lambda ds, out: ['train', str(ds), '--window', '40', '--grid', '4', '--dims', '2',
                     '--classifier', 'tree', '--regressor', 'tree', '--out',
                     str(out / 'b.npz')],
    lambda ds, out: ['convert', str(ds), '--out', str(out / 'bags'), '--quiet'],
)


def _run(argv: list[str]) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(argv)
    return rc, err.getvalue()


@settings(max_examples=100, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture,
                                 HealthCheck.too_slow])
@given(corruption=corruptions())
def test_corrupt_recordings_fail_cleanly_in_every_verb(pristine, corruption):
    name, kind, where, number, blob = corruption
    with tempfile.TemporaryDirectory() as work:
        ds = Path(work) / 'ds'
        shutil.copytree(pristine, ds)
        _corrupt(ds / 'rec1' / name, kind, where, number, blob)
        before = _digest(ds)
        for verb in VERBS:
            out = Path(work) / 'out'
            out.mkdir()
            argv = verb(ds, out)
            rc, err = _run(argv)
            assert 'Traceback' not in err, (argv, err)
            if rc == 1:
                lines = [line for line in err.splitlines() if 'Warning' not in line]
                assert len(lines) == 1 and lines[0].startswith('error: '), (argv, err)
                assert not any(out.iterdir()), (argv, list(out.rglob('*')))
            else:
                assert rc == 0, (argv, rc, err)
            assert _digest(ds) == before, argv
            shutil.rmtree(out)


# ------------------------------------------------ import sources, options and result files

REAL = Path(__file__).resolve().parent / 'data' / 'pupil_invisible_example'
REAL_ID = 'b2345e8e-d5d9-49fe-a6bc-2a04432a24e5'


def _write(path: Path, lines: list[str]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')


@pytest.fixture(scope='module')
def sources(tmp_path_factory, pristine):
    """One small source per importer kind, with the files a corruption may hit."""
    root = tmp_path_factory.mktemp('sources')
    shutil.copytree(REAL, root / 'ts')
    gaze_t = [line.split(',')[2] for line in (REAL / 'gaze.csv').read_text().splitlines()[1:]]
    world_t = [line.split(',')[2] for line in
               (REAL / 'world_timestamps.csv').read_text().splitlines()[1:]]
    _write(root / 'mm' / 'gaze.csv', ['section id,recording id,timestamp [ns],gaze detected '
                                      'on surface'] +
           [f'sec-1,{REAL_ID},{t},{k % 3 > 0}' for k, t in enumerate(gaze_t[300:700])])
    _write(root / 'mm' / 'surface_positions.csv',
           ['section id,timestamp [ns],tl x [px],tl y [px],tr x [px],tr y [px],br x [px],'
            'br y [px],bl x [px],bl y [px]'] +
           [f'sec-1,{t},200,100,700,120,720,600,180,580' for t in world_t[40:140]])
    _write(root / 'core' / 'gaze_positions.csv',
           ['gaze_timestamp,norm_pos_x,norm_pos_y,confidence,gaze_point_3d_z'] +
           [f'{100 + k / 200:.4f},0.{k % 9 + 1},0.5,0.9,{800 + k}' for k in range(300)])
    _write(root / 'core' / 'world_timestamps.csv',
           ['# timestamps [seconds]'] + [f'{100 + k / 30:.6f}' for k in range(45)])
    shutil.copytree(pristine / 'rec0', root / 'tracks' / 'rec0')
    _write(root / 'tracks' / 'gt.txt',
           [f'{k},1,250,250,300,300,1,1,1.0' for k in range(1, 30)]
           + [f'{k},2,0,0,50,50,1,1,1.0' for k in range(1, 30)])
    return root


IMPORTS = {
    'mm': (('mm/gaze.csv', 'mm/surface_positions.csv', 'ts/gaze.csv',
            'ts/world_timestamps.csv', 'ts/info.json'),
           lambda s, out: ['import', 'pupil-cloud-marker-mapper', s / 'mm', '--timeseries',
                           s / 'ts', '--out', out]),
    'core': (('core/gaze_positions.csv', 'core/world_timestamps.csv'),
             lambda s, out: ['import', 'pupil-core', s / 'core' / 'gaze_positions.csv',
                             '--resolution', '1088', '1080', '--world-timestamps',
                             s / 'core' / 'world_timestamps.csv', '--out', out]),
    'tracks': (('tracks/gt.txt', 'tracks/rec0/gaze.csv', 'tracks/rec0/recording.json'),
               lambda s, out: ['import', 'box-tracks', s / 'tracks' / 'gt.txt', '--gaze',
                               s / 'tracks' / 'rec0', '--out', out]),
}


#: Odd cell values: out of range, not finite, fractional, empty, not a number.
CELLS = ('1e20', '9' * 25, str(2**63), '-5', 'inf', 'nan', '1.5', '', '1e308', 'x', '-0')


@st.composite
def source_corruptions(draw):
    kind, name = draw(st.sampled_from([(k, n) for k in sorted(IMPORTS) for n in IMPORTS[k][0]]))
    how = draw(st.sampled_from(('flip', 'truncate', 'number', 'insert', 'json', 'cell', 'cell',
                                'cell', 'cell')))
    return kind, name, how, draw(st.integers(0, 10**6)), \
        draw(st.sampled_from(CELLS if how == 'cell' else HUGE)), \
        draw(st.binary(min_size=1, max_size=4))


def _corrupt_cell(path: Path, where: int, value: str) -> None:
    """Replace one CSV cell (a data row's, chosen by ``where``) by ``value``."""
    lines = path.read_text(encoding='utf-8').split('\n')
    row = 1 + where % max(len(lines) - 2, 1)
    cells = lines[row].split(',')
    cells[(where // 7) % len(cells)] = value
    lines[row] = ','.join(cells)
    path.write_text('\n'.join(lines), encoding='utf-8')


@settings(max_examples=200, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(corruption=source_corruptions())
def test_corrupt_import_sources_fail_cleanly(sources, corruption):
    """Every importer: exit 0, or one error line and nothing written; sources unchanged."""
    kind, name, how, where, number, blob = corruption
    with tempfile.TemporaryDirectory() as work:
        src = Path(work) / 'src'
        shutil.copytree(sources, src)
        if how == 'cell' and name.endswith(('.csv', '.txt')):
            _corrupt_cell(src / name, where, number)
        else:
            _corrupt(src / name, 'flip' if how == 'cell' else how, where, number, blob)
        before = _digest(src)
        out = Path(work) / 'out'
        argv = [str(a) for a in IMPORTS[kind][1](src, out)]
        rc, err = _run(argv)
        assert 'Traceback' not in err, (argv, err)
        assert rc in (0, 1), (argv, rc, err)
        if rc == 1:
            lines = [line for line in err.splitlines() if not line.startswith('warning: ')]
            assert len(lines) == 1 and lines[0].startswith('error: '), (argv, err)
            assert not out.exists(), list(out.rglob('*'))
        assert _digest(src) == before


#: Options with a stated range: (argv before the value, what an accepted value must be).
OPTIONS = (
    (['train', 'DS', '--out', 'b.npz', '--cv'], lambda v: v == 0 or 2 <= v <= 100),
    (['train', 'DS', '--out', 'b.npz', '--seed'], lambda v: 0 <= v < 2**32),
    (['evaluate', 'DS', '--out', 'o', '--cv'], lambda v: 2 <= v <= 100),
    (['evaluate', 'DS', '--out', 'o', '--jobs'], lambda v: v == -1 or 1 <= v <= 1024),
    (['bundle', '--max-bundle-mb'], lambda v: 0 < v <= 1e6),
    (['predict', 'B', 'DS', '--out', 'p.csv', '--threshold'], lambda v: 0 <= v <= 1),
    (['replay', 'BAG', '--depth'], lambda v: 1 <= v <= 10**6),
    (['simulate', '--out', 'o', '--minutes'], lambda v: 0.1 <= v <= 600),
    (['import', 'pupil-core', 'g.csv', '--out', 'o', '--min-confidence'],
     lambda v: 0 <= v <= 1),
    (['import', 'pupil-cloud', 'E', '--out', 'o', '--box-frame-base'],
     lambda v: 0 <= v <= 2**31),
    (['import', 'box-tracks', 'gt', '--gaze', 'G', '--out', 'o', '--margin'],
     lambda v: 0 <= v <= 65536),
    (['demo', '--domain-id'], lambda v: 0 <= v <= 232),
    (['demo', '--eval-rate'], lambda v: v == 0 or 0.001 <= v <= 10000),
    (['bench', 'heatmap', '--seed'], lambda v: 0 <= v < 2**32),
    (['adapt', 'B', 'DS', '--out', 'n.npz', '--jobs'], lambda v: v == -1 or 1 <= v <= 1024),
    (['learning-curve', 'B', '--minutes'], lambda v: v == 0 or 0.1 <= v <= 600),
    (['learning-curve', 'B', '--out', 'c.png', '--source-minutes'], lambda v: 0.1 <= v <= 600),
    (['learning-curve', 'B', '--out', 'c.png', '--test-minutes'], lambda v: 0.1 <= v <= 600),
    (['predict', 'B', 'DS', '--out', 'p.csv', '--max-bundle-mb'],
     lambda v: round(v * 1e6) >= 1 and v <= 1e6),
)
VALUES = st.one_of(st.sampled_from(HUGE + ('2', '0.5', '1', '100', '101', '-1', '0x10')),
                   st.integers(-2**80, 2**80).map(str),
                   st.floats(allow_nan=True, allow_infinity=True).map(repr),
                   st.text(max_size=6))


@settings(max_examples=300, deadline=None, derandomize=True)
@given(option=st.sampled_from(range(len(OPTIONS))), text=VALUES)
def test_numeric_options_accept_only_their_range(option, text):
    """Parse only: an accepted value lies in the option's range; else one usage line."""
    from gaze_object_detector.cli.main import build_parser

    argv, allowed = OPTIONS[option]
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            args = build_parser().parse_args([*argv, text])
        except SystemExit as usage:
            assert usage.code == 2
            lines = err.getvalue().strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith('error: '), lines
            return
    dest = argv[-1].lstrip('-').replace('-', '_')
    value = getattr(args, dest)
    assert not isinstance(value, bool) and allowed(value), (argv, text, value)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(value=st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(),
                          lambda kids: st.lists(kids, max_size=4)
                          | st.dictionaries(st.text(max_size=8), kids, max_size=6),
                          max_leaves=20),
       keep=st.booleans())
def test_resume_takes_only_complete_result_files(tmp_path_factory, value, keep):
    """Whatever a result file holds, resume returns None (redo) or a complete result."""
    import json

    from gaze_object_detector.learning.runner import RESULT_FIELDS, valid_result

    good = {'signature': 'sig', 'mean': [0.5], 'sd': [0.1], 'metrics': ['accuracy'],
            'fold_scores': [[0.5]], 'n_windows': 10, 'n_folds': 2, 'seconds': 0.2,
            'fit_seconds': 0.1, 'preset': 'paper', 'grid': 4}
    if keep and isinstance(value, dict):   # a good file with some fields replaced
        value = {**good, **value}
    path = tmp_path_factory.mktemp('res') / 'task.json'
    path.write_text(json.dumps(value))
    result = valid_result(path, 'sig', {'grid': 4})
    if result is not None:
        assert result['signature'] == 'sig' and result['grid'] == 4
        assert all(k in result for k in RESULT_FIELDS)
        assert len(result['mean']) == len(result['metrics'])
