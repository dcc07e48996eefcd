"""vulture's allow-list: names used only from outside Python's view, each with its reason.

``test/test_vulture.py`` passes this file to vulture with the code; a name mentioned here
counts as used. Add a name only when something vulture cannot see uses it (an entry-point
string, a library's hook or callback, a field read by name), never to hide dead code.
"""

from gaze_object_detector.cli import entry, ros
from gaze_object_detector.data.simulate.simulation import Simulation
from gaze_object_detector.ros.lifecycle_detector import LifecycleGazeObjectDetector

# Console scripts: setup.py's entry_points name them as strings.
entry.gaze_object_detector
entry.lifecycle_detector
entry.pupil_core_bridge
entry.neon_bridge
entry.scene_overlay
# The `replay` console script: entry._run names it as 'gaze_object_detector.cli.ros:replay_main'.
ros.replay_main
# rclpy's LifecycleNode calls the transition callbacks by name.
LifecycleGazeObjectDetector.on_configure
LifecycleGazeObjectDetector.on_error
# A field of the simulation result that users read (docs/simulator.md lists it).
Simulation.dropouts
# Attributes that libraries read: warnings.showwarning (cli/run.py installs its one-line
# printer as the hook), Pillow's ImageDraw.fontmode (render/overlay.py), PyAV's
# stream.pix_fmt (ros/demo_overlay.py), the RTSP session's sdp that pupil-labs-realtime-api
# reads (test/test_bridges_neon.py's stand-in).
_.showwarning  # noqa: F821 - vulture's notation for an attribute of any object
_.fontmode  # noqa: F821
_.pix_fmt  # noqa: F821
_.sdp  # noqa: F821
# The parameter of warnings.showwarning's signature that cli/run.py's hook must keep.
file  # noqa: F821
