"""What the launch files in ``launch/`` share: common arguments and the nodes they all start.

``detector.launch.py`` starts the detector from a parameters file; ``pupil_core.launch.py``
and ``neon.launch.py`` start a bridge and the detector with the bridge's image size. All
three can add ``scene_overlay``. Imported by the launch files only (it needs ``launch`` and
``launch_ros``, which ``ros2 launch`` brings).
"""

from __future__ import annotations

from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

PACKAGE = 'gaze_object_detector'


def typed(name: str, value_type: type) -> ParameterValue:
    """Return the launch argument ``name`` as a parameter of ``value_type`` (int, float, bool)."""
    return ParameterValue(LaunchConfiguration(name), value_type=value_type)


def sim_time() -> ParameterValue:
    """Return ``use_sim_time``, which every launch file passes to every node it starts."""
    return typed('use_sim_time', bool)


def bridge_arguments(model_dims: str, model_dims_description: str,
                     overlay_description: str) -> list[DeclareLaunchArgument]:
    """Return the arguments of a bridge launch file after the bridge's own ones.

    ``model_dims`` picks the shipped bundle (with ``model_path`` empty): its default and
    description, like ``overlay``'s, depend on the tracker.
    """
    return [
        DeclareLaunchArgument('frame_id', default_value='scene_camera',
                              description='header.frame_id of gaze (the scene camera)'),
        DeclareLaunchArgument('model_path', default_value='',
                              description="detector bundle ('' = the shipped one of the "
                                          'camera and model_dims)'),
        DeclareLaunchArgument('model_dims', default_value=model_dims,
                              description=model_dims_description),
        DeclareLaunchArgument('fallback_model_path', default_value='',
                              description='with a 3D bundle: the 2D bundle that answers while '
                                          "the gaze has no usable depth ('' = the shipped one "
                                          "of the camera, 'none' = no fallback)"),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of both nodes and their topics'),
        DeclareLaunchArgument('gaze_topic', default_value='gaze',
                              description='gaze topic between bridge and detector'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='use /clock as ROS time (both nodes)'),
        DeclareLaunchArgument('overlay', default_value='false',
                              description=overlay_description),
    ]


def bridge_detector() -> Node:
    """Return the detector of a bridge launch file (the bridge's image size, the bundle)."""
    return Node(
        package=PACKAGE, executable='detector',
        name='gaze_object_detector', namespace=LaunchConfiguration('namespace'),
        parameters=[{
            'use_sim_time': sim_time(),
            'model_path': LaunchConfiguration('model_path'),
            'model_dims': typed('model_dims', int),
            'fallback_model_path': LaunchConfiguration('fallback_model_path'),
            'image_width': typed('image_width', int),
            'image_height': typed('image_height', int),
        }],
        remappings=[('gaze', LaunchConfiguration('gaze_topic'))],
        output='screen', emulate_tty=True,
    )


def overlay() -> Node:
    """Return ``scene_overlay`` in the launch file's namespace, started with ``overlay:=true``."""
    return Node(
        package=PACKAGE, executable='scene_overlay', name='scene_overlay',
        namespace=LaunchConfiguration('namespace'),
        parameters=[{'use_sim_time': sim_time()}],
        remappings=[('gaze', LaunchConfiguration('gaze_topic'))],
        condition=IfCondition(LaunchConfiguration('overlay')),
        output='screen', emulate_tty=True,
    )
