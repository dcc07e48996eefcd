"""Launch the gaze object detector with a parameters file.

Usage::

    ros2 launch gaze_object_detector detector.launch.py
    ros2 launch gaze_object_detector detector.launch.py params_file:=/path/to/my.yaml \
        gaze_topic:=/eye_tracker/gaze namespace:=person1
    ros2 launch gaze_object_detector detector.launch.py use_sim_time:=true   # bag + --clock
    ros2 launch gaze_object_detector detector.launch.py overlay:=true   # + scene_overlay
"""

import os

from ament_index_python.packages import get_package_share_directory
from gaze_object_detector.ros.launch_parts import overlay, PACKAGE, sim_time
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    """Launch the detector with params_file, namespace, gaze_topic and use_sim_time."""
    default_params = os.path.join(get_package_share_directory(PACKAGE),
                                  'config', 'detector.yaml')
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='YAML file with the detector parameters'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the node and its topics'),
        DeclareLaunchArgument('gaze_topic', default_value='gaze',
                              description='gaze input topic (geometry_msgs/PointStamped)'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='use /clock (e.g. replay --clock) as ROS time'),
        DeclareLaunchArgument('overlay', default_value='false',
                              description='also start scene_overlay: gaze and detections drawn on '
                                          'scene_image (e.g. from replay --scene-video)'),
        Node(
            package=PACKAGE,
            executable='detector',
            name='gaze_object_detector',
            namespace=LaunchConfiguration('namespace'),
            parameters=[LaunchConfiguration('params_file'), {'use_sim_time': sim_time()}],
            remappings=[('gaze', LaunchConfiguration('gaze_topic'))],
            output='screen',
            emulate_tty=True,
        ),
        overlay(),
    ])
