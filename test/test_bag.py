"""Tests of the bag converter (round trips through real bag files) and of replay over DDS."""

import math
import os
from pathlib import Path
import re
import threading
import time
import zlib

from gaze_object_detector.bags import format as bag
from gaze_object_detector.cli.main import main
from gaze_object_detector.core.errors import BagError
from gaze_object_detector.data.compare import recording_differences
from gaze_object_detector.data.importers.pupil_cloud import import_pupil_cloud
from gaze_object_detector.data.recording import (read_boxes_csv, read_gaze_csv, read_recording,
                                                 Recording, write_recording)
from gaze_object_detector.ros import bag_player
import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from ruamel.yaml import YAML

REAL = Path(__file__).resolve().parent / 'data' / 'pupil_invisible_example'
DOMAIN_ID = 100 + os.getpid() % 100


def make_recording(rid='rec_a', n=400, start=1_600_000_000_000_000_000, exact=True):
    """Make a recording with invalid samples, unknown depth and labelled boxes."""
    rng = np.random.default_rng(zlib.crc32(rid.encode()))
    t = start + np.cumsum(rng.integers(3_000_000, 8_000_000, n)).astype(np.int64)
    xyz = np.column_stack([rng.uniform(0, 1088, n), rng.uniform(0, 1080, n),
                           rng.uniform(0.3, 9, n)])
    xyz[5:12] = np.nan
    xyz[40:45, 2] = np.nan
    frames = t[0] + np.arange(0, int(t[-1] - t[0]), 33_333_333, dtype=np.int64)
    box_t = frames[3:9]
    boxes = np.array([[10 + i, 20.5, 300.25 + i, 400.0] for i in range(6)])
    if not exact:  # float64 values a float32 Point32 would round
        boxes = boxes + 0.1
    labels = ('cup', 'cup', 'door', 'door', 'door', 'fire extinguisher')
    return Recording(rid, 1088, 1080, 'subj 1', t, xyz, frames, box_t, boxes, labels,
                     meta={'source': 'test', 'nested': {'a': [1, 2]}})


def assert_same(a, b):
    assert (a.recording_id, a.width, a.height, a.subject) == \
        (b.recording_id, b.width, b.height, b.subject)
    for name in ('gaze_t', 'frame_t', 'box_t'):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_array_equal(a.gaze_xyz, b.gaze_xyz)  # NaN equals NaN here
    np.testing.assert_array_equal(a.boxes, b.boxes)
    assert a.box_labels == b.box_labels
    assert a.meta == b.meta


def raw_topics(path):
    """Read a bag with rosbags only: {topic: [(bag time, message)]}."""
    store = bag.typestore()
    out = {}
    with Reader(path) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, store.deserialize_cdr(raw, conn.msgtype)))
    return out


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
@pytest.mark.parametrize('exact', [True, False])
def test_round_trip_finds_every_csv_row(tmp_path, storage, exact):
    recs = [make_recording('rec_a', exact=exact), make_recording('rec_b', n=300)]
    for rec in recs:
        write_recording(rec, tmp_path / 'ds')
    paths = bag.convert_dataset(tmp_path / 'ds', tmp_path / 'bags', storage=storage,
                                progress=False)
    assert [p.name for p in paths] == ['rec_a', 'rec_b']
    assert sorted(p.name for p in (tmp_path / 'bags').iterdir()) == ['rec_a', 'rec_b']
    folder = tmp_path / 'ds' / 'rec_a'
    gaze_t, gaze_xyz = read_gaze_csv(folder / 'gaze.csv')
    box_t, boxes, _ = read_boxes_csv(folder / 'boxes.csv')
    topics = raw_topics(paths[0])
    gaze = topics['/gaze']
    assert [t for t, _ in gaze] == gaze_t.tolist()
    assert [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in gaze] == \
        gaze_t.tolist()
    assert {m.header.frame_id for _, m in gaze} == {'scene_camera'}
    np.testing.assert_array_equal(
        np.array([(m.point.x, m.point.y, m.point.z) for _, m in gaze]), gaze_xyz)
    assert np.isnan(gaze_xyz[5:12]).all() and np.isnan(gaze_xyz[40:45, 2]).all()
    detected = topics['/gaze_object/ground_truth/detected']
    assert [t for t, _ in detected] == recs[0].frame_t.tolist()
    assert [m.data for _, m in detected] == np.isin(recs[0].frame_t, box_t).tolist()
    polygons = topics['/gaze_object/ground_truth/bbox']
    assert [t for t, _ in polygons] == box_t.tolist()
    corners = np.array([[(p.x, p.y) for p in m.polygon.points] for _, m in polygons])
    np.testing.assert_array_equal(corners[:, 0], boxes[:, :2].astype(np.float32))
    np.testing.assert_array_equal(corners[:, 2], boxes[:, 2:].astype(np.float32))
    # bag -> Recording (bulk decoder) and bag -> native layout are exact, float64 boxes too.
    assert_same(bag.read_bag_recording(paths[0]), read_recording(folder))
    assert main(['convert', str(tmp_path / 'bags'), '--from', 'bag', '--out',
                 str(tmp_path / 'back')]) == 0
    for rec in recs:
        assert_same(read_recording(tmp_path / 'back' / rec.recording_id), rec)


