"""Launch the Neon / Pupil Invisible bridge and the detector with the device's image size.

Usage::

    ros2 launch gaze_object_detector neon.launch.py address:=<Companion device IP>
    ros2 launch gaze_object_detector neon.launch.py address:=<IP> \
        image_width:=1088 image_height:=1080      # a Pupil Invisible

The scene camera is 1600 x 1200 on Neon and 1088 x 1080 on Pupil Invisible; the bridge
logs which one it found (and reports it in /diagnostics): give the detector that size. A
bundle trained at another resolution: see docs/bridges.md.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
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
        DeclareLaunchArgument('frame_id', default_value='scene_camera',
                              description='header.frame_id of gaze (the scene camera)'),
        DeclareLaunchArgument('model_path', default_value='',
                              description="detector bundle ('' = the shipped one of the "
                                          'camera and model_dims)'),
        DeclareLaunchArgument('model_dims', default_value='2',
                              description='2: heatmaps without depth (the Real-Time API '
                                          'gives none); 3 only with depth from elsewhere'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of both nodes and their topics'),
        DeclareLaunchArgument('gaze_topic', default_value='gaze',
                              description='gaze topic between bridge and detector'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='use /clock as ROS time (both nodes)'),
        DeclareLaunchArgument('overlay', default_value='false',
                              description='also start scene_overlay (and publish_scene_video: '
                                          'gaze and detections drawn on the scene video)'),
        Node(
            package='gaze_object_detector', executable='neon_bridge', name='neon_bridge',
            namespace=LaunchConfiguration('namespace'),
            parameters=[{
                'use_sim_time': ParameterValue(LaunchConfiguration('use_sim_time'),
                                               value_type=bool),
                'address': LaunchConfiguration('address'),
                'port': ParameterValue(LaunchConfiguration('port'), value_type=int),
                'discover': ParameterValue(LaunchConfiguration('discover'), value_type=bool),
                'publish_scene_video': ParameterValue(PythonExpression([
                    "'", LaunchConfiguration('publish_scene_video'), "'.lower() == 'true' or '",
                    LaunchConfiguration('overlay'), "'.lower() == 'true'"]), value_type=bool),
                'frame_id': LaunchConfiguration('frame_id'),
            }],
            remappings=[('gaze', LaunchConfiguration('gaze_topic'))],
            output='screen', emulate_tty=True,
        ),
        Node(
            package='gaze_object_detector', executable='detector',
            name='gaze_object_detector', namespace=LaunchConfiguration('namespace'),
            parameters=[{
                'use_sim_time': ParameterValue(LaunchConfiguration('use_sim_time'),
                                               value_type=bool),
                'model_path': LaunchConfiguration('model_path'),
                'model_dims': ParameterValue(LaunchConfiguration('model_dims'), value_type=int),
                'image_width': ParameterValue(LaunchConfiguration('image_width'),
                                              value_type=int),
                'image_height': ParameterValue(LaunchConfiguration('image_height'),
                                               value_type=int),
            }],
            remappings=[('gaze', LaunchConfiguration('gaze_topic'))],
            output='screen', emulate_tty=True,
        ),
        Node(
            package='gaze_object_detector', executable='scene_overlay', name='scene_overlay',
            namespace=LaunchConfiguration('namespace'),
            parameters=[{'use_sim_time': ParameterValue(LaunchConfiguration('use_sim_time'),
                                                        value_type=bool)}],
            remappings=[('gaze', LaunchConfiguration('gaze_topic'))],
            condition=IfCondition(LaunchConfiguration('overlay')),
            output='screen', emulate_tty=True,
        ),
    ])
