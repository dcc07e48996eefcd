"""``bench bag``: conversion speed of a paper-sized dataset, replay throughput and timing.

Every figure comes with a baseline measured in the same run (native CSV writing, the
recordings' real time, a bare sleep loop on the same schedule). Sets
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (``setdefault``: the user's value wins) for
its own DDS traffic.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
import tempfile
import time
from typing import Any, cast

from gaze_object_detector.bags import format as bag
from gaze_object_detector.core.errors import GazeDetectorError
from gaze_object_detector.ros import bag_player
from gaze_object_detector.ros.harness import default_domain_id, localhost_by_default
import numpy as np


def _bench_listener(domain_id: int, expected: int, pipe: Any) -> None:
    """Child process of :func:`bench_bag`: receive /gaze, send back arrival times, stamps."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from geometry_msgs.msg import PointStamped

    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = rclpy.create_node('bench_listener', context=context)
    arrivals: list[tuple[int, int]] = []
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200000,
                     reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(PointStamped, bag.GAZE_TOPIC, lambda raw: arrivals.append(
        (time.perf_counter_ns(), bag.header_stamp_ns(cast(bytes, raw)))), qos, raw=True)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    pipe.send('ready')
    start = last = time.monotonic()
    while len(arrivals) < expected:
        before = len(arrivals)
        executor.spin_once(timeout_sec=0.05)
        now = time.monotonic()
        if len(arrivals) != before:
            last = now
        elif (arrivals and now - last > 1.0) or now - start > 60.0:
            break
    pipe.send(np.array(arrivals, np.int64).reshape(-1, 2))
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def _replay_alone(path: Path, domain_id: int) -> Any:
    """Replay every topic as fast as possible with no subscriber: the replayer's own speed."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = rclpy.create_node('bench_player', context=context)
    try:
        with bag_player.BagPlayer(path, node, rate=math.inf) as player:
            return player.play()
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def _replay_to_child(path: Path, rate: float, stop_s: float | None,
                     domain_id: int) -> tuple[Any, np.ndarray, np.ndarray]:
    """Replay /gaze of a bag into a listener process; (stats, published, received)."""
    import multiprocessing

    import rclpy
    from rclpy.context import Context

    mp = multiprocessing.get_context('spawn')
    parent, child = mp.Pipe()
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = rclpy.create_node('bench_player', context=context)
    published: list[tuple[int, int]] = []
    try:
        # A history that holds the whole bag: nothing is overwritten before it is sent.
        with bag_player.BagPlayer(path, node, topics=[bag.GAZE_TOPIC], rate=rate,
                                  depth=100000) as player:
            stop_ns = None if stop_s is None else player.start_ns + int(stop_s * 1e9)
            expected = sum(c.msgcount for c in player.connections)
            proc = mp.Process(target=_bench_listener, args=(domain_id, expected, child))
            proc.start()
            try:
                if not parent.poll(60) or parent.recv() != 'ready':
                    raise GazeDetectorError('bench: the listener process did not start')
                if not player.wait_for_subscribers(1, 20.0):
                    raise GazeDetectorError('bench: the listener was not discovered')
                time.sleep(0.3)  # the listener's side of discovery
                stats = player.play(
                    on_publish=lambda topic, t, raw, wall: published.append((wall, t)),
                    should_stop=lambda: stop_ns is not None and published[-1][1] >= stop_ns)
                received = parent.recv() if parent.poll(90) else np.zeros((0, 2), np.int64)
            finally:
                proc.join(10)
                if proc.is_alive():
                    proc.kill()
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return stats, np.array(published, np.int64).reshape(-1, 2), received


def _interval_error_ms(wall: np.ndarray, stamp: np.ndarray, rate: float) -> np.ndarray:
    return np.abs(np.diff(wall) - np.diff(stamp) / rate) / 1e6


def _sleep_baseline(stamps: np.ndarray) -> np.ndarray:
    """Wake at the same schedule with nothing else to do: the machine's timing floor."""
    woke = np.zeros(len(stamps), np.int64)
    start = time.perf_counter_ns()
    for i, t in enumerate((stamps - stamps[0]).tolist()):
        bag_player.sleep_until(start + t)
        woke[i] = time.perf_counter_ns()
    return _interval_error_ms(woke, stamps, 1.0)


