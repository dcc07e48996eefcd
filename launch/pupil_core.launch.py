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

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description():
    """Start pupil_core_bridge and detector in one namespace, sharing gaze_topic."""
    width = ParameterValue(LaunchConfiguration('image_width'), value_type=int)
    height = ParameterValue(LaunchConfiguration('image_height'), value_type=int)
    sim_time = ParameterValue(LaunchConfiguration('use_sim_time'), value_type=bool)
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
        DeclareLaunchArgument('frame_id', default_value='scene_camera',
                              description='header.frame_id of gaze (the scene camera)'),
        DeclareLaunchArgument('model_path', default_value='',
                              description="detector bundle ('' = the shipped one of the "
                                          'camera and model_dims)'),
        DeclareLaunchArgument('model_dims', default_value='3',
                              description='3: the 3D gaze mapper (gaze with depth); 2: the '
                                          '2D mapper (no depth)'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of both nodes and their topics'),
        DeclareLaunchArgument('gaze_topic', default_value='gaze',
                              description='gaze topic between bridge and detector'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='use /clock as ROS time (both nodes)'),
        DeclareLaunchArgument('overlay', default_value='false',
                              description='also start scene_overlay (the bridge then publishes '
                                          'the scene video; gaze and detections drawn on it)'),
        Node(
            package='gaze_object_detector', executable='pupil_core_bridge',
            name='pupil_core_bridge', namespace=LaunchConfiguration('namespace'),
            parameters=[{
                'use_sim_time': sim_time,
                'host': LaunchConfiguration('host'),
                'port': ParameterValue(LaunchConfiguration('port'), value_type=int),
                'min_confidence': ParameterValue(LaunchConfiguration('min_confidence'),
                                                 value_type=float),
                'frame_id': LaunchConfiguration('frame_id'),
                'image_width': width,
                'image_height': height,
                'publish_scene_video': ParameterValue(LaunchConfiguration('overlay'),
                                                      value_type=bool),
            }],
            remappings=[('gaze', LaunchConfiguration('gaze_topic'))],
            output='screen', emulate_tty=True,
        ),
        Node(
            package='gaze_object_detector', executable='detector',
            name='gaze_object_detector', namespace=LaunchConfiguration('namespace'),
            parameters=[{'model_path': LaunchConfiguration('model_path'),
                         'model_dims': ParameterValue(LaunchConfiguration('model_dims'),
                                                      value_type=int),
                         'image_width': width, 'image_height': height,
                         'use_sim_time': sim_time}],
            remappings=[('gaze', LaunchConfiguration('gaze_topic'))],
            output='screen', emulate_tty=True,
        ),
        Node(
            package='gaze_object_detector', executable='scene_overlay', name='scene_overlay',
            namespace=LaunchConfiguration('namespace'),
            parameters=[{'use_sim_time': sim_time}],
            remappings=[('gaze', LaunchConfiguration('gaze_topic'))],
            condition=IfCondition(LaunchConfiguration('overlay')),
            output='screen', emulate_tty=True,
        ),
    ])
