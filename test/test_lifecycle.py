"""The managed detector over real DDS: every transition through the lifecycle services.

A private ``rclpy.Context`` per test; the test node drives
:class:`LifecycleGazeObjectDetector` with ``lifecycle_msgs`` ChangeState / GetState calls,
as ``ros2 lifecycle set`` and Nav2's lifecycle manager do, and checks what each state
creates: configure loads the bundle (a bad one fails, its reason on /rosout), activate
subscribes and publishes, deactivate stops publishing, cleanup frees the bundle.
"""

from __future__ import annotations

from pathlib import Path
import time

from gaze_object_detector.core.bundle import save_bundle
from gaze_object_detector.core.heatmap import FeatureConfig
from gaze_object_detector.data.simulate.dataset import simulate_recordings
from gaze_object_detector.learning.training import fit_bundle
from gaze_object_detector.ros import conversions
from gaze_object_detector.ros.lifecycle_detector import LifecycleGazeObjectDetector
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from node_harness import Harness, NS
import numpy as np
import pytest
from rcl_interfaces.msg import Log
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

CONFIG = FeatureConfig(dims=2, grid=5, window=40)
NODE = 'gaze_object_detector'


@pytest.fixture(scope='module')
def bundle_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Train a tiny 2D bundle on simulated recordings."""
    recordings = simulate_recordings(n=2, minutes=0.5, subjects=1, seed=5)
    return save_bundle(fit_bundle(recordings, CONFIG),
                       tmp_path_factory.mktemp('bundle') / 'lifecycle.npz')


class Managed:
    """A harness around the managed node with clients of its lifecycle services."""

    def __init__(self, h: Harness) -> None:
        self.h = h
        base = f'{h.namespace}/{NODE}'
        self.change = h.io.create_client(ChangeState, f'{base}/change_state')
        self.get = h.io.create_client(GetState, f'{base}/get_state')
        assert self.change.wait_for_service(timeout_sec=10.0)

    def call(self, client, request):
        future = client.call_async(request)
        self.h.spin_until(future.done)
        return future.result()

    def state(self) -> str:
        return self.call(self.get, GetState.Request()).current_state.label

    def transition(self, transition_id: int) -> bool:
        request = ChangeState.Request()
        request.transition.id = transition_id
        return self.call(self.change, request).success

    def topics(self) -> dict[str, int]:
        """Return the publisher counts of two outputs and the subscriber count of gaze."""
        ns, io = self.h.namespace, self.h.io
        return {'detections': io.count_publishers(f'{ns}/detections'),
                'object_detected': io.count_publishers(f'{ns}/object_detected'),
                'gaze': io.count_subscribers(f'{ns}/gaze')}


def _gaze(n: int, t0_s: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
    t = int(t0_s * NS) + 5_000_000 * np.arange(n, dtype=np.int64)
    rng = np.random.default_rng(3)
    xyz = np.column_stack([600 + rng.normal(0, 5, n), 500 + rng.normal(0, 5, n),
                           np.full(n, np.nan)])
    return t, xyz


def test_every_transition(harness, bundle_path: Path) -> None:
    """Walk unconfigured, inactive, active, inactive, active, unconfigured, finalized."""
    h = harness(factory=LifecycleGazeObjectDetector, model_path=str(bundle_path),
                min_fill=0.0)
    m = Managed(h)
    node = h.detector
    assert m.state() == 'unconfigured'
    assert node.bundle is None and m.topics() == {'detections': 0, 'object_detected': 0,
                                                  'gaze': 0}
    # Settable before configure: the parameters that need no bundle are declared.
    assert h.set_parameters(eval_rate_hz=50.0)[0].successful
    assert node.has_parameter('model_path') and not node.has_parameter('image_width')

    assert m.transition(Transition.TRANSITION_CONFIGURE)
    assert m.state() == 'inactive'
    assert node.bundle is not None and node.online.eval_rate_hz == 50.0
    assert node.get_parameter('image_width').value == CONFIG.width
    h.spin_until(lambda: m.topics()['object_detected'] == 1)
    assert m.topics()['gaze'] == 0   # not subscribed before activate

    assert m.transition(Transition.TRANSITION_ACTIVATE)
    assert m.state() == 'active'
    h.spin_until(lambda: m.topics()['gaze'] == 1 and h.pub.get_subscription_count() == 1)
    t, xyz = _gaze(200)
    h.feed(t, xyz)
    assert node.online.counts.evaluations > 0
    assert len(h.got['detected']) == node.online.counts.evaluations
    if conversions.VISION_MSGS:
        assert len(h.got['detections']) == node.online.counts.evaluations

    assert m.transition(Transition.TRANSITION_DEACTIVATE)
    assert m.state() == 'inactive'
    # Inactive: no gaze subscription (nothing can be taken), the publishers are off.
    h.spin_until(lambda: m.topics()['gaze'] == 0 and h.pub.get_subscription_count() == 0)
    evaluations = node.online.counts.evaluations
    assert not any(pub.is_activated for pub in node._pubs)
    # Reactivated: the same window goes on.
    assert m.transition(Transition.TRANSITION_ACTIVATE)
    h.spin_until(lambda: m.topics()['gaze'] == 1 and h.pub.get_subscription_count() == 1)
    h.feed(*_gaze(50, 30.0))
    assert node.online.counts.evaluations > evaluations
    assert m.transition(Transition.TRANSITION_DEACTIVATE)

    assert m.transition(Transition.TRANSITION_CLEANUP)
    assert m.state() == 'unconfigured'
    assert node.bundle is None and node.online is None
    h.spin_until(lambda: m.topics()['object_detected'] == 0)
    # Configured again: a fresh bundle and window.
    assert m.transition(Transition.TRANSITION_CONFIGURE)
    assert node.bundle is not None and node.online.counts.evaluations == 0
    assert m.transition(Transition.TRANSITION_INACTIVE_SHUTDOWN)
    assert m.state() == 'finalized'
    assert node.bundle is None


def test_bad_bundle_fails_configure_with_its_reason(harness, tmp_path: Path) -> None:
    """A corrupt bundle: configure fails, the node stays unconfigured, /rosout says why."""
    corrupt = tmp_path / 'corrupt.npz'
    corrupt.write_bytes(b'not a bundle')
    h = harness(factory=LifecycleGazeObjectDetector, model_path=str(corrupt))
    logs: list[Log] = []
    rosout = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
    h.io.create_subscription(Log, '/rosout', logs.append, rosout)
    m = Managed(h)
    assert not m.transition(Transition.TRANSITION_CONFIGURE)
    assert m.state() == 'unconfigured'
    assert h.detector.bundle is None
    assert 'corrupt.npz' in h.detector.configure_error
    h.spin_until(lambda: any('configure failed' in log.msg for log in logs))
    line = next(log for log in logs if 'configure failed' in log.msg)
    assert line.level == Log.ERROR and 'corrupt.npz' in line.msg
    assert line.name.endswith(NODE)
    # A schedule that cannot work fails configure too, naming the parameter.
    h2 = harness(factory=LifecycleGazeObjectDetector, model_path=str(corrupt),
                 reset_gap_s=0.001)
    m2 = Managed(h2)
    assert not m2.transition(Transition.TRANSITION_CONFIGURE)
    assert 'reset_gap_s' in h2.detector.configure_error
    assert m2.state() == 'unconfigured'


def _spin_for(h: Harness, seconds: float) -> None:
    """Spin the detector and the test node for ``seconds`` (as a person at a terminal waits)."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        h.executor.spin_once(timeout_sec=0.05)


