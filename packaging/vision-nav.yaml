# vision-nav default configuration (DESIGN §4). `vision-nav check-config` prints every field.
# After editing: `systemctl reload vision-nav` (SIGHUP); an invalid file is refused and the
# running config kept.
mode: optical_flow
firmware:
  type: ardupilot
camera:
  device: auto
  bus: uvc
  orientation: downward
  width: 640
  height: 480
  fps: 30
rangefinder:
  topology: companion
  driver: auto
  device: auto
mavlink:
  url: serial:/dev/ttyAMA0:921600
  system_id: 1
  fc_system_id: 1
  fc_component_id: 1
  flow_component_id: 198
  vio_component_id: 197
http:
  bind: 127.0.0.1
  port: 8080
  token_file: /etc/vision-nav/token
output_rate_hz: 20
flow_quality_min: 50
data_dir: /var/lib/vision-nav
