"""Damaged and unusual bag inputs, and failed conversions: one error line, nothing written.

Each case: exit 1 (2 for a bad option), one ``error:`` line naming the file, no traceback,
the inputs byte-identical afterwards, and no output left behind. Commands that blocked for
ever before run in a subprocess with a timeout.
"""

import hashlib
import os
from pathlib import Path
import shutil
import subprocess
import sys

from gaze_object_detector.bags import format as bag
from gaze_object_detector.cli.main import main
from gaze_object_detector.core.errors import BagError
from gaze_object_detector.data.recording import write_recording
from hypothesis import given, HealthCheck, settings, strategies as st
import pytest
from rosbags.rosbag2 import Reader
from test_bag import assert_same, make_recording

SHIPPED = Path(__file__).resolve().parents[1] / 'bags'
DOMAIN_ID = 100 + os.getpid() % 100


def digest(folder):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(Path(folder).rglob('*')) if p.is_file()}


def run(*args, timeout=90):
    env = {**os.environ, 'ROS_DOMAIN_ID': str(DOMAIN_ID),
           'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    return subprocess.run([sys.executable, '-m', 'gaze_object_detector.cli.main', *map(str, args)],
                          env=env, capture_output=True, text=True, timeout=timeout)


def assert_one_error(done, *named):
    err = done.stderr.strip().splitlines()
    assert done.returncode == 1, done.stderr
    assert 'Traceback' not in done.stderr and len(err) == 1 and err[0].startswith('error: '), err
    for text in named:
        assert text in err[0], err[0]


def both_commands(path, out):
    return (('convert', '--from', 'bag', path, '--out', out),
            ('replay', path, '--rate', '0', '--wait-for', '0', '--quiet'))


def test_a_corrupt_mcap_summary_is_one_error_naming_the_file(tmp_path):
    path = tmp_path / 'rec00'
    shutil.copytree(SHIPPED / 'rec00', path)
    mcap = path / 'rec00.mcap'
    data = bytearray(mcap.read_bytes())
    data[-200] ^= 0xff
    mcap.write_bytes(bytes(data))
    before = digest(path)
    for args in both_commands(path, tmp_path / 'ds'):
        assert_one_error(run(*args), str(path), 'rec00.mcap', 'damaged')
    assert digest(path) == before and not (tmp_path / 'ds').exists()


def _silent_flip(path):
    """Flip a byte of the mcap summary so that rosbags reads fewer messages, silently."""
    mcap = next(path.glob('*.mcap'))
    data = mcap.read_bytes()
    with Reader(path) as reader:
        expected = sum(c.msgcount for c in reader.connections)
    for back in range(250, 1500):
        damaged = bytearray(data)
        damaged[-back] ^= 0xff
        mcap.write_bytes(bytes(damaged))
        try:
            with Reader(path) as reader:
                if sum(1 for _ in reader.messages()) < expected:
                    return back
        except Exception:  # noqa: B902 - rosbags' own errors: not a silent flip
            pass
    pytest.fail('no byte flip of the summary made rosbags skip messages silently')


def test_a_summary_flip_that_hides_messages_is_named_damage_not_custom_data(tmp_path, capsys):
    path = tmp_path / 'rec00'
    shutil.copytree(SHIPPED / 'rec00', path)
    assert _silent_flip(path)
    for args in both_commands(path, tmp_path / 'ds'):
        assert main(list(map(str, args))) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and 'the bag data is damaged' in err[0], err
        assert 'custom data' not in err[0]
    assert not (tmp_path / 'ds').exists()


@pytest.mark.parametrize('name', ['rec00.mcap', 'metadata.yaml'])
def test_a_fifo_in_the_bag_is_refused_up_front(tmp_path, name):
    path = tmp_path / 'rec00'
    shutil.copytree(SHIPPED / 'rec00', path)
    (path / name).unlink()
    os.mkfifo(path / name)
    for args in both_commands(path, tmp_path / 'ds'):
        assert_one_error(run(*args, timeout=60), f'{path / name}', 'is a FIFO')
    assert not (tmp_path / 'ds').exists()


def test_a_symlink_loop_is_named_as_one(tmp_path, capsys):
    path = tmp_path / 'rec00'
    shutil.copytree(SHIPPED / 'rec00', path)
    (path / 'rec00.mcap').unlink()
    (path / 'rec00.mcap').symlink_to(path / 'rec00.mcap')
    with pytest.raises(BagError, match='is a symbolic link loop'):
        bag.read_bag_recording(path)


