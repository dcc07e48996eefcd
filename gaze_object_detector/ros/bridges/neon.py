"""Pupil Labs Neon / Pupil Invisible -> ``gaze``, over the Real-Time API.

The reader thread runs an asyncio loop with ``pupil-labs-realtime-api``: it reads the
Companion device's status over HTTP (``address``:``port``, or the first device found by
mDNS when ``discover`` is true), takes the scene camera size from the hardware (Neon
1600 x 1200, Invisible 1088 x 1080), estimates the offset of the device clock (Unix time)
to the ROS clock with the library's time echo (``TimeOffsetEstimator``; of its round trips
the shortest is kept, again every ``clock_period_s``) and streams the gaze sensor's RTSP
stream with ``RTSPGazeStreamer``. Every datum becomes a PointStamped: x, y are already scene
pixels (origin top-left); z is the vergence depth of the eye state when the Companion
streams it (``EyestateGazeData`` and the other eye-state classes: eyeball centres and
optical axes, turned into visual axes and their closest approach by
``core.vergence.vergence_z_one``, with ``math`` only), NaN otherwise (plain ``GazeData`` has
no depth); ``/diagnostics`` says which (``depth``). A datum with ``worn == False`` is all
NaN. With ``publish_scene_video`` the scene camera's frames (decoded
by the library from the device's video stream) are encoded as JPEG in a worker thread and go
to ``scene_image/compressed``, and with ``scene_video_raw`` also to ``scene_image``
(sensor_msgs/Image, bgr8), stamped with the frame's own time on the gaze clock mapping
(:mod:`..scene_video`). A frame that arrives while the previous one is still being encoded
is skipped (counted), so a slow machine drops frames instead of falling behind.
"""

from __future__ import annotations

import asyncio
import dataclasses
import math
import sys
from typing import Any, AsyncIterator

from gaze_object_detector.core.vergence import vergence_z_one
from gaze_object_detector.render.codec import ImageError
from gaze_object_detector.ros.bridges.base import (BridgeError, BridgeNode, NAN, pip_hint,
                                                   TrackerUnavailable)
from gaze_object_detector.ros.bridges.clock import (best_round_trip, ClockEstimate,
                                                    ClockOffsetEstimator)
from gaze_object_detector.ros.harness import run_node

NODE_NAME = 'neon_bridge'
#: Scene camera size by the Real-Time API's ``Hardware.version``.
SCENE_SIZE = {'1': ('Pupil Invisible', 1088, 1080), '2': ('Neon', 1600, 1200)}
_MS = 1_000_000
#: The ``depth`` diagnostic by whether the last datum carried the eye state.
DEPTH_SOURCE = {True: 'eye-state vergence', False: 'none (no eye state streamed)'}


def _library() -> Any:
    """Import pupil-labs-realtime-api, or say how to install it."""
    try:
        from pupil_labs import realtime_api
        from pupil_labs.realtime_api import streaming, time_echo  # noqa: F401
    except ImportError as err:
        hint = pip_hint('pupil-labs-realtime-api', 'requirements-neon.txt')
        raise BridgeError(f'the Neon bridge needs pupil-labs-realtime-api ({err}): '
                          f'{hint}') from None
    return realtime_api


@dataclasses.dataclass(frozen=True)
class DeviceInfo:
    """What the bridge needs from the device's status."""

    model: str
    width: int
    height: int
    gaze_url: str
    world_url: str | None
    time_echo_port: int | None


def device_info(status: Any) -> DeviceInfo:
    """Read model, scene size, stream URLs and the time echo port from a library Status.

    Raises:
        TrackerUnavailable: The glasses are not connected or the gaze stream is off.
    """
    version = str(getattr(status.hardware, 'version', 'unknown'))
    if version not in SCENE_SIZE:
        raise TrackerUnavailable(f'no glasses connected to the Companion device (hardware '
                                 f'version {version!r})')
    model, width, height = SCENE_SIZE[version]
    gaze = status.direct_gaze_sensor()
    if gaze is None or not gaze.connected or gaze.url is None:
        raise TrackerUnavailable('the gaze sensor of the Companion device is not connected')
    world = status.direct_world_sensor()
    return DeviceInfo(model, width, height, gaze.url, world.url if world else None,
                      status.phone.time_echo_port)


def has_eye_state(datum: Any) -> bool:
    """Return whether a library gaze datum carries the eye state (centres, optical axes)."""
    return hasattr(datum, 'optical_axis_right_z')


