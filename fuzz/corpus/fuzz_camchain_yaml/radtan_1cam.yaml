%YAML 1.1
---
cam0:
  T_cam_imu:
    - [1.0, 0.0, 0.0, 0.0]
    - [0.0, 1.0, 0.0, -0.01]
    - [0.0, 0.0, 1.0, 0.03]
    - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: []
  camera_model: pinhole
  distortion_coeffs: [0.01, -0.002, 0.0005, -0.0001]
  distortion_model: radtan
  intrinsics: [200.0, 200.0, 159.5, 119.5]
  resolution: [320, 240]
  rostopic: /cam0/image_raw
  timeshift_cam_imu: 0.004
