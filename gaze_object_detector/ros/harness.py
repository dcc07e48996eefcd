"""Helpers of the in-process DDS harnesses (demo, benchmarks): domain id, waits, loopback.

The detector node and the replay never call :func:`localhost_by_default`: on a robot they
follow the user's ``ROS_AUTOMATIC_DISCOVERY_RANGE``. The demo and the benchmarks, which run
every participant on this machine, keep their traffic on loopback unless the user says
otherwise.
"""

from __future__ import annotations

from collections.abc import Callable
import os
import re
import threading
import time

from gaze_object_detector.core.errors import GazeDetectorError

DISCOVERY_RANGE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'


def default_domain_id() -> int:
    """Return a domain id in 1..100 derived from the process id (isolates parallel runs)."""
    return 1 + os.getpid() % 100


def localhost_by_default() -> str:
    """Set ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless the user set it; return it.

    Call it before the first ``rclpy.init`` of a run (not at import).
    """
    return os.environ.setdefault(DISCOVERY_RANGE, 'LOCALHOST')


def wait_until(condition: Callable[[], object], timeout_s: float, what: str) -> None:
    """Poll ``condition`` every 10 ms; raise ``GazeDetectorError`` naming ``what`` on timeout."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise GazeDetectorError(f'{what} within {timeout_s:g} s')
        time.sleep(0.01)


def run_node(factory: Callable[[], object], name: str, args: list[str] | None = None) -> int:
    """Run a node as the Jazzy ``main()``: spin until Ctrl-C; return the exit code.

    A bad configuration is one ``[FATAL] cannot start: ...`` line and 1: bad ROS arguments
    (``--params-file`` missing or not YAML, ``-p`` without ``:=``), a parameter override of
    the wrong type, or a :class:`GazeDetectorError` from ``factory``. Ctrl-C or an external
    shutdown is 0, at any moment: during start-up too, and a second SIGINT while shutting
    down (a terminal's Ctrl-C reaches every node of ``ros2 launch``, and launch forwards
    another) is ignored, so destroying the node is never interrupted.

    Python's SIGINT handler only notes (:class:`_Sigint`); it never raises. rclpy's C handler,
    installed by ``rclpy.init``, shuts the context down first and wakes the executor, so a
    Ctrl-C while spinning ends the spin, and one while the node or the executor is being
    created makes that fail (an interrupt raised inside rclpy's executor constructor left
    it without the attribute its ``__del__`` reads: an "Exception ignored" traceback).
    Either is that Ctrl-C: 0. One before rclpy's handler existed is acted on before spinning.
    """
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException

    logger = rclpy.logging.get_logger(name)
    node = executor = None
    sigint = _Sigint()   # before rclpy.init: rclpy's handler calls this one after its own
    try:
        try:
            rclpy.init(args=args)
        except RuntimeError as err:   # rclpy's RCLError: the ROS arguments did not parse
            logger.fatal(f'cannot start: bad ROS arguments {ros_arguments(args)}: '
                         f'{rcl_message(err)}')
            return 1
        node = factory()
        executor = _new_executor()
        if not sigint.noted:   # from here rclpy's handler ends the spin
            rclpy.spin(node, executor)  # type: ignore[arg-type]
    except (GazeDetectorError, ParameterException) as err:
        if sigint.noted or not rclpy.ok():   # the context was shut down under the start-up
            return 0
        logger.fatal(f'cannot start: {one_line(str(err))}')
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:  # noqa: B902 - rclpy's errors of a context a Ctrl-C shut down
        if not (sigint.noted or not rclpy.ok()):
            raise
    finally:
        ignore_interrupts()
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)  # type: ignore[attr-defined]
        if node is not None:
            node.destroy_node()  # type: ignore[attr-defined]
        rclpy.try_shutdown()
        ignore_interrupts()   # try_shutdown gave SIGINT back to Python: the process ends now
    return 0


def _new_executor() -> object:
    """Return rclpy's single-threaded executor, made so its ``__del__`` always works."""
    from rclpy.executors import SingleThreadedExecutor

    class Executor(SingleThreadedExecutor):
        # Set in __init__; still None if that raised (a shut-down context). rclpy types it as
        # its guard condition, never None.
        _sigint_gc = None  # type: ignore[assignment]

    return Executor()


class _Sigint:
    """Python's SIGINT handler of :func:`run_node`: it notes the signal, never raises.

    Installed before ``rclpy.init``: rclpy's C handler (which shuts the context down and
    wakes the executor) chains to it. So no ``KeyboardInterrupt`` can cut a constructor or
    the node's destruction short, and a second SIGINT while shutting down does nothing.
    Off the main thread Python cannot install it: nothing changes there.
    """

    def __init__(self) -> None:
        """Install the handler (main thread only)."""
        import signal

        self.noted = False
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, self._handle)

    def _handle(self, signum: int, frame: object) -> None:
        self.noted = True


def ignore_interrupts() -> None:
    """Ignore SIGINT from now on (a process that is shutting down; main thread only)."""
    import signal

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


#: Longest text of a foreign error put into a ``[FATAL]`` line.
MAX_MESSAGE_CHARS = 400


def one_line(text: str) -> str:
    """``text`` as one line of at most :data:`MAX_MESSAGE_CHARS` characters."""
    flat = ' '.join(text.split())
    return flat if len(flat) <= MAX_MESSAGE_CHARS else flat[:MAX_MESSAGE_CHARS] + ' ...'


def rcl_message(err: BaseException) -> str:
    """Return the reason in an RCLError, without rcl's source locations (``, at src/x.c:12``)."""
    return one_line(re.sub(r',? at \S+\.c:\d+', '', str(err)))


def ros_arguments(args: list[str] | None) -> str:
    """Return the ``--ros-args ...`` part of ``args`` (or ``sys.argv``), quoted for a message."""
    import sys

    argv = list(sys.argv if args is None else args)
    cut = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    return one_line(repr(' '.join(argv[cut:])))


class BackgroundNode:
    """A node in a private rclpy context, spun by a daemon thread (the benchmarks' peers).

    Create the node's publishers and subscriptions on :attr:`node`, then call
    :meth:`spin_in_background`; :meth:`close` shuts executor, node and context down.
    """

    def __init__(self, name: str, namespace: str, domain_id: int) -> None:
        """Initialise the context and create the node and its executor (not yet spinning)."""
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, namespace=namespace, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self._thread: threading.Thread | None = None

    def spin_in_background(self) -> None:
        """Add the node to the executor and spin it in a daemon thread."""
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:  # noqa: B902 - shutdown races end the thread quietly
            pass

    def close(self) -> None:
        """Stop spinning, destroy the node and shut the context down."""
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)
        if self._thread is not None:
            self._thread.join(timeout=2.0)