def test_a_failed_convert_leaves_nothing_and_the_rerun_needs_no_force(tmp_path, capsys):
    ds = tmp_path / 'ds'
    write_recording(make_recording('rec_a'), ds)
    write_recording(make_recording('rec_b', start=2**31 * 10**9), ds)   # beyond a bag's time
    before = digest(ds)
    out = tmp_path / 'bags'
    assert main(['convert', str(ds), '--out', str(out), '--quiet']) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'rec_b' in err[0], err
    assert not out.exists() and digest(ds) == before   # rec_a's complete bag is not left
    shutil.rmtree(ds / 'rec_b')
    assert main(['convert', str(ds), '--out', str(out), '--quiet']) == 0
    assert [p.name for p in out.iterdir()] == ['rec_a']


def test_a_failed_convert_from_bags_leaves_nothing(tmp_path, capsys):
    bags = tmp_path / 'bags'
    bag.write_bag(make_recording('rec_a'), bags)
    bad = bag.write_bag(make_recording('rec_b'), bags)
    (bad / 'rec_b.mcap').write_bytes(b'not an mcap file')
    dataset = tmp_path / 'ds'
    assert main(['convert', '--from', 'bag', str(bags), '--out', str(dataset)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(bad) in err[0], err
    assert not dataset.exists()   # rec_a, read and written first, is not left behind
    dataset.mkdir()
    assert main(['convert', '--from', 'bag', str(bags), '--out', str(dataset)]) == 1
    assert list(dataset.iterdir()) == []


@pytest.mark.parametrize('minutes', ['1e308', 'inf', '601'])
def test_simulate_minutes_has_a_stated_upper_bound(tmp_path, capsys, minutes):
    with pytest.raises(SystemExit) as exit_info:
        main(['simulate', '--out', str(tmp_path / 'ds'), '--minutes', minutes])
    assert exit_info.value.code == 2
    assert f"argument --minutes: '{minutes}' is not a number in [0.1, 600]" in \
        capsys.readouterr().err
    assert not (tmp_path / 'ds').exists()


@pytest.fixture(scope='module')
def small_bag(tmp_path_factory):
    folder = tmp_path_factory.mktemp('small')
    rec = make_recording('rec_s', n=600)
    path = bag.write_bag(rec, folder)
    return rec, path, (path / 'rec_s.mcap').read_bytes()


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(back=st.integers(1, 2500), mask=st.integers(1, 255))
def test_fuzz_a_flipped_summary_byte_reads_back_equal_or_is_a_bag_error(
        tmp_path_factory, small_bag, back, mask):
    """Never a foreign exception, never a silently different recording."""
    rec, path, data = small_bag
    folder = tmp_path_factory.mktemp('flip') / 'rec_s'
    shutil.copytree(path, folder)
    damaged = bytearray(data)
    damaged[-min(back, len(data))] ^= mask
    (folder / 'rec_s.mcap').write_bytes(bytes(damaged))
    try:
        got = bag.read_bag_recording(folder)
    except BagError as err:
        assert str(err).startswith(f'{folder}: ')
    else:
        assert_same(got, rec)


@pytest.mark.parametrize('key, value', [('width', 'missing'), ('width', '0'), ('width', 'NaN'),
                                        ('width', '100000'), ('height', '-5'),
                                        ('height', '"wide"')])
def test_bag_scene_size_is_read_by_one_validated_reader(tmp_path, key, value):
    """The bag's stored width/height: replay --scene-video, demo and convert name it."""
    import re

    path = bag.write_bag(make_recording(), tmp_path / 'bags')
    meta = path / 'metadata.yaml'
    text = meta.read_text()
    field = r'"width":\d+,' if key == 'width' else r'"height":\d+,'
    text = re.sub(field, '' if value == 'missing' else f'"{key}":{value},', text, count=1)
    meta.write_text(text)
    before = digest(path)
    out = tmp_path / 'out'
    for args in (('replay', path, '--scene-video', '--rate', '0', '--wait-for', '0',
                  '--quiet'),
                 ('demo', '--bag', path, '--quiet'),
                 ('convert', '--from', 'bag', path, '--out', out)):
        done = run(*args)
        assert_one_error(done, str(path), repr(key))
        assert digest(path) == before and not out.exists()
