"""Gaze-based object detection (Weber, Fuhl, Zell and Kasneci, 2022) for ROS 2 Jazzy.

Pure modules (``heatmap``, ``recording``, ``labels``, ``simulate``) need only NumPy;
learning modules (``models``, ``bundle``, ``evaluation``) add scikit-learn and joblib;
only ``node`` / ``bag`` modules import rclpy / rosbags.
"""

__version__ = '0.1.0'