def eye_state_z(datum: Any) -> float:
    """Return the vergence depth (m) of a library eye-state datum (NaN: none valid)."""
    return vergence_z_one(
        (float(datum.eyeball_center_left_x), float(datum.eyeball_center_left_y),
         float(datum.eyeball_center_left_z)),
        (float(datum.optical_axis_left_x), float(datum.optical_axis_left_y),
         float(datum.optical_axis_left_z)),
        (float(datum.eyeball_center_right_x), float(datum.eyeball_center_right_y),
         float(datum.eyeball_center_right_z)),
        (float(datum.optical_axis_right_x), float(datum.optical_axis_right_y),
         float(datum.optical_axis_right_z)))


def gaze_sample(datum: Any, estimate: ClockEstimate) -> tuple[int, float, float, float]:
    """Map one library gaze datum to (stamp ns on the ROS clock, x px, y px, z m or NaN)."""
    t_ns = estimate.to_ros(int(round(float(datum.timestamp_unix_seconds) * 1e9)))
    if not datum.worn:
        return t_ns, NAN, NAN, NAN
    if hasattr(datum, 'x'):
        x, y = float(datum.x), float(datum.y)
    else:   # DualMonocularGazeData: the mean of the two eyes' points
        x = (float(datum.left.x) + float(datum.right.x)) / 2.0
        y = (float(datum.left.y) + float(datum.right.y)) / 2.0
    if not (math.isfinite(x) and math.isfinite(y)):
        return t_ns, NAN, NAN, NAN
    return t_ns, x, y, eye_state_z(datum) if has_eye_state(datum) else NAN


