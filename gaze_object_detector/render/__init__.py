"""Pictures for people: scene images as arrays and JPEG, and the overlay drawn on them (Pillow).

:mod:`.codec` converts between ``sensor_msgs`` pixel layouts (bgr8, rgb8, mono8), RGB
arrays and JPEG; :mod:`.overlay` draws gaze, box, flag and score with Pillow;
:mod:`.pairing` pairs scene frames, gaze and detections by stamp (pure, no Pillow). No
rclpy here: the nodes in ``ros/`` convert messages and call these.
"""
