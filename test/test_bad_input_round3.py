"""The third adversarial run's classes (issue #29), reproduced through the real entry points.

Importer time columns (D12), Ctrl-C at start-up and a second SIGINT while shutting down
(D11 and the launch fault). The output, range, bag, overlay and lifecycle classes live
beside the code they exercise: test_output_faults.py and test_fs.py (D1, D2, D14 outputs),
test_fuzz_recordings.py (D4, D14 sizes), test_bag_inputs.py (D10), test_overlay.py (D5,
D13), test_lifecycle.py (D6, D7 and the unactivated timer).
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from gaze_object_detector.data.recording import read_dataset
import pytest
from test_bad_input_classes import one_error, run, write_csv

ROOT = Path(__file__).resolve().parent.parent


def _core_export(folder: Path, world_header: list[str], world_rows: list[list[object]]
                 ) -> Path:
    write_csv(folder / 'gaze_positions.csv', ['gaze_timestamp', 'norm_pos_x', 'norm_pos_y',
                                              'confidence'],
              [[100 + k / 100, 0.5, 0.5, 0.9] for k in range(200)])
    write_csv(folder / 'world_timestamps.csv', world_header, world_rows)
    return folder


def test_d12_seconds_column_is_found_by_name_not_position(tmp_path: Path) -> None:
    """Pupil Core: pts first, the seconds column second: frames at the seconds, not pts."""
    export = _core_export(tmp_path / 'core', ['pts', '# timestamps [seconds]'],
                          [[k * 512, f'{100 + k / 30:f}'] for k in range(40)])
    rc, err = run(['import', 'pupil-core', export / 'gaze_positions.csv', '--resolution',
                   '1280', '720', '--world-timestamps', export / 'world_timestamps.csv',
                   '--out', tmp_path / 'out'])
    assert rc == 0, err
    rec = read_dataset(tmp_path / 'out')[0]
    assert abs(rec.frame_t[0] / 1e9 - 100.0) < 1e-6 and len(rec.frame_t) == 40
    assert abs((rec.frame_t[1] - rec.frame_t[0]) / 1e9 - 1 / 30) < 1e-6


@pytest.mark.parametrize('header, rows, words', [
    (['pts'], [[512], [1024]], ['no scene frame time column', "'pts'"]),
    (['# timestamps [seconds]'], [], ['no scene frames (only a header)']),
])
def test_d12_world_timestamps_without_times_or_frames(tmp_path: Path, header, rows,
                                                      words) -> None:
    """No time column to read, or a header only: one error naming the file, nothing written."""
    export = _core_export(tmp_path / 'core', header, rows)
    one_error(['import', 'pupil-core', export / 'gaze_positions.csv', '--resolution', '1280',
               '720', '--world-timestamps', export / 'world_timestamps.csv', '--out',
               tmp_path / 'out'], 'world_timestamps.csv', *words, inputs=(export,))
    assert not (tmp_path / 'out').exists()


def test_d12_pupil_cloud_header_only_world_timestamps(tmp_path: Path) -> None:
    """pupil-cloud with a header-only world_timestamps.csv is an error, not 0 frames."""
    import shutil

    export = tmp_path / 'export'
    shutil.copytree(ROOT / 'test' / 'data' / 'pupil_invisible_example', export)
    world = export / 'world_timestamps.csv'
    world.write_text(world.read_text().splitlines()[0] + '\n')
    one_error(['import', 'pupil-cloud', export, '--out', tmp_path / 'out'],
              'world_timestamps.csv', 'no scene frames', inputs=(export,))
    assert not (tmp_path / 'out').exists()


def _env() -> dict[str, str]:
    return {**os.environ, 'ROS_DOMAIN_ID': str(150 + os.getpid() % 50),
            'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'PYTHONUNBUFFERED': '1'}


def _entry(name: str, *args: str) -> subprocess.Popen[str]:
    code = ('import sys; from gaze_object_detector.cli import entry; '
            f"print('entry', flush=True); sys.exit(entry.{name}())")
    return subprocess.Popen([sys.executable, '-c', code, *args], env=_env(), text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


@pytest.mark.parametrize('name, args, code', [
    ('gaze_object_detector', ('bundle',), 130),
    ('detector', (), 0),
])
def test_d11_ctrl_c_while_starting_is_quiet(name: str, args: tuple[str, ...], code: int) -> None:
    """SIGINT at several moments of the start-up (imports, init): no traceback, the code.

    From the console script's first line on (what a generated script runs: the package's
    two-line ``__init__`` and cli/entry.py before it, which Python cannot guard), the
    moments spread over the imports of the verb and rclpy.init; whatever the process is
    doing then, the run ends without a traceback.
    """
    for delay in (0.0, 0.05, 0.15, 0.3, 0.6):
        proc = _entry(name, *args)
        assert proc.stdout.readline() == 'entry\n'
        time.sleep(delay)   # not an assertion: where in the start-up the signal lands
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        assert 'Traceback' not in err and 'KeyboardInterrupt' not in err, (delay, err)
        # 0: the command had finished; -SIGINT: the signal came while the interpreter was
        # exiting (Python gives SIGINT back to the system then): no traceback either way.
        assert proc.returncode in (code, 0, -signal.SIGINT), (delay, proc.returncode, err)


@pytest.mark.parametrize('name, args, ready', [
    ('detector', (), 'model '),
    ('pupil_core_bridge', (), 'Pupil Core unavailable'),   # no tracker: it retries, spinning
    ('scene_overlay', ('--ros-args', '--log-level', 'debug'), 'Initializing wait set'),
])
def test_second_sigint_while_shutting_down_is_ignored(name: str, args: tuple[str, ...],
                                                      ready: str) -> None:
    """Two SIGINTs 2 ms apart (a terminal's Ctrl-C and launch's): no traceback, exit 0."""
    for _ in range(3):
        proc = _entry(name, *args)
        assert proc.stdout.readline() == 'entry\n'
        seen = ''
        deadline = time.monotonic() + 60
        while ready not in seen and proc.poll() is None:
            assert time.monotonic() < deadline, seen
            seen += proc.stderr.readline()
        proc.send_signal(signal.SIGINT)
        time.sleep(0.002)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 0, seen + err
        assert 'Traceback' not in seen + err and 'KeyboardInterrupt' not in err, err


def _group_alive(pgid: int) -> list[str]:
    """Return the processes of the process group ``pgid`` that are still running (not zombies)."""
    alive = []
    for stat_file in Path('/proc').glob('[0-9]*/stat'):
        try:
            fields = stat_file.read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != 'Z':
            alive.append(stat_file.parent.name)
    return alive


def test_d11_ctrl_c_in_jobs_2_is_quiet_and_leaves_no_worker(tmp_path: Path) -> None:
    """Ctrl-C to the whole group (as a terminal sends it) while --jobs 2 workers compute."""
    assert run(['simulate', '--out', tmp_path / 'ds', '--recordings', '2', '--minutes', '0.5',
                '--subjects', '1'])[0] == 0
    proc = subprocess.Popen(
        [sys.executable, '-m', 'gaze_object_detector.cli.main', 'evaluate',
         str(tmp_path / 'ds'), '--methods', 'clf:knn', 'clf:tree', '--windows', '100', '200',
         '--grids', '5', '10', '20', '--dims', '2', '3', '--cv', '2', '--group-by', 'none',
         '--jobs', '2', '--out', str(tmp_path / 'ev'), '--no-progress'],
        env=_env(), text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        start_new_session=True)
    deadline = time.monotonic() + 120
    while len(_group_alive(proc.pid)) < 2:   # the parent and a worker (maybe starting)
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert 'Traceback' not in err and err.strip().splitlines()[-1] == 'interrupted', err
    deadline = time.monotonic() + 30
    while _group_alive(proc.pid):
        assert time.monotonic() < deadline, _group_alive(proc.pid)
        time.sleep(0.1)


def test_d14_checksum_that_is_a_fifo_is_not_called_missing(tmp_path: Path) -> None:
    """A FIFO as BUNDLE.sha256: named as not a regular file (reading it would block)."""
    import shutil

    from gaze_object_detector.resources import default_bundle_path

    bundle = tmp_path / 'b.npz'
    shutil.copy(default_bundle_path(2), bundle)
    os.mkfifo(tmp_path / 'b.npz.sha256')
    line = one_error(['bundle', bundle], 'b.npz.sha256', 'not a regular file',
                     inputs=(bundle,))
    assert 'missing' not in line


def test_d14_probe_of_a_window_longer_than_the_probe_says_so(tmp_path: Path) -> None:
    """The probe with T=1000 (5 s > the 3 s probe): 'n/a' and why; no warning, no nan."""
    from gaze_object_detector.core.bundle import save_bundle
    from gaze_object_detector.core.heatmap import FeatureConfig
    from gaze_object_detector.data.simulate.dataset import simulate_recordings
    from gaze_object_detector.learning.training import fit_bundle

    recordings = simulate_recordings(n=2, minutes=0.5, subjects=1, seed=5)
    path = save_bundle(fit_bundle(recordings, FeatureConfig(dims=2, grid=5, window=1000)),
                       tmp_path / 'long.npz')
    proc = subprocess.run([sys.executable, '-m', 'gaze_object_detector.cli.main', 'bundle',
                           str(path), '--probe'], env=_env(), capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert 'Warning' not in proc.stderr and 'warning' not in proc.stderr, proc.stderr
    assert 'nan' not in proc.stdout and 'longer than the probe' in proc.stdout, proc.stdout


@pytest.mark.parametrize('override', ['reliability:=sometimes', 'depth:=-5', 'history:=x'])
def test_d7_malformed_qos_override_is_one_fatal_line(override: str) -> None:
    """A standard QoS override rclpy rejects: one [FATAL] line naming it, exit 1, no noise."""
    proc = _entry('detector', '--ros-args', '-p', f'qos_overrides./gaze.subscription.{override}')
    assert proc.stdout.readline() == 'entry\n'
    out, err = proc.communicate(timeout=60)
    lines = [line for line in err.splitlines() if line.strip() and 'vision_msgs' not in line]
    assert proc.returncode == 1, err
    assert len(lines) == 1 and '[FATAL]' in lines[0], err
    assert f'qos_overrides./gaze.subscription.{override}' in lines[0]
