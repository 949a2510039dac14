mode: optical_flow
camera:
  device: auto
  bus: uvc
  orientation: auto
  width: 640
  height: 480
  fps: 30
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
  type: ardupilot
mavlink:
  url: serial:/dev/ttyAMA0:921600
  system_id: 1
  fc_system_id: 1
  fc_component_id: 1
  flow_component_id: 198
  vio_component_id: 197
imu:
  source: auto
  device: auto
http:
  bind: 127.0.0.1
  port: 8080
  token_file: /etc/vision-nav/token
output_rate_hz: 20
flow_quality_min: 50
data_dir: /var/lib/vision-nav