def test_metadata_is_what_jazzy_writes(tmp_path):
    path = bag.write_bag(make_recording(), tmp_path)
    info = YAML(typ='safe').load((path / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['rec_a.mcap'] and (path / 'rec_a.mcap').is_file()
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert set(topics) == {'/gaze', '/gaze_object/ground_truth/detected',
                           '/gaze_object/ground_truth/bbox'}
    gaze = topics['/gaze']
    assert gaze['message_count'] == 400
    assert gaze['topic_metadata']['type'] == 'geometry_msgs/msg/PointStamped'
    assert gaze['topic_metadata']['type_description_hash'].startswith('RIHS01_')
    qos = gaze['topic_metadata']['offered_qos_profiles']
    assert qos[0]['reliability'] == 'reliable' and qos[0]['history'] == 'keep_last'
    assert qos[0]['deadline'] == {'sec': 9223372036, 'nsec': 854775807}
    assert bag.CUSTOM_KEY in info['custom_data']


def test_bulk_gaze_decoder_equals_typestore(tmp_path):
    rec = make_recording(n=100)
    store = bag.typestore()
    with Reader(bag.write_bag(rec, tmp_path)) as reader:
        raws = [raw for conn, _, raw in reader.messages() if conn.topic == '/gaze']
    t, xyz = bag._decode_gaze(raws, tmp_path)
    msgs = [store.deserialize_cdr(r, 'geometry_msgs/msg/PointStamped') for r in raws]
    assert t.tolist() == [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in msgs]
    assert t.tolist() == [bag.header_stamp_ns(r) for r in raws]
    np.testing.assert_array_equal(xyz, [(m.point.x, m.point.y, m.point.z) for m in msgs])
    # Another frame_id takes the general path and gives the same values.
    other = [store.serialize_cdr(type(m)(type(m.header)(m.header.stamp, 'other'), m.point),
                                 'geometry_msgs/msg/PointStamped') for m in msgs]
    t2, xyz2 = bag._decode_gaze([bytes(o) for o in other], tmp_path)
    np.testing.assert_array_equal(t2, t)
    np.testing.assert_array_equal(xyz2, xyz)


def test_refuses_to_overwrite_unless_forced(tmp_path, capsys):
    write_recording(make_recording(), tmp_path / 'ds')
    args = ['convert', str(tmp_path / 'ds'), '--out', str(tmp_path / 'bags'), '--quiet']
    assert main(args) == 0
    before = (tmp_path / 'bags' / 'rec_a' / 'metadata.yaml').stat().st_mtime_ns
    capsys.readouterr()
    assert main(args) == 1
    assert 'already exists' in capsys.readouterr().err
    assert (tmp_path / 'bags' / 'rec_a' / 'metadata.yaml').stat().st_mtime_ns == before
    with pytest.raises(BagError, match='already exists'):
        bag.write_bag(make_recording(), tmp_path / 'bags')
    assert main([*args, '--force', '--storage', 'sqlite3']) == 0
    assert sorted(p.name for p in (tmp_path / 'bags').iterdir()) == ['rec_a']
    assert (tmp_path / 'bags' / 'rec_a' / 'rec_a.db3').is_file()


def test_interrupted_conversion_leaves_nothing_and_reruns_without_force(tmp_path):
    """All or nothing: rec_a was complete when rec_b failed, and it is not left behind."""
    recs = [make_recording('rec_a'), make_recording('rec_b', n=6000)]
    calls = []

    def interrupt(rid, n):
        calls.append((rid, n))
        if rid == 'rec_b':
            raise KeyboardInterrupt

    out = tmp_path / 'out'
    with pytest.raises(KeyboardInterrupt):
        bag.convert_recordings(recs, out, progress=False, on_progress=interrupt)
    assert calls[-1] == ('rec_b', 5000)  # interrupted after 5000 of rec_b's messages
    assert not out.exists()   # no rec_a, no rec_b, no temporary, no folder made for them

    def generator():
        yield make_recording('rec_c')
        raise KeyboardInterrupt

    out.mkdir()
    with pytest.raises(KeyboardInterrupt):
        bag.convert_recordings(generator(), out, progress=False)
    assert list(out.iterdir()) == []
    assert bag.convert_recordings(recs, out, progress=False) == [out / 'rec_a', out / 'rec_b']
    assert_same(bag.read_bag_recording(out / 'rec_a'), recs[0])


def test_bad_input_is_a_clear_error(tmp_path):
    with pytest.raises(BagError, match='outside'):
        bag.write_bag(make_recording(start=-10**10), tmp_path)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(BagError, match="storage 'rosbag1'"):
        bag.write_bag(make_recording(), tmp_path, storage='rosbag1')
    with pytest.raises(BagError, match='no metadata.yaml'):
        bag.read_bag_recording(tmp_path)
    path = bag.write_bag(make_recording(), tmp_path)
    with pytest.raises(BagError, match=r"no topic\(s\) \['/nope'\]"):
        bag_player.BagPlayer(path, node=None, topics=['/nope'])
    with pytest.raises(BagError, match='rate must be > 0'):
        bag_player.BagPlayer(path, node=None, rate=-1.0)


def test_pupil_cloud_export_converts(tmp_path):
    if not REAL.is_dir():
        pytest.skip('the real Pupil Invisible export is not available')
    assert main(['convert', '--from', 'pupil-cloud', str(REAL), '--out', str(tmp_path),
                 '--quiet']) == 0
    rec = import_pupil_cloud(REAL)
    assert_same(bag.read_bag_recording(tmp_path / rec.recording_id), rec)


# ---------------------------------------------------------------------------- replay


class Listener:
    """A real subscriber node in its own context, spinning in a thread."""

    def __init__(self, domain_id):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from geometry_msgs.msg import PointStamped, PolygonStamped
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Bool

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('listener', context=self.context)
        self.got = {}
        qos = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
        for topic, cls in (('/gaze', PointStamped), ('/clock', Clock),
                           ('/gaze_object/ground_truth/detected', Bool),
                           ('/gaze_object/ground_truth/bbox', PolygonStamped)):
            self.got[topic] = []
            self.node.create_subscription(cls, topic, self.got[topic].append, qos)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def wait_matched(self, topics, timeout=10.0):
        """Wait until this side has discovered a publisher on each topic too."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(self.node.count_publishers(t) >= 1 for t in topics):
                return True
            time.sleep(0.01)
        return False

    def wait_for(self, counts, timeout=20.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(len(self.got[t]) >= n for t, n in counts.items()):
                return True
            time.sleep(0.02)
        return False

    def close(self):
        import rclpy

        self.executor.shutdown()
        self.thread.join()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def publisher_node():
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    node = rclpy.create_node('player', context=context)
    yield node
    node.destroy_node()
    rclpy.shutdown(context=context)


def stamp(msg):
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


def test_replay_delivers_every_message_in_order_with_clock(tmp_path, publisher_node):
    rec = make_recording(n=300)
    path = bag.write_bag(rec, tmp_path)
    listener = Listener(DOMAIN_ID)
    try:
        with bag_player.BagPlayer(path, publisher_node, rate=4.0, clock=True) as player:
            assert player.wait_for_subscribers(1, 10.0)
            assert listener.wait_matched(player.publishers)
            published = []
            stats = player.play(on_publish=lambda topic, t, raw, wall: published.append(t))
        counts = {'/gaze': 300, '/gaze_object/ground_truth/detected': len(rec.frame_t),
                  '/gaze_object/ground_truth/bbox': 6}
        times = np.sort(np.concatenate([rec.gaze_t, rec.frame_t, rec.box_t]))
        assert listener.wait_for({**counts, '/clock': len(np.unique(times))})
        got = listener.got
        assert stats.messages == len(times) and stats.per_topic == counts
        assert not stats.interrupted and stats.loops == 1
        assert published == times.tolist()
        assert [stamp(m) for m in got['/gaze']] == rec.gaze_t.tolist()
        np.testing.assert_array_equal([(m.point.x, m.point.y, m.point.z) for m in got['/gaze']],
                                      rec.gaze_xyz)
        assert [m.data for m in got['/gaze_object/ground_truth/detected']] == \
            rec.frame_has_box().tolist()
        assert [stamp(m) for m in got['/gaze_object/ground_truth/bbox']] == rec.box_t.tolist()
        clock = [m.clock.sec * 10**9 + m.clock.nanosec for m in got['/clock']]
        assert clock == np.unique(times).tolist()
        assert stats.clock_messages == len(clock)
        # The rate was applied: the pass was scheduled over the bag's span / 4 and took at
        # least that (a lower bound only: a loaded machine makes replay slower, never faster).
        assert stats.pacing.scheduled_s == pytest.approx((times[-1] - times[0]) / 4e9)
        assert stats.pacing.taken_s >= stats.pacing.scheduled_s
    finally:
        listener.close()


def test_replay_start_and_topics_as_fast_as_possible(tmp_path, publisher_node):
    rec = make_recording(n=300)
    path = bag.write_bag(rec, tmp_path)
    listener = Listener(DOMAIN_ID)
    try:
        start_s = 0.5
        with bag_player.BagPlayer(path, publisher_node, topics=['/gaze'], rate=math.inf,
                                  start_s=start_s) as player:
            assert set(player.publishers) == {'/gaze'}
            assert player.wait_for_subscribers(1, 10.0)
            assert listener.wait_matched(['/gaze'])
            stats = player.play()
        first = rec.gaze_t[0] + int(start_s * 1e9)
        expected = rec.gaze_t[rec.gaze_t >= first].tolist()
        assert stats.messages == len(expected) < 300
        assert listener.wait_for({'/gaze': len(expected)})
        assert [stamp(m) for m in listener.got['/gaze']] == expected
        assert listener.got['/clock'] == [] and listener.got[
            '/gaze_object/ground_truth/detected'] == []
    finally:
        listener.close()


def test_replay_command_exit_codes(tmp_path, capsys):
    path = bag.write_bag(make_recording(n=100), tmp_path)
    assert main(['replay', str(path), '--rate', '0', '--wait-for', '0', '--quiet']) == 0
    assert main(['replay', str(tmp_path / 'missing'), '--quiet']) == 1
    assert 'no metadata.yaml' in capsys.readouterr().err


def test_replay_command_exits_cleanly_on_ctrl_c(tmp_path):
    import signal
    import subprocess
    import sys

    path = bag.write_bag(make_recording(n=100), tmp_path)
    env = {**os.environ, 'ROS_DOMAIN_ID': str(DOMAIN_ID),
           'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    proc = subprocess.Popen(
        [sys.executable, '-c', 'from gaze_object_detector.cli.ros import replay_main; '
         'replay_main()', str(path), '--loop', '--wait-for', '0'],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 30
        line = ''
        while 'replay' not in line and time.monotonic() < deadline:
            line = proc.stderr.read(6)  # the progress line appears once publishing runs
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert 'Traceback' not in err and 'interrupted' in err


def test_shipped_sample_bags_are_what_the_readme_command_makes(tmp_path):
    shipped = Path(__file__).resolve().parents[1] / 'bags'
    command = '--recordings 2 --minutes 1 --seed 2026 --camera neon'
    assert command in (shipped / 'README.md').read_text()
    assert main(['simulate', '--out', str(tmp_path / 'ds'), *command.split()]) == 0
    assert main(['convert', str(tmp_path / 'ds'), '--out', str(tmp_path / 'bags'),
                 '--storage', 'mcap', '--quiet']) == 0
    assert [p.name for p in bag.find_bags(shipped)] == ['rec00', 'rec01']
    # A fresh run equals the shipped bags within data.compare's tolerances, not by bits:
    # the simulator's depth depends on the CPU's BLAS and vector-math kernels in its last bits.
    for name in ('rec00', 'rec01'):
        problems = recording_differences(bag.read_bag_recording(shipped / name),
                                         bag.read_bag_recording(tmp_path / 'bags' / name))
        assert not problems, problems
    size = sum(f.stat().st_size for f in shipped.rglob('*') if f.is_file())
    assert size < 5e6


def _replay_process(path, *args):
    import subprocess
    import sys

    env = {**os.environ, 'ROS_DOMAIN_ID': str(DOMAIN_ID),
           'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    return subprocess.Popen(
        [sys.executable, '-c', 'from gaze_object_detector.cli.ros import replay_main; '
         'replay_main()', str(path), *args],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_replay_waits_for_a_late_subscriber_on_the_gaze_topic(tmp_path):
    """The listener starts after the replay process: every gaze message still arrives."""
    rec = make_recording(n=300)
    path = bag.write_bag(rec, tmp_path)
    proc = _replay_process(path, '--rate', '0', '--quiet', '--wait-timeout', '60')
    listener = None
    try:
        line = proc.stderr.readline()   # printed before waiting: the replay is running
        assert 'waiting up to 60 s for 1 subscriber(s) on /gaze' in line, line
        listener = Listener(DOMAIN_ID)
        out, err = proc.communicate(timeout=90)
        assert proc.returncode == 0, err
        assert listener.wait_for({'/gaze': 300})
        assert [stamp(m) for m in listener.got['/gaze']] == rec.gaze_t.tolist()
        assert 'warning' not in err
        assert f'/gaze 300, /gaze_object/ground_truth/bbox 6, /gaze_object/ground_truth/' \
               f'detected {len(rec.frame_t)}' in out
    finally:
        proc.kill()
        if listener is not None:
            listener.close()


def test_replay_warns_loudly_when_no_subscriber_comes(tmp_path):
    path = bag.write_bag(make_recording(n=50), tmp_path)
    proc = _replay_process(path, '--rate', '0', '--quiet', '--wait-timeout', '0.2')
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert 'warning: replay: no 1 subscriber(s) on /gaze after 0.2 s' in err
    assert out.splitlines()[-1].startswith('replay: ') and ': /gaze 50, ' in out
    proc = _replay_process(path, '--rate', '0', '--quiet', '--delay', '0')   # deprecated
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0 and '--delay is deprecated' in err and 'waiting' not in err


@pytest.mark.parametrize('args,named', [(['--start', 'inf'], "'inf' is outside"),
                                        (['--rate', '1e-300'], "'1e-300' is outside"),
                                        (['--rate', 'nan'], "'nan' is outside"),
                                        (['--wait-for', '-1'], 'integer >= 0')])
def test_replay_options_outside_their_range_are_one_error(tmp_path, capsys, args, named):
    path = bag.write_bag(make_recording(n=100), tmp_path)
    with pytest.raises(SystemExit) as exit_info:
        main(['replay', str(path), '--quiet', *args])
    assert exit_info.value.code == 2 and named in capsys.readouterr().err
    with pytest.raises(BagError, match='replay'):
        bag_player.BagPlayer(path, node=None, rate=1e-300, start_s=math.inf)


def _corrupt_mid_file(path):
    """Overwrite 16 bytes in the bag file until reading fails after some messages."""
    name = next(p for p in path.iterdir() if p.suffix == '.mcap')
    data = name.read_bytes()
    for frac in range(50, 95):
        damaged = bytearray(data)
        at = len(data) * frac // 100
        damaged[at:at + 16] = b'\xff' * 16
        name.write_bytes(bytes(damaged))
        read = 0
        try:
            with Reader(path) as reader:
                for _ in reader.messages():
                    read += 1
        except Exception:  # noqa: B902 - rosbags' own (ReaderError, OverflowError, ...)
            if read > 0:
                return read
    pytest.fail('no 16-byte damage made the mcap fail partway')


def test_corrupt_bag_is_one_error_line_naming_it_in_replay_and_convert(tmp_path, capsys):
    path = bag.write_bag(make_recording(n=20000), tmp_path / 'bags')
    assert _corrupt_mid_file(path) > 0
    for args in (['replay', str(path), '--rate', '0', '--wait-for', '0', '--quiet'],
                 ['convert', '--from', 'bag', str(path), '--out', str(tmp_path / 'ds')]):
        assert main(args) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f'error: {path}: cannot read the bag'), err
    assert not (tmp_path / 'ds').exists()


# ---------------------------------------------------------------------------- crafted bags


def _craft(tmp_path, name, edit_meta=None, corners=None):
    """Write a bag like ours with rosbags directly, its custom data or one box edited."""
    import json

    from rosbags.rosbag2 import Writer

    rec = make_recording(n=100)
    meta = json.loads(bag.custom.encode(rec.recording_id, rec.width, rec.height, rec.subject,
                                        rec.box_labels, rec.meta, rec.boxes + 0.1))
    if edit_meta is not None:
        edit_meta(meta)
    store = bag.typestore()
    types = store.types
    path = tmp_path / name
    with Writer(path, version=9) as writer:
        writer.set_custom_data(bag.CUSTOM_KEY, json.dumps(meta))
        conns = {topic: writer.add_connection(topic, msgtype, typestore=store)
                 for topic, (msgtype, _) in bag.TOPICS.items()}
        header = types['std_msgs/msg/Header']
        for t in rec.frame_t.tolist():
            writer.write(conns[bag.GT_DETECTED_TOPIC], t,
                         store.serialize_cdr(types[bag.BOOL](True), bag.BOOL))
        for k, t in enumerate(rec.box_t.tolist()):
            x1, y1, x2, y2 = rec.boxes[k]
            points = corners if corners is not None and k == 2 else [
                (x1, y1), (x2, y1), (x2, y2), (x1, y2)]
            msg = types['geometry_msgs/msg/PolygonStamped'](
                header(types['builtin_interfaces/msg/Time'](t // 10**9, t % 10**9), 'f'),
                types['geometry_msgs/msg/Polygon'](
                    [types['geometry_msgs/msg/Point32'](x, y, 0.0) for x, y in points]))
            writer.write(conns[bag.GT_BBOX_TOPIC], t,
                         store.serialize_cdr(msg, 'geometry_msgs/msg/PolygonStamped'))
    return path


@pytest.mark.parametrize('name,edit,corners,named', [
    ('two_points', None, [(1.0, 2.0), (3.0, 4.0)],
     'bbox message 2 has 2 point(s); a box is 4 corners'),
    ('exact_short', lambda m: m['boxes_exact'][3].pop(), None,
     "key 'boxes_exact': box 3 is"),
    ('exact_nan', lambda m: m['boxes_exact'].__setitem__(0, [1, 2, 'x', 4]), None,
     "key 'boxes_exact': box 0 is"),
    ('exact_count', lambda m: m.__setitem__('boxes_exact', [[1, 2, 3, 4]]), None,
     "key 'boxes_exact': expected a list of 6 boxes"),
    ('rle_huge', lambda m: m['box_labels_rle'][0].__setitem__(1, 10**9), None,
     "key 'box_labels_rle': the runs count more than 6 labels"),
    ('rle_shape', lambda m: m['box_labels_rle'].append(['cup']), None,
     "key 'box_labels_rle': run 3 is"),
    ('rle_type', lambda m: m.__setitem__('box_labels_rle', 'cup'), None,
     "key 'box_labels_rle': expected a list"),
    ('width', lambda m: m.__setitem__('width', 'wide'), None,
     "key 'width': wide is not an integer in [1, 65536]"),
])
def test_crafted_bags_are_one_bag_error_naming_bag_and_key(tmp_path, capsys, name, edit,
                                                           corners, named):
    path = _craft(tmp_path, name, edit, corners)
    with pytest.raises(BagError, match=re.escape(named)) as info:
        bag.read_bag_recording(path)
    assert str(path) in str(info.value)
    assert main(['convert', '--from', 'bag', str(path), '--out', str(tmp_path / 'ds')]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f'error: {path}'), err
    assert not (tmp_path / 'ds').exists()


def test_crafted_bag_untouched_reads_back(tmp_path):
    """The crafting helper itself writes a readable bag (the cases above cannot pass idly)."""
    rec = bag.read_bag_recording(_craft(tmp_path, 'plain'))
    np.testing.assert_array_equal(rec.boxes, make_recording(n=100).boxes + 0.1)


# ---------------------------------------------------------------------------- outputs


def test_convert_refuses_an_output_inside_or_around_its_input(tmp_path, capsys):
    write_recording(make_recording(), tmp_path / 'ds')
    assert main(['convert', str(tmp_path / 'ds'), '--out', str(tmp_path / 'bags'),
                 '--quiet']) == 0
    before = {p: p.read_bytes() for p in tmp_path.rglob('*') if p.is_file()}
    for source, out in (('ds', 'ds'), ('ds', 'ds/inner'), ('ds/rec_a', 'ds'),
                        ('bags', 'bags'), ('bags/rec_a', 'bags')):
        fmt = ['--from', 'bag'] if source.startswith('bags') else []
        assert main(['convert', *fmt, str(tmp_path / source), '--out', str(tmp_path / out),
                     '--force', '--quiet']) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith('error: output') and 'input' in err[0], err
    assert {p: p.read_bytes() for p in tmp_path.rglob('*') if p.is_file()} == before


def test_stale_bag_temporaries_of_the_same_recording_are_removed(tmp_path, caplog):
    out = tmp_path / 'bags'
    out.mkdir()
    stale = [out / '.rec_a.k1ll3d.partial', out / '.rec_a.x9.bag.tmp']
    for folder in stale:
        (folder / 'rec_a').mkdir(parents=True)
        (folder / 'rec_a' / 'rec_a.mcap').write_bytes(b'\0' * 1000)
    other = out / '.rec_b.k1ll3d.partial'
    other.mkdir()
    write_recording(make_recording(), tmp_path / 'ds')
    assert main(['convert', str(tmp_path / 'ds'), '--out', str(out), '--quiet']) == 0
    assert sorted(p.name for p in out.iterdir()) == ['.rec_b.k1ll3d.partial', 'rec_a']
    for folder in stale:
        assert f'warning: removed {folder}, left by an interrupted' in caplog.text


@pytest.fixture
def small_disk(tmp_path):
    """Mount a 256 KiB tmpfs for the test (skip where mounting is not allowed)."""
    import subprocess

    mnt = tmp_path / 'disk'
    mnt.mkdir()
    run = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=256k', 'tmpfs', str(mnt)],
                         capture_output=True, text=True)
    if run.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here: {run.stderr.strip()}')
    yield mnt
    if subprocess.run(['umount', str(mnt)]).returncode != 0:   # busy: detach it lazily
        subprocess.run(['umount', '-l', str(mnt)], check=True)


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_disk_full_is_one_error_and_leaves_nothing(tmp_path, small_disk, capsys, storage):
    write_recording(make_recording(n=20000), tmp_path / 'ds')
    out = small_disk / 'bags'
    assert main(['convert', str(tmp_path / 'ds'), '--out', str(out), '--storage', storage,
                 '--quiet']) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f'error: {out / "rec_a"}: cannot write the bag') and \
        ('No space left' in err[0] or 'full' in err[0]), err
    assert list(small_disk.iterdir()) == []   # no temporary, no empty output folder
    # Bag -> native layout onto the full disk: the same.
    path = bag.write_bag(make_recording(n=20000), tmp_path / 'bags')
    dataset = small_disk / 'ds'
    assert main(['convert', '--from', 'bag', str(path), '--out', str(dataset)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('error: ') and 'No space left' in err[0], err
    assert list(small_disk.iterdir()) == []


def test_read_only_output_is_one_error_and_leaves_nothing(tmp_path, small_disk, capsys):
    import subprocess

    write_recording(make_recording(), tmp_path / 'ds')
    path = bag.write_bag(make_recording(), tmp_path / 'bags')
    subprocess.run(['mount', '-o', 'remount,ro', str(small_disk)], check=True)
    for args in (['convert', str(tmp_path / 'ds'), '--out', str(small_disk / 'bags'),
                  '--quiet'],
                 ['convert', '--from', 'bag', str(path), '--out', str(small_disk / 'ds')]):
        assert main(args) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and 'Read-only file system' in err[0], err
        assert err[0].startswith('error: ')
    assert list(small_disk.iterdir()) == []
