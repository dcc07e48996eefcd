# Parameters of the gaze object detector node (gaze_object_detector/ros/detector_node.py).
# Use: ros2 run gaze_object_detector detector --ros-args --params-file detector.yaml
#  or: ros2 launch gaze_object_detector detector.launch.py params_file:=detector.yaml
# Floating-point parameters must be written with a decimal point (1.0, not 1).
# Every declared parameter is listed once, at its default; test/test_param_docs.py checks it.
# The commented-out ones default to the bundle's own value: set them only to override it.
/**/gaze_object_detector:
  ros__parameters:
    # Model bundle (.npz with its .sha256 beside it, written by the training command);
    # '' = the shipped bundle of the camera (image_width x image_height, model_dims).
    # Read-only.
    model_path: ''
    # With model_path '': 0 = what the camera's tracker gives (Pupil Invisible 2D, Neon and
    # Pupil Core 3D); 3 = the bundle for gaze with depth, 2 = without (Pupil Core's 2D
    # mapper). Read-only.
    model_dims: 0
    # With a 3D bundle: the 2D bundle that answers while the gaze has no usable depth (none,
    # or a constant one such as Pupil Core's monocular distance); '' = the shipped 2D bundle
    # of the 3D bundle's camera, 'none' = no fallback (samples without depth are dropped).
    # Read-only.
    fallback_model_path: ''
    # With model_path '': the folder of camera bundles (<stem>_<dims>d.npz); '' = the
    # shipped models/. Read-only.
    models_dir: ''
    # true: accept a bundle trained at another resolution than image_width x image_height
    # (gaze binned relative to the image, one warning); false: refuse it. Read-only.
    allow_resolution_mismatch: false
    # Scene image size in pixels. Default: the size the bundle was trained at; set them if
    # your scene camera differs (gaze is then binned relative to this size). Read-only.
    # image_width: 1088
    # image_height: 1080
    # detected = score > threshold (a score in [0, 1]); -1.0 = the bundle's stored threshold.
    threshold: -1.0
    # Flag filter: seconds the (smoothed, hysteresis) flag must hold "object" before the
    # published flag turns on, and "no object" before it turns off (0.0 .. 3600.0). Default:
    # the bundle's (its tau_s and hysteresis come from the bundle only, docs/node.md).
    # min_on_s: 0.0
    # min_off_s: 0.0
    # Evaluations per second of gaze-message time; 0.0 = at every valid gaze sample, else
    # 0.001 .. 10000.0.
    eval_rate_hz: 0.0
    # Minimum filled share of the window (0.0..1.0) before the first evaluation.
    min_fill: 1.0
    # A gap or backwards jump in message time longer than this (seconds) resets the window;
    # 0.0 = the window's length (T / 200 s). Smaller backwards steps drop the late sample.
    # Else at least 5 sample periods (5 / expected_rate_hz: 0.025 s at 200 Hz), at most 3600.
    reset_gap_s: 0.0
    # The tracker's gaze rate (1.0 .. 100000.0 Hz): /diagnostics compares the input rate and
    # the gaps between stamps with it; it also sets the shortest reset_gap_s.
    expected_rate_hz: 200.0
    # QoS: rclpy's standard overrides (gaze best effort, outputs reliable, depth 10), e.g.
    # qos_overrides./gaze.subscription.reliability: reliable (and .depth, .history);
    # qos_overrides./detections.publisher.depth: 100.
    # Also publish object_detected (Bool), object_score (Float32), object_bbox
    # (RegionOfInterest) and object_bbox_stamped (PolygonStamped) beside the stamped
    # detections (vision_msgs/Detection2DArray). Without vision_msgs installed they are
    # the only outputs and this must be true. Read-only.
    publish_legacy: false
    # Publish the window as a mono8 image on gaze_heatmap (for rqt_image_view).
    publish_heatmap: false
    # Evaluate and publish; also switchable with the enable service (std_srvs/SetBool).
    enabled: true
