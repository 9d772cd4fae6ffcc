# Parameters of the vision node (ros2 run vtrack_ros vision --ros-args --params-file vision.yaml).
# Every parameter is declared with a description and a range; a bad value stops the node at
# start with the parameter named.
vision:
  ros__parameters:
    # colour | bright | dark | aruco
    method: colour
    # colour: HSV box in OpenCV units (H 0-180, S and V 0-255); H low > high wraps around red.
    # The default takes the simulated red sphere (rgb about (220, 30, 30)) with its shading.
    hsv_low: [170.0, 100.0, 40.0]
    hsv_high: [10.0, 255.0, 255.0]
    # bright / dark: grey level above / below which a pixel belongs to the target
    threshold: 128
    # blob checks: area [px] and roundness (1: disc, 0.95: square, 0.5: 2:1 ellipse)
    min_area: 10.0
    max_area: 200000.0
    min_circularity: 0.5
    # aruco: predefined dictionary and marker id (-1: any, the largest or nearest one)
    aruco_dictionary: DICT_4X4_50
    aruco_id: -1
    # search window around the constant-velocity prediction, full image as fall-back
    use_window: true
    window_scale: 1.5       # half size in target radii, plus the predicted displacement
    min_window: 24.0        # least half size [px]
    max_misses: 5           # frames without the target before the prediction is dropped
    # map the feature through camera_info's distortion (K, D -> P); off for the simulation
    undistort: false
    # image subscription: best_effort matches any publisher; reliable needs a reliable one
    image_reliability: best_effort
    queue_depth: 1                  # the newest frame only: a node that fell behind skips the backlog
    publish_debug_image: false
    diagnostics_period: 1.0
