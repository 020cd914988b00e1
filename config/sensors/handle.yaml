# Handle board: three-axis force in each support handle; 12-bit over -1000..+1000 N, 100 Hz.
# Axes as paper 002, Fig. 6: x forwards, y vertically up, z lateral.
handle:
  ros__parameters:
    source: sim
    port: /dev/ttyUSB3
    baudrate: 460800
    channels:
      names: [left_fx, left_fy, left_fz, right_fx, right_fy, right_fz]
    calibration:
      gain: [0.4884004884004884, 0.4884004884004884, 0.4884004884004884,
             0.4884004884004884, 0.4884004884004884, 0.4884004884004884]
      offset: [-1000.0, -1000.0, -1000.0, -1000.0, -1000.0, -1000.0]
      sign: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    # A saturated channel (0 or 4095 counts) is out of range: one count inside full scale.
    range:
      min: [-999.5, -999.5, -999.5, -999.5, -999.5, -999.5]
      max: [999.5, 999.5, 999.5, 999.5, 999.5, 999.5]
    frame_ids: [handle_left, handle_right]
    health:
      stale_timeout_s: 0.1
      corruption_window_s: 1.0
      period_s: 0.2