def bench_bag(recordings: int = 15, minutes: float = 5.0, storage: str = 'mcap',
              timing_s: float = 10.0, seed: int = 0) -> str:
    """Time conversion of a paper-sized simulated dataset and replay throughput/timing.

    Baselines measured in the same run: writing the same recordings in the native CSV
    layout, the recordings' real time, and the bag's real-time message rate.
    """
    from gaze_object_detector.data.recording import write_recording
    from gaze_object_detector.data.simulate.dataset import simulate_recordings

    lines = [f'load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores']
    recs = simulate_recordings(recordings, minutes, seed=seed)
    n_gaze = sum(len(r.gaze_t) for r in recs)
    n_msgs = sum(bag.message_count(r) for r in recs)
    real_s = sum(r.duration_s for r in recs)
    with tempfile.TemporaryDirectory(prefix='gaze_bench_') as tmp:
        t0 = time.perf_counter()
        for rec in recs:
            write_recording(rec, Path(tmp) / 'native')
        t_csv = time.perf_counter() - t0
        t0 = time.perf_counter()
        paths = bag.convert_recordings(recs, Path(tmp) / 'bags', storage=storage,
                                       progress=False)
        t_bag = time.perf_counter() - t0
        size = sum(f.stat().st_size for p in paths for f in p.iterdir())
        lines += [
            f'convert: {len(recs)} simulated recordings x {minutes:g} min, {n_gaze} gaze '
            f'samples, {n_msgs} messages -> {storage} bags ({size / 1e6:.0f} MB) in '
            f'{t_bag:.1f} s ({n_msgs / t_bag:.0f} msg/s; budget 30 s: '
            f'{"met" if t_bag < 30 else "MISSED"})',
            f'  = {real_s / t_bag:.0f}x faster than real time ({real_s / 60:.0f} min); '
            f'{t_csv / t_bag:.2f}x the speed of writing the native CSV layout ({t_csv:.1f} s)',
        ]
        lines += _bench_replay(paths[0], recs[0], timing_s)
    return '\n'.join(lines)


def _bench_replay(first: Path, rec: Any, timing_s: float) -> list[str]:
    """Replay throughput (alone, into a listener) and timing at rate 1 and 10."""
    lines: list[str] = []
    span = rec.duration_s
    real_rate = bag.message_count(rec) / span
    gaze_rate = len(rec.gaze_t) / span
    domain = default_domain_id()
    localhost_by_default()
    alone = _replay_alone(first, domain)
    stats, pub, got = _replay_to_child(first, math.inf, None, domain)
    pub_rate = stats.messages / stats.wall_s
    delivered_s = (got[-1, 0] - pub[0, 0]) / 1e9 if len(got) else math.nan
    alone_rate = alone.messages / alone.wall_s
    lines += [
        f'replay as fast as possible, all topics of {first.name} ({alone.messages} '
        f'messages), no subscriber: {alone_rate:.0f} msg/s = {alone_rate / real_rate:.0f}x '
        f'the recorded rate ({real_rate:.0f} msg/s: 200 Hz gaze + 30 Hz frames + boxes)',
        f'  /gaze only ({stats.messages} messages) into a listener process: published at '
        f'{pub_rate:.0f} msg/s = {pub_rate / gaze_rate:.0f}x the recorded {gaze_rate:.0f} '
        f'Hz; received {len(got)} of {stats.messages}, the last after {delivered_s:.2f} s '
        f'= {span / delivered_s:.0f}x real time (a Python rclpy subscriber)',
    ]
    for rate, stop in ((1.0, timing_s), (10.0, 60.0)):
        stats, pub, got = _replay_to_child(first, rate, stop, domain)
        order = bool(len(got)) and np.array_equal(got[:, 1], pub[:len(got), 1])
        line = (f'replay at rate {rate:g} ({stats.bag_span_s:.0f} s of bag): '
                f'{len(got)} of {stats.messages} received, in order with stamps intact: '
                f'{"yes" if order else "NO"}')
        if rate == 1.0:
            p_err = _interval_error_ms(pub[:, 0], pub[:, 1], rate)
            r_err = _interval_error_ms(got[:, 0], got[:, 1], rate)
            floor = _sleep_baseline(pub[:, 1])
            line += '\n  inter-message interval error vs the bag (ms; target p99 < 1):'
            for name, err in (('published', p_err), ('received', r_err),
                              ('bare sleep loop, same schedule (baseline)', floor)):
                line += (f'\n    {name}: p50 {np.percentile(err, 50):.3f} p99 '
                         f'{np.percentile(err, 99):.3f} max {err.max():.3f}')
            line += (f'\n    replay p99 / baseline p99 = '
                     f'{np.percentile(p_err, 99) / max(np.percentile(floor, 99), 1e-9):.2f}')
        else:
            line += f'; {stats.speed:.1f}x real time'
        lines.append(line)
    return lines
