"""The ROS conventions an integrator expects of the detector and the bridges.

Over real DDS (private contexts, loopback) where a node is involved: the private
``~/enable`` service, ``gaze_heatmap`` only while enabled, the gaze QoS through rclpy's
standard overrides (gaze and outputs), ``detections`` the default output (vision_msgs a
dependency), missing samples judged at
the tracker's nominal rate on the shipped sample bag; and from the sources: every imported
ROS package declared in package.xml, the Neon bridge's install hint naming an installed
command, and the robot install order in docs/robot.md.
"""

from __future__ import annotations

import ast
import os
from pathlib import Path
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

from gaze_object_detector.bags.format import read_bag_recording
from gaze_object_detector.core.errors import GazeDetectorError
from gaze_object_detector.resources import default_bundle_path, default_sample_bags
from gaze_object_detector.ros import conversions
from gaze_object_detector.ros.detector_node import GazeObjectDetector
from gaze_object_detector.ros.diagnostics import Timeline
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import ReliabilityPolicy

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / 'gaze_object_detector'
#: Python packages of ROS 2 that the package may import (the others are found by suffix).
ROS_PYTHON = {'rclpy', 'launch', 'launch_ros', 'ament_index_python'}


def test_enable_service_is_private_so_two_detectors_share_a_namespace(harness) -> None:
    """``~/enable``: <ns>/<node>/enable, so two detectors in one namespace do not collide."""
    h = harness(model_path=str(default_bundle_path()))
    other = GazeObjectDetector(context=h.context, namespace=h.namespace,
                               cli_args=['--ros-args', '-r', '__node:=second_detector'])
    try:
        h.executor.add_node(other)
        want = {f'{h.namespace}/gaze_object_detector/enable',
                f'{h.namespace}/second_detector/enable'}
        h.spin_until(lambda: want <= {name for name, _ in
                                      h.io.get_service_names_and_types()})
        assert f'{h.namespace}/enable' not in dict(h.io.get_service_names_and_types())
    finally:
        h.executor.remove_node(other)
        other.destroy_node()


def test_detections_is_the_primary_output(harness) -> None:
    """With default parameters only ``detections``; without vision_msgs, one clear error.

    vision_msgs is a dependency of the package: the default outputs are the same on every
    machine; where it is missing the node starts only with ``publish_legacy`` on.
    """
    if not conversions.VISION_MSGS:
        with pytest.raises(GazeDetectorError, match='vision_msgs is not installed.*'
                           'publish_legacy:=true'):
            harness(model_path=str(default_bundle_path()), publish_legacy=None)
        return
    h = harness(model_path=str(default_bundle_path()), publish_legacy=None)
    assert h.detector.publish_legacy is False
    legacy = ('object_detected', 'object_score', 'object_bbox', 'object_bbox_stamped')
    h.spin_until(lambda: h.io.count_publishers(f'{h.namespace}/detections') == 1)
    counts = {topic: h.io.count_publishers(f'{h.namespace}/{topic}')
              for topic in ('detections', *legacy)}
    assert counts == {'detections': 1, **dict.fromkeys(legacy, 0)}


def test_gaze_heatmap_exists_only_while_enabled(harness) -> None:
    h = harness(model_path=str(default_bundle_path()))
    topic = f'{h.namespace}/gaze_heatmap'
    assert h.io.count_publishers(topic) == 0
    assert h.set_parameters(publish_heatmap=True)[0].successful
    h.spin_until(lambda: h.io.count_publishers(topic) == 1)
    assert h.set_parameters(publish_heatmap=False)[0].successful
    h.spin_until(lambda: h.io.count_publishers(topic) == 0)