def estimate_from_echoes(estimates: Any, measured_at_ns: int) -> ClockEstimate:
    """Turn the shortest round trip of a library ``TimeEchoEstimates`` (ms) into an estimate.

    The time echo's offset is ``client_ms - device_ms`` with the client clock being the
    ROS clock (the bridge passes it as ``time_fn_ms``); its resolution is 1 ms.
    """
    rtts = estimates.roundtrip_duration_ms.measurements
    offsets = estimates.time_offset_ms.measurements
    # (before, tracker, after) with before + after = 2 * (tracker + offset).
    trips = [(-rtt * _MS // 2, -offset * _MS, rtt * _MS - rtt * _MS // 2)
             for rtt, offset in zip(rtts, offsets)]
    est = best_round_trip(trips, resolution_ns=_MS)
    return dataclasses.replace(est, measured_at_ns=measured_at_ns)


class NeonBridge(BridgeNode):
    """Publishes a Neon's or Pupil Invisible's gaze on ``gaze`` (see the module docstring)."""

    TRACKER = 'Neon / Pupil Invisible'
    NODE_NAME = NODE_NAME

    def declare_tracker(self) -> None:
        """Declare this tracker's parameters (raise BridgeError if invalid)."""
        self.address = self.declare('address', '', 'address of the Companion device; '
                                    "'' needs discover:=true")
        self.port = self.declare('port', 8080, 'HTTP port of the Real-Time API', low=1,
                                 high=65535)
        self.discover = self.declare('discover', False, 'find the device by mDNS when '
                                     'address is empty (off by default)')
        try:
            self.scene = self.declare_scene_video()
        except ImageError as err:
            raise BridgeError(str(err)) from None
        if not self.address.strip() and not self.discover:
            raise BridgeError("parameter address: give the Companion device's address "
                              '(-p address:=<its IP>) or -p discover:=true')
        self.rt = _library()
        self.clock = ClockOffsetEstimator(self.clock_round_trips, self.clock_period_s,
                                          resolution_ns=_MS)
        self.info: DeviceInfo | None = None
        self._last_t = -1
        self._last_frame_t = -1
        self.eye_state = False     # whether the last gaze datum carried the eye state

    # ------------------------------------------------------------------ reader thread

    def run_reader(self) -> None:
        """One connection: status, clock, gaze (and scene) streams, in an asyncio loop."""
        asyncio.run(self._session())

    async def _find(self) -> tuple[str, int]:
        if self.address.strip():
            return self.address.strip(), self.port
        from pupil_labs.realtime_api.discovery import discover_devices

        async for found in discover_devices(timeout_seconds=5.0):
            return found.addresses[0], found.port
        raise TrackerUnavailable('no Real-Time API device found by mDNS within 5 s')

    async def _session(self) -> None:
        from pupil_labs.realtime_api.device import Device
        from pupil_labs.realtime_api.streaming.gaze import RTSPGazeStreamer

        address, port = await self._find()
        try:
            async with Device(address, port) as device:
                status = await device.get_status()
        except (OSError, asyncio.TimeoutError) as err:
            raise TrackerUnavailable(f'no Real-Time API at {address}:{port} ({err})') from None
        self.info = info = device_info(status)
        await self.estimate_clock(address, info.time_echo_port)
        tasks = [asyncio.ensure_future(self._watch_stop()),
                 asyncio.ensure_future(self._keep_clock(address, info.time_echo_port))]
        if self.scene is not None and info.world_url:
            tasks.append(asyncio.ensure_future(self._stream_scene(info.world_url)))
        try:
            async with RTSPGazeStreamer(info.gaze_url) as streamer:
                self.stats.connects += 1
                self.state = 'streaming'
                self.get_logger().info(
                    f'streaming gaze of a {info.model} ({info.width}x{info.height}) from '
                    f'{address}:{port}')
                tasks.append(asyncio.ensure_future(self.consume(streamer.receive(),
                                                                self.clock)))
                done, _ = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
                for task in done:
                    failed = task.exception()
                    if failed is not None:
                        raise failed
        finally:
            for task in tasks:
                task.cancel()

    async def _watch_stop(self) -> None:
        while not self.stopping:
            await asyncio.sleep(0.1)

    async def estimate_clock(self, address: str, echo_port: int | None) -> ClockEstimate:
        """Run the library's time echo and adopt its shortest round trip."""
        from pupil_labs.realtime_api.time_echo import TimeOffsetEstimator

        if echo_port is None:
            raise TrackerUnavailable('the Companion app offers no time echo port (update '
                                     'the app): stamps would not be on the ROS clock')
        estimates = await TimeOffsetEstimator(address, echo_port).estimate(
            number_of_measurements=max(self.clock_round_trips, 2),
            time_fn_ms=lambda: self.ros_now_ns() // _MS)
        if estimates is None:
            raise TrackerUnavailable(f'time echo at {address}:{echo_port} failed')
        return self.clock.adopt(estimate_from_echoes(estimates, self.ros_now_ns()))

    async def _keep_clock(self, address: str, echo_port: int | None) -> None:
        while not self.stopping:
            await asyncio.sleep(0.2)
            if self.clock.due(self.ros_now_ns()):
                await self.estimate_clock(address, echo_port)

    async def consume(self, data: AsyncIterator[Any], clock: ClockOffsetEstimator) -> None:
        """Publish every datum of a library gaze iterator (drops repeats and bad data)."""
        async for datum in data:
            if self.stopping:
                return
            try:
                t_ns, x, y, z = gaze_sample(datum, clock.current())
            except Exception as err:  # noqa: B902 - a bad datum must never stop the stream
                self.stats.malformed += 1
                self.get_logger().warning(f'gaze datum dropped ({type(err).__name__}: '
                                          f'{err}); {self.stats.malformed} so far',
                                          throttle_duration_sec=5.0)
                continue
            if t_ns <= self._last_t:
                self.stats.duplicates += 1
                continue
            self._last_t = t_ns
            self.eye_state = has_eye_state(datum)
            self.publish_gaze(t_ns, x, y, z)

    async def _stream_scene(self, url: str) -> None:
        from pupil_labs.realtime_api.streaming.video import RTSPVideoFrameStreamer

        async with RTSPVideoFrameStreamer(url) as streamer:
            await self.consume_scene(streamer.receive(), self.clock)

    async def consume_scene(self, frames: AsyncIterator[Any],
                            clock: ClockOffsetEstimator) -> None:
        """Publish the frames of a library video iterator (``VideoFrame``) as scene video."""
        scene = self.scene
        if scene is None:
            return
        busy: asyncio.Future[None] | None = None
        async for frame in frames:
            est = clock.estimate
            if self.stopping:
                break
            if est is None:
                continue
            if busy is not None and not busy.done():
                self.stats.scene_skipped += 1
                continue
            t_ns = est.to_ros(int(frame.timestamp_unix_ns))
            if t_ns <= self._last_frame_t:
                self.stats.duplicates += 1
                continue
            self._last_frame_t = t_ns
            busy = asyncio.ensure_future(asyncio.to_thread(
                scene.publish_pixels, t_ns, frame.bgr_buffer(), 'bgr8'))
        if busy is not None:
            await busy

    def diagnostic_values(self) -> dict[str, Any]:
        """Add the device, its model and scene size."""
        info = self.info
        values: dict[str, Any] = {
            'device': f'{self.address or "(mDNS)"}:{self.port}',
            'model': info.model if info else 'unknown',
            'image size': f'{info.width}x{info.height}' if info else 'unknown',
            'depth': DEPTH_SOURCE[self.eye_state]}
        if self.scene is not None:
            values['scene frames published'] = self.scene.published
            values['scene frames skipped (encoder busy)'] = self.stats.scene_skipped
        return values


def main(args: list[str] | None = None) -> int:
    """Run the Neon bridge until interrupted (1 and a [FATAL] line on bad config)."""
    return run_node(NeonBridge, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