def test_transitions_seconds_apart(harness, bundle_path: Path) -> None:
    """Configure, wait 3 s, activate, wait, deactivate, wait: the timer runs in every state.

    As ``ros2 lifecycle set`` is used by hand (each call takes more than a second), the 1 Hz
    diagnostics timer fires while inactive; it publishes only while active.
    """
    h = harness(factory=LifecycleGazeObjectDetector, model_path=str(bundle_path))
    m = Managed(h)
    assert m.transition(Transition.TRANSITION_CONFIGURE)
    _spin_for(h, 3.0)
    assert m.state() == 'inactive'
    assert h.got['diagnostics'] == []   # outputs flow only while active
    assert m.transition(Transition.TRANSITION_ACTIVATE)
    h.spin_until(lambda: len(h.got['diagnostics']) >= 2)
    _spin_for(h, 3.0)
    assert m.state() == 'active'
    assert m.transition(Transition.TRANSITION_DEACTIVATE)
    _spin_for(h, 0.5)   # what was in flight
    seen = len(h.got['diagnostics'])
    _spin_for(h, 3.0)
    assert m.state() == 'inactive' and len(h.got['diagnostics']) == seen
    assert m.transition(Transition.TRANSITION_CLEANUP)
    _spin_for(h, 3.0)
    assert m.state() == 'unconfigured'


