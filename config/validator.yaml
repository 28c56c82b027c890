# Default parameters of the mapval validator node (node name mapval_validator).
# The node reads its defaults from this file (so `ros2 run mapval_ros mapval_validator` and
# `mapval node` agree); pass your own with `--ros-args --params-file FILE`, or single
# values with `-p name:=value`. Parameters marked [run time] can be changed while the
# node runs; the others are read once at start. See docs/node.md.
mapval_validator:
  ros__parameters:
    # Road map: .osm, .osm.pbf, a Lanelet2 HD map (.osm) or a road index built by `mapval map index`.
    # "" = no map (ERROR "no map").
    map_file: ""
    # How map_file is read: auto (a .osm with type=lanelet relations is Lanelet2) | osm | lanelet2.
    map_format: auto
    # Segmentation labels: labelIds | trainIds (mono8/8UC1) | color (rgb8/bgr8, Cityscapes palette). [run time]
    label_encoding: labelIds
    # Labels that hide the ground behind them: ground (everything not flat ground) | paper. [run time]
    occluders: ground
    # Map-edge tolerance, m: error cells this near the map's road edge are not counted, as the map's own
    # edge error (offset, width) puts them there; 0 = the paper's metrics. A study's thresholds.yaml
    # sets the one its thresholds were calibrated with. [run time]
    edge_tolerance: 0.0
    # A frame whose fix has no map road centreline within this many metres is not judged (WARN, no
    # alarm): the map lacks the road the vehicle is on, or the fix is that far off. 15 m = the
    # localization's search radius (5 m GPS). A study's thresholds.yaml sets the one it fit with. [run time]
    coverage_radius_m: 15.0
    # Camera pose in the Cityscapes vehicle frame (ISO 8855: x forward, y left, z up; metres, radians).
    # The intrinsics come from camera_info. Defaults: the Cityscapes example calibration. [run time]
    camera: {x: 1.7, y: 0.1, z: 1.22, roll: 0.0, pitch: 0.038, yaw: -0.0195}
    # Bird's-eye-view grid in the vehicle frame (metres).
    bev: {x_min: 5.0, x_max: 40.0, half_width: 18.0, cell: 0.2}
    # Region of interest in the mask, as fractions of its height (rows top <= v/h < bottom),
    # and/or a mask image (non-zero = inside; "" = none). Cityscapes predictions: bottom 0.78 drops the hood.
    roi: {top: 0.0, bottom: 1.0, mask_file: ""}
    # A frame is validated at the pose of its stamp: the fix and heading stamped like it, else the two
    # around it (each within max_pose_age s) interpolated, else one within max_nearest_age s (keep it
    # below the frame interval, so a frame never takes the previous frame's fix). [run time]
    max_pose_age: 0.3
    max_nearest_age: 0.02
    # A frame whose fix or heading after its stamp has not arrived yet (topics are not ordered against
    # each other) waits at most this long for it; a frame with its pose never waits. [run time]
    pose_wait_s: 0.1
    # Two fixes implying more than max_speed_mps, or headings turning faster than max_yaw_rate (rad/s),
    # are not one trajectory (a replay jumping between places): no pose is taken across them. [run time]
    max_speed_mps: 70.0
    max_yaw_rate: 2.0
    # Map tiles: a frame is validated on the tile of its cell of the map's 100 m grid (docs/node.md); the
    # tiles of the cells a drive reaches within tile_prefetch_m are cut ahead. A cell whose tile has no
    # road is searched to tile_radius_m before its frames are said to have no map coverage.
    # The last 8 tiles stay in memory.
    tile_radius_m: 400.0
    tile_prefetch_m: 150.0
    # A frame whose view no tile in memory covers gets its tile cut at once; it waits at most this long
    # for the map file to open or for a cut already under way. [run time]
    tile_wait_s: 1.0
    # Alarms: a metric below warn/error is bad; raised after raise_k of the last window_n frames,
    # cleared after clear_m consecutive good frames. [run time]
    alarms:
      ios_warn: 0.85
      ios_error: 0.70
      iom_warn: 0.85
      iom_error: 0.70
      dice_warn: 0.85
      dice_error: 0.70
      raise_k: 3
      window_n: 5
      clear_m: 5
    # Inputs older than this (seconds, wall clock) are stale; statuses go STALE and are republished at 1 Hz. [run time]
    stale_timeout_s: 2.0
    # Overlays: ~/overlay (BEV) and ~/overlay_camera (camera view), rgb8; computed only while subscribed. [run time]
    publish_overlay: true
    publish_camera_overlay: true
    # Overlays for at most this many frames a second (0 = every frame): a 2048x1024 camera overlay costs
    # ~25 ms to draw and 6 MB to send, more than validating the frame; metrics stay at the full rate. [run time]
    overlay_max_hz: 5.0
    # Draw the camera overlay on the camera image (topic `image`, rgb8/bgr8, matched to the frame by stamp)
    # instead of on the label colours. Off by default: every image is 6 MB to receive even when no one looks.
    camera_image: false
    # How the camera image comes, in image_transport's terms: raw (`image`, sensor_msgs/Image) or compressed
    # (`image/compressed` after remapping `image`, sensor_msgs/CompressedImage, PNG or JPEG as compressed_image_transport
    # writes it; decoded only for the frames whose camera overlay is drawn).
    image_transport: raw
    # Frames waiting for the worker thread; when full the oldest is dropped (counted in frames_dropped).
    # 1 = always the latest frame only; 4 rides out a frame that waits for its fix (up to pose_wait_s)
    # and a stall of the machine together, at 30 Hz.
    frame_queue: 4
    # Localization correction: none | self. self = a dense search (radius correction_radius_m, m) on the incoming
    # segmentation around the tracked pose; the GPS offset is smoothed over time, ambiguous fixes are rejected,
    # frames are validated at the tracked pose and it is published on ~/corrected_fix. It pulls the map toward
    # the segmentation it checks: read docs/localization.md, "Self-correction in the node", before using it. [run time]
    correction: none
    correction_radius_m: 8.0
    # Subscription QoS: reliable | best_effort, and the queue depth (see docs/node.md on best-effort publishers).
    qos: {reliability: reliable, depth: 5}
