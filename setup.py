"""Build script of the gaze_object_detector ament_python package."""

from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'gaze_object_detector'


def data_files_under(folder):
    """(share/<pkg>/<dir>, [files]) pairs for every file below ``folder``."""
    pairs = []
    for root, _dirs, files in os.walk(folder):
        paths = [os.path.join(root, f) for f in sorted(files)]
        if paths:
            pairs.append((os.path.join('share', package_name, root), paths))
    return pairs


def requirements(path):
    """Return the requirements in ``path`` (comments dropped): the cluster pins live there."""
    with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), path)) as fh:
        return [line.strip() for line in fh if line.strip() and not line.startswith('#')]


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml', 'README.md', *glob('requirements*.txt')]),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        *data_files_under('models'),
        *data_files_under('bags'),
    ],
    install_requires=['setuptools'],
    extras_require={'cluster': requirements('requirements-cluster.txt')},
    zip_safe=True,
    maintainer='gaze_object_detector maintainers',
    maintainer_email='maintainers@gaze-object-detector.invalid',
    description='Gaze-based object detection for ROS 2: detection flag and bounding box '
                'from gaze alone.',
    license='MIT',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'gaze-object-detector = gaze_object_detector.cli.entry:gaze_object_detector',
            'detector = gaze_object_detector.cli.entry:detector',
            'lifecycle_detector = gaze_object_detector.cli.entry:lifecycle_detector',
            'replay = gaze_object_detector.cli.entry:replay',
            'pupil_core_bridge = gaze_object_detector.cli.entry:pupil_core_bridge',
            'neon_bridge = gaze_object_detector.cli.entry:neon_bridge',
            'scene_overlay = gaze_object_detector.cli.entry:scene_overlay',
        ],
    },
)
