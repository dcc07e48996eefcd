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
``ros2 lifecycle set /gaze_object_detector configure`` (then ``activate``) brings it up, with
any time between the two. Outputs (detections, the legacy topics, ``/diagnostics``) flow only
while active. A transition the current state does not allow (``activate`` while unconfigured,
``configure`` twice) is answered ``success: false`` with one error line, and the node goes on
(rclpy 7.1.6 ended the node with an RCLError: rclpy#1209, fixed upstream by rclpy#1319);
:func:`guard_transitions` is that fix. The model choice (``model_path``, ``model_dims``,
``models_dir``, ``allow_resolution_mismatch``) can be set while unconfigured, so a failed
configure is corrected with ``ros2 param set`` and configured again, without a restart.
"""

from __future__ import annotations

import sys
from typing import Any

from gaze_object_detector.core.errors import GazeDetectorError
from gaze_object_detector.ros.detector_node import DetectorLogic, NODE_NAME
from gaze_object_detector.ros.harness import rcl_message, run_node
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import InvalidHandle
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile

__all__ = ['LifecycleGazeObjectDetector', 'main', 'MODEL_CHOICE']

#: The parameters of the bundle choice: settable while unconfigured, read-only after.
MODEL_CHOICE = {'model_path': '_path', 'model_dims': '_dims', 'models_dir': '_models_dir',
                'allow_resolution_mismatch': '_allow'}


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
        self.add_on_set_parameters_callback(self._check_model_choice)
        self.add_post_set_parameters_callback(self._take_model_choice)
        guard_transitions(self)

    def _declare(self, name: str, default: Any, description: str, read_only: bool = False,
                 low: float | None = None, high: float | None = None) -> Any:
        """Declare as the plain node does; the model choice is settable (while unconfigured)."""
        if name in MODEL_CHOICE:
            read_only = False
            description += ' (settable only while unconfigured)'
        return super()._declare(name, default, description, read_only, low, high)

    def _check_model_choice(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            if param.name in MODEL_CHOICE and self._configured:
                return SetParametersResult(
                    successful=False, reason=f'{param.name} can be set only while '
                    'unconfigured (cleanup first)')
        return SetParametersResult(successful=True)

    def _take_model_choice(self, params: list[Parameter]) -> None:
        for param in params:
            if param.name in MODEL_CHOICE:
                setattr(self, MODEL_CHOICE[param.name], param.value)

    def _outputs_flow(self) -> bool:
        return self._active

    def _publisher(self, kind: Any, topic: str, qos: QoSProfile | int, **options: Any) -> Any:
        """Lifecycle publishers: they publish only while the node is active."""
        pub = self.create_lifecycle_publisher(kind, topic, qos, **options)
        if self._active:
            pub.on_activate(None)
        return pub

    def _destroy_publisher(self, publisher: Any) -> None:
        self.destroy_lifecycle_publisher(publisher)

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Load and check the bundle, create the publishers (failure: the reason logged)."""
        try:
            self._load()
            self._create_outputs()   # a bad QoS override of an output: failure
        except GazeDetectorError as err:
            self.configure_error = str(err)
            self.get_logger().error(f'configure failed: {err}')
            self._unload()
            return TransitionCallbackReturn.FAILURE
        self.configure_error = None
        self._configured = True
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Activate the publishers and subscribe ``gaze`` (a bad QoS override: failure)."""
        if not self._configured:   # the state machine allows no such call; be sure
            return TransitionCallbackReturn.FAILURE
        result = super().on_activate(state)
        try:
            self._subscribe()
        except GazeDetectorError as err:
            self.get_logger().error(f'activate failed: {err}')
            super().on_deactivate(state)
            return TransitionCallbackReturn.FAILURE
        self._active = True
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Unsubscribe ``gaze`` and deactivate the publishers."""
        if not self._active:
            return TransitionCallbackReturn.SUCCESS
        self._active = False
        self._unsubscribe()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Destroy the publishers, the service and the timer; free the bundle."""
        if self._configured:
            self._destroy_outputs()
            self._unload()
            self._configured = False
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Undo what is set up after a transition raised (back to unconfigured)."""
        self.get_logger().error(f'transition from {state.label} raised; back to unconfigured')
        return self.on_shutdown(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Undo whatever the current state has set up."""
        if self._active:
            self.on_deactivate(state)
        if self._configured:
            self.on_cleanup(state)
        return TransitionCallbackReturn.SUCCESS


def guard_transitions(node: LifecycleNode) -> None:
    """Answer a transition the current state does not allow with ``success: false``.

    rclpy 7.1.6 (Jazzy's wheel) lets rcl's 'Transition is not registered' RCLError out of the
    ``change_state`` service callback, which ends the node's spin (rclpy#1209). rclpy#1319
    fixed it upstream by catching the error where the transition is triggered; this does the
    same around the one service callback (rclpy's ``_service_change_state``: the adapter
    to its internals, as the node keeps no other handle on it).
    """
    service = node._service_change_state
    handle = service.callback
    log = node.get_logger()

    def change_state(request: Any, response: Any) -> Any:
        try:
            return handle(request, response)
        except (RuntimeError, InvalidHandle) as err:   # rclpy's RCLError is a RuntimeError
            state = node._state_machine.current_state[1]
            what = request.transition.label or f'id {request.transition.id}'
            log.error(f'transition {what} is not possible from state {state} '
                      f'({rcl_message(err)})')
            response.success = False
            return response

    service.callback = change_state


def main(args: list[str] | None = None) -> int:
    """Run the managed detector (unconfigured at start) until interrupted; return 0."""
    return run_node(LifecycleGazeObjectDetector, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