def test_qos_follows_the_standard_overrides(harness) -> None:
    """Gaze and outputs: rclpy's ``qos_overrides`` (no parameters of the node's own)."""
    bundle = str(default_bundle_path())

    def gaze_qos(h) -> tuple:
        qos = h.detector._gaze_sub.qos_profile
        return qos.reliability, qos.depth

    bare = harness(model_path=bundle, gaze_qos=None)
    assert gaze_qos(bare) == (ReliabilityPolicy.BEST_EFFORT, 10)   # sensor data, depth 10
    assert not any(bare.detector.has_parameter(n) for n in ('reliable', 'qos_depth'))
    standard = harness(model_path=bundle, gaze_qos={'reliability': 'reliable', 'depth': 77})
    assert gaze_qos(standard) == (ReliabilityPolicy.RELIABLE, 77)
    name = f'qos_overrides.{standard.namespace}/gaze.subscription.reliability'
    assert standard.detector.get_parameter(name).value == 'reliable'
    # The outputs: reliable, depth 10 unless overridden (the harness makes them 5000 deep).
    score = f'qos_overrides.{bare.namespace}/object_score.publisher.depth'
    assert bare.detector.get_parameter(score).value == 5000
    pub = next(p for p in bare.detector.publishers if p.topic_name.endswith('/object_score'))
    assert pub.qos_profile.depth == 5000
    assert pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE
    # A malformed output override: one error naming it and what is allowed.
    bad = 'qos_overrides./object_score.publisher.reliability'
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=(os.getpid() * 7 + 97) % 90 + 1)
    try:
        with pytest.raises(GazeDetectorError, match=f'bad QoS override of object_score: '
                           f'{bad}:=sometimes \\(reliable, best_effort or system_default'):
            GazeObjectDetector(context=context, parameter_overrides=[
                Parameter('model_path', value=bundle), Parameter('publish_legacy', value=True),
                Parameter(bad, value='sometimes')])
    finally:
        rclpy.try_shutdown(context=context)


