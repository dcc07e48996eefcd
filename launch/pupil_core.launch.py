"""Launch the Pupil Core bridge and the detector with the same image size.

Usage::

    ros2 launch gaze_object_detector pupil_core.launch.py
    ros2 launch gaze_object_detector pupil_core.launch.py host:=<Pupil Capture machine> \
        image_width:=1280 image_height:=720 model_path:=/path/to/bundle_1280x720.npz
    ros2 launch gaze_object_detector pupil_core.launch.py model_dims:=2   # 2D gaze mapper

The bridge publishes ``gaze`` (PointStamped, scene pixels of an image_width x image_height
scene camera); the detector bins it relative to the same size. A bundle trained at another
resolution: see docs/bridges.md.
"""

from gaze_object_detector.ros.launch_parts import (bridge_arguments, bridge_detector, overlay,
                                                   PACKAGE, sim_time, typed)
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    """Start pupil_core_bridge and detector in one namespace, sharing gaze_topic."""
    return LaunchDescription([
        DeclareLaunchArgument('host', default_value='127.0.0.1',
                              description='machine running Pupil Capture or Service'),
        DeclareLaunchArgument('port', default_value='50020', description='Pupil Remote port'),
        DeclareLaunchArgument('min_confidence', default_value='0.6',
                              description='gaze below this confidence is published as NaN'),
        DeclareLaunchArgument('image_width', default_value='1280',
                              description='scene camera width (Pupil Capture world camera)'),
        DeclareLaunchArgument('image_height', default_value='720',
                              description='scene camera height'),
        *bridge_arguments('0', '0 (= 3): the 3D gaze mapper (its monocular distance is '
                               'near-constant: the 2D fallback answers then); 2: the 2D '
                               'mapper (no depth)',
                          'also start scene_overlay (the bridge then publishes the scene '
                          'video; gaze and detections drawn on it)'),
        Node(
            package=PACKAGE, executable='pupil_core_bridge',
            name='pupil_core_bridge', namespace=LaunchConfiguration('namespace'),
            parameters=[{
                'use_sim_time': sim_time(),
                'host': LaunchConfiguration('host'),
                'port': typed('port', int),
                'min_confidence': typed('min_confidence', float),
                'frame_id': LaunchConfiguration('frame_id'),
                'image_width': typed('image_width', int),
                'image_height': typed('image_height', int),
                'publish_scene_video': typed('overlay', bool),
            }],
            remappings=[('gaze', LaunchConfiguration('gaze_topic'))],
            output='screen', emulate_tty=True,
        ),
        bridge_detector(),
        overlay(),
    ])
