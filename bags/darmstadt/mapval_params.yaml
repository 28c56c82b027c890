# Camera extrinsics of this bag (Cityscapes vehicle frame: x forward, y left, z up, origin on the
# ground below the rear axle; metres and radians). Load with: --ros-args --params-file <this file>
mapval_validator:
  ros__parameters:
    camera:
      x: 1.7
      y: 0.1
      z: 1.22
      roll: 0.0
      pitch: 0.038
      yaw: -0.0195
    label_encoding: labelIds
