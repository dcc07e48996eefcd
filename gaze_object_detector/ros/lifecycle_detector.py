"""The detector as a managed (lifecycle) node, for launch systems that sequence nodes.

``LifecycleGazeObjectDetector`` is the plain detector's :class:`DetectorLogic` run one step
per transition, as Nav2 and yolo_ros integrators expect:

* construction: the parameters that need no bundle (so they can be set before configure);
* ``configure``: load and check the bundle (a missing, corrupt or incompatible one fails the
  transition; the reason is logged as one ``configure failed: ...`` error), declare its
  parameters (the image size and the flag filter default to the bundle's), create the
  publishers, ``~/enable`` and the diagnostics timer;
* ``activate``: subscribe ``gaze`` and start publishing;
* ``deactivate``: unsubscribe and stop publishing (lifecycle publishers drop messages);
* ``cleanup``: destroy the publishers and free the bundle; ``shutdown`` does what is left.

``ros2 run gaze_object_detector lifecycle_detector`` starts it unconfigured;
``ros2 lifecycle set /gaze_object_detector configure`` (then ``activate``) brings it up.
"""

from __future__ import annotations

import sys
from typing import Any

from gaze_object_detector.core.errors import GazeDetectorError
from gaze_object_detector.ros.detector_node import DetectorLogic, NODE_NAME
from gaze_object_detector.ros.harness import run_node
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

__all__ = ['LifecycleGazeObjectDetector', 'main']


class LifecycleGazeObjectDetector(DetectorLogic, LifecycleNode):
    """The gaze object detector as a managed node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare the parameters that need no bundle; the node starts unconfigured.

        Keyword arguments go to :class:`rclpy.lifecycle.LifecycleNode`.
        """
        LifecycleNode.__init__(self, NODE_NAME, **kwargs)
        self.configure_error: str | None = None
        self._configured = self._active = False
        self._declare_settings()

    def _publisher(self, kind: Any, topic: str, depth: int) -> Any:
        """Lifecycle publishers: they publish only while the node is active."""
        pub = self.create_lifecycle_publisher(kind, topic, depth)
        if self._active:
            pub.on_activate(None)
        return pub

    def _destroy_publisher(self, publisher: Any) -> None:
        self.destroy_lifecycle_publisher(publisher)

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Load and check the bundle, create the publishers (failure: the reason logged)."""
        try:
            self._load()
        except GazeDetectorError as err:
            self.configure_error = str(err)
            self.get_logger().error(f'configure failed: {err}')
            return TransitionCallbackReturn.FAILURE
        self.configure_error = None
        self._create_outputs()
        self._configured = True
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Activate the publishers and subscribe ``gaze``."""
        self._active = True
        result = super().on_activate(state)
        self._subscribe()
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Unsubscribe ``gaze`` and deactivate the publishers."""
        self._unsubscribe()
        self._active = False
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Destroy the publishers, the service and the timer; free the bundle."""
        self._destroy_outputs()
        self._unload()
        self._configured = False
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Undo whatever the current state has set up."""
        if self._active:
            self.on_deactivate(state)
        if self._configured:
            self.on_cleanup(state)
        return TransitionCallbackReturn.SUCCESS


def main(args: list[str] | None = None) -> int:
    """Run the managed detector (unconfigured at start) until interrupted; return 0."""
    return run_node(LifecycleGazeObjectDetector, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
