mode: off
camera:
  device: auto
  bus: uvc
  orientation: auto
  width: 320
  height: 240
  fps: 60
  mount_rotation:
    roll_deg: 0
    pitch_deg: 0
    yaw_deg: 0
rangefinder:
  topology: companion
  driver: auto
  device: auto
  baud: 115200
firmware:
  type: inav
mavlink:
  url: udp://127.0.0.1:14550
  system_id: 1
  fc_system_id: 1
  fc_component_id: 1
  flow_component_id: 198
  vio_component_id: 197
imu:
  source: auto
  device: auto
http:
  bind: 0.0.0.0
  port: 8080
  token_file: /etc/vision-nav/token
output_rate_hz: 20
flow_quality_min: 50
data_dir: /var/lib/vision-nav
