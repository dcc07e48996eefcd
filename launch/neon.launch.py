"""Launch the Neon / Pupil Invisible bridge and the detector with the device's image size.

Usage::

    ros2 launch gaze_object_detector neon.launch.py address:=<Companion device IP>
    ros2 launch gaze_object_detector neon.launch.py address:=<IP> \
        image_width:=1088 image_height:=1080      # a Pupil Invisible

The scene camera is 1600 x 1200 on Neon and 1088 x 1080 on Pupil Invisible; the bridge
logs which one it found (and reports it in /diagnostics): give the detector that size. The
size picks the bundle too (``model_dims`` 0): Neon's 3D one, whose 2D sibling answers while
the gaze has no usable depth (no eye state streamed), Pupil Invisible's 2D one. A bundle
trained at another resolution: see docs/bridges.md.
"""

from gaze_object_detector.ros.launch_parts import (bridge_arguments, bridge_detector, overlay,
                                                   PACKAGE, sim_time, typed)
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description():
    """Start neon_bridge and detector in one namespace, sharing gaze_topic."""
    return LaunchDescription([
        DeclareLaunchArgument('address', default_value='',
                              description="Companion device address ('' needs discover)"),
        DeclareLaunchArgument('port', default_value='8080',
                              description='Real-Time API HTTP port'),
        DeclareLaunchArgument('discover', default_value='false',
                              description='find the device by mDNS'),
        DeclareLaunchArgument('publish_scene_video', default_value='false',
                              description='also publish the scene camera on scene_image'),
        DeclareLaunchArgument('image_width', default_value='1600',
                              description='detector image width: 1600 Neon, 1088 Invisible'),
        DeclareLaunchArgument('image_height', default_value='1200',
                              description='detector image height: 1200 Neon, 1080 Invisible'),
        *bridge_arguments('0', "0: what the device gives: Neon 3D (the bridge's eye-state "
                               'vergence depth; without eye state the 2D fallback answers), '
                               'Pupil Invisible 2D (no depth); 2 or 3 forces',
                          'also start scene_overlay (and publish_scene_video: gaze and '
                          'detections drawn on the scene video)'),
        Node(
            package=PACKAGE, executable='neon_bridge', name='neon_bridge',
            namespace=LaunchConfiguration('namespace'),
            parameters=[{
                'use_sim_time': sim_time(),
                'address': LaunchConfiguration('address'),
                'port': typed('port', int),
                'discover': typed('discover', bool),
                'publish_scene_video': ParameterValue(PythonExpression([
                    "'", LaunchConfiguration('publish_scene_video'), "'.lower() == 'true' or '",
                    LaunchConfiguration('overlay'), "'.lower() == 'true'"]), value_type=bool),
                'frame_id': LaunchConfiguration('frame_id'),
            }],
            remappings=[('gaze', LaunchConfiguration('gaze_topic'))],
            output='screen', emulate_tty=True,
        ),
        bridge_detector(),
        overlay(),
    ])