def test_missing_samples_are_judged_at_the_nominal_rate() -> None:
    """The sample bag's 4-4-4-8 ms spacing (Pupil Invisible's) is no missing sample."""
    bag = next(p for p in sorted(default_sample_bags().iterdir()) if p.is_dir())
    t = read_bag_recording(bag).gaze_t.astype(np.int64)
    steps = np.diff(t)
    assert set(np.unique(steps // 1_000_000).tolist()) >= {4, 8}   # uneven, as the tracker
    per_step = int(np.sum(np.round(steps[2 * steps > 3 * 5_000_000] / 5e6) - 1))
    assert per_step > 0.2 * len(t)   # what counting each 8 ms step as a gap reported
    timeline = Timeline(200.0)
    for ti in t.tolist():
        timeline.add(ti, 10**9)
    assert timeline.missing == 0
    # A real gap of 45 ms (9 samples) after that pattern is 9 missing samples.
    gap = t[-1] + 50_000_000 + 5_000_000 * np.arange(4, dtype=np.int64)
    for ti in gap.tolist():
        timeline.add(ti, 10**9)
    assert timeline.missing == 9


def imported_top_level(paths: list[Path]) -> dict[str, Path]:
    """{top-level module: first file importing it} of the given Python sources."""
    found: dict[str, Path] = {}
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                found.setdefault(name.split('.')[0], path)
    return found


def is_ros_package(name: str) -> bool:
    return name in ROS_PYTHON or re.fullmatch(r'[a-z0-9_]+_(msgs|srvs|interfaces)', name) \
        is not None


def test_every_imported_ros_package_is_declared_in_package_xml() -> None:
    """Every ROS import is in package.xml (rosdep installs what it names)."""
    sources = sorted(PKG.rglob('*.py')) + sorted((ROOT / 'launch').glob('*.py'))
    imported = {name: path for name, path in imported_top_level(sources).items()
                if is_ros_package(name)}
    assert {'rclpy', 'rcl_interfaces', 'geometry_msgs', 'launch_ros'} <= set(imported)
    root = ET.parse(ROOT / 'package.xml').getroot()
    declared = {e.text.strip() for e in root if e.tag in ('depend', 'exec_depend')}
    missing = {name: str(path.relative_to(ROOT)) for name, path in imported.items()
               if name not in declared}
    assert not missing, f'imported but not in package.xml: {missing}'
    # The managed node's rclpy.lifecycle needs lifecycle_msgs.
    assert 'lifecycle_msgs' in declared


def test_neon_hint_names_an_installed_command(tmp_path: Path) -> None:
    """Without its client library the Neon bridge's one [FATAL] line says what to run.

    The command is pip with the version pinned in requirements-neon.txt, which setup.py
    installs into share/ (the source tree's scripts/ are not installed).
    """
    pin = next(line.strip() for line in (ROOT / 'requirements-neon.txt').read_text()
               .splitlines() if line.startswith('pupil-labs-realtime-api=='))
    setup = (ROOT / 'setup.py').read_text()
    assert "glob('requirements*.txt')" in setup
    block = ('import importlib.abc, runpy, sys\n'
             'class Block(importlib.abc.MetaPathFinder):\n'
             '    def find_spec(self, name, path=None, target=None):\n'
             "        if name.split('.')[0] == 'pupil_labs':\n"
             "            raise ImportError('not installed: ' + name)\n"
             'sys.meta_path.insert(0, Block())\n'
             "sys.argv = ['neon_bridge', '--ros-args', '-p', 'address:=127.0.0.1']\n"
             "runpy.run_module('gaze_object_detector.ros.bridges.neon', run_name='__main__')\n")
    env = dict(os.environ, ROS_DOMAIN_ID=str(os.getpid() % 80 + 101))
    run = subprocess.run([sys.executable, '-c', block], env=env, capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 1, run.stderr
    fatal = [line for line in run.stderr.splitlines() if '[FATAL]' in line]
    assert len(fatal) == 1, run.stderr
    assert f"python3 -m pip install '{pin}'" in fatal[0]
    assert 'scripts/' not in fatal[0] and 'Traceback' not in run.stderr


def robot_commands() -> list[str]:
    """Return the shell lines of docs/robot.md's install block (its first bash block)."""
    text = (ROOT / 'docs' / 'robot.md').read_text()
    block = re.search(r'```bash\n(.*?)```', text, re.S)
    assert block, 'docs/robot.md has no bash block'
    lines = [line.split('#')[0].strip() for line in block.group(1).splitlines()]
    return [line for line in lines if line]


def test_robot_install_order_works_on_ubuntu_24_04() -> None:
    """The pinned pip packages come first, then rosdep skips exactly the pip keys.

    Stock rosdep on Ubuntu 24.04 fails on pip keys ("externally-managed-environment"), so
    every ``*-pip`` key of package.xml is installed by pip first, at the pin of
    requirements.txt, and skipped in the rosdep line; pip is told it may install beside
    the system packages (PEP 668).
    """
    lines = robot_commands()
    root = ET.parse(ROOT / 'package.xml').getroot()
    pip_keys = {e.text.strip() for e in root if e.tag in ('depend', 'exec_depend')
                and e.text.strip().endswith('-pip')}
    assert pip_keys == {'python3-rosbags-pip'}
    rosdep = next(i for i, line in enumerate(lines) if line.startswith('rosdep install'))
    skipped = set(re.search(r'--skip-keys[= ]"?([^"]+)"?', lines[rosdep]).group(1).split())
    assert skipped == pip_keys, lines[rosdep]
    pins = {line.split('==')[0] for line in (ROOT / 'requirements.txt').read_text()
            .splitlines() if '==' in line and not line.startswith('#')}
    for key in pip_keys:
        name = key[len('python3-'):-len('-pip')]
        assert name in pins
        pip = next(i for i, line in enumerate(lines) if 'pip install' in line and name in line)
        assert pip < rosdep, 'the pip line must come before rosdep'
        assert 'requirements.txt' in lines[pip], 'the pin comes from requirements.txt'
        assert '--break-system-packages' in lines[pip]
    build = next(i for i, line in enumerate(lines) if line.startswith('colcon build'))
    assert rosdep < build