def test_invalid_transitions_are_failures_and_the_node_goes_on(harness, bundle_path: Path,
                                                               tmp_path: Path) -> None:
    """Each transition the state does not allow answers success false; the node still serves.

    A failed configure is corrected by setting model_path (settable while unconfigured only).
    """
    corrupt = tmp_path / 'corrupt.npz'
    corrupt.write_bytes(b'not a bundle')
    h = harness(factory=LifecycleGazeObjectDetector, model_path=str(corrupt))
    m = Managed(h)
    T = Transition
    for transition in (T.TRANSITION_ACTIVATE, T.TRANSITION_DEACTIVATE, T.TRANSITION_CLEANUP,
                       T.TRANSITION_ACTIVE_SHUTDOWN):
        assert not m.transition(transition), transition
        assert m.state() == 'unconfigured'
    assert not m.transition(T.TRANSITION_CONFIGURE)   # the corrupt bundle
    assert not m.transition(T.TRANSITION_ACTIVATE)    # after a failed configure
    assert m.state() == 'unconfigured'
    assert h.set_parameters(model_path=str(bundle_path))[0].successful
    assert m.transition(T.TRANSITION_CONFIGURE)
    assert m.state() == 'inactive' and h.detector.bundle is not None
    assert not m.transition(T.TRANSITION_CONFIGURE)   # twice
    assert not m.transition(T.TRANSITION_DEACTIVATE)
    refused = h.set_parameters(model_path=str(corrupt))[0]
    assert not refused.successful and 'unconfigured' in refused.reason
    assert m.transition(T.TRANSITION_ACTIVATE)
    assert not m.transition(T.TRANSITION_ACTIVATE)
    assert not m.transition(T.TRANSITION_CLEANUP)
    assert m.state() == 'active'
    h.spin_until(lambda: m.topics()['gaze'] == 1 and h.pub.get_subscription_count() == 1)
    h.feed(*_gaze(100))
    assert h.detector.online.counts.evaluations > 0
    assert m.transition(T.TRANSITION_ACTIVE_SHUTDOWN)
    assert m.state() == 'finalized'
    for transition in (T.TRANSITION_CONFIGURE, T.TRANSITION_ACTIVATE,
                       T.TRANSITION_UNCONFIGURED_SHUTDOWN):
        assert not m.transition(transition), transition
        assert m.state() == 'finalized'


def test_bad_qos_override_fails_activate_with_its_name(harness, bundle_path: Path) -> None:
    """A malformed standard QoS override of gaze: activate fails naming it; the node goes on."""
    for policy, value in (('reliability', 'sometimes'), ('depth', -5)):
        h = harness(factory=LifecycleGazeObjectDetector, model_path=str(bundle_path),
                    gaze_qos={policy: value})
        m = Managed(h)
        assert m.transition(Transition.TRANSITION_CONFIGURE)
        assert not m.transition(Transition.TRANSITION_ACTIVATE)
        assert m.state() == 'inactive'
        assert m.topics()['gaze'] == 0
        assert not any(pub.is_activated for pub in h.detector._pubs)


def test_bad_qos_override_plain_node_names_it(harness, bundle_path: Path) -> None:
    """The plain node: a GazeDetectorError naming the override (run_node: one [FATAL] line)."""
    from gaze_object_detector.core.errors import GazeDetectorError
    from gaze_object_detector.ros.detector_node import GazeObjectDetector

    for policy, value in (('reliability', 'sometimes'), ('depth', -5), ('history', 'x')):
        with pytest.raises(GazeDetectorError, match=f'gaze.subscription.{policy}:={value}'):
            harness(factory=GazeObjectDetector, model_path=str(bundle_path),
                    gaze_qos={policy: value})


#: The lifecycle state machine: (state, transition id) -> next state on success.
_GRAPH = {('unconfigured', Transition.TRANSITION_CONFIGURE): 'inactive',
          ('unconfigured', Transition.TRANSITION_UNCONFIGURED_SHUTDOWN): 'finalized',
          ('inactive', Transition.TRANSITION_CLEANUP): 'unconfigured',
          ('inactive', Transition.TRANSITION_ACTIVATE): 'active',
          ('inactive', Transition.TRANSITION_INACTIVE_SHUTDOWN): 'finalized',
          ('active', Transition.TRANSITION_DEACTIVATE): 'inactive',
          ('active', Transition.TRANSITION_ACTIVE_SHUTDOWN): 'finalized'}


def test_fuzz_any_order_of_transitions(harness, bundle_path: Path) -> None:
    """60 random transition ids (valid, invalid, unknown): answers follow the state machine.

    The node is never ended by a request; outputs exist only while active.
    """
    h = harness(factory=LifecycleGazeObjectDetector, model_path=str(bundle_path),
                min_fill=0.0)
    m = Managed(h)
    rng = np.random.default_rng(29)
    ids = [Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_CLEANUP,
           Transition.TRANSITION_ACTIVATE, Transition.TRANSITION_DEACTIVATE,
           Transition.TRANSITION_UNCONFIGURED_SHUTDOWN, Transition.TRANSITION_INACTIVE_SHUTDOWN,
           Transition.TRANSITION_ACTIVE_SHUTDOWN, 0, 99]
    weights = np.array([4, 3, 4, 3, 0.2, 0.2, 0.2, 1, 1])
    state = 'unconfigured'
    for _ in range(60):
        transition = int(rng.choice(ids, p=weights / weights.sum()))
        expected = _GRAPH.get((state, transition))
        assert m.transition(transition) == (expected is not None), (state, transition)
        state = expected or state
        assert m.state() == state
        assert (h.detector.bundle is not None) == (state in ('inactive', 'active'))
        assert h.detector._outputs_flow() == (state == 'active')
        if state == 'finalized':
            break
