# Gyroscope board: pelvis, thighs, shanks, feet (paper 002), x, y, z each, segment-major;
# 16-bit signed over -2000..+2000 deg/s, 200 Hz (docs/contracts.md).
gyro:
  ros__parameters:
    source: sim                 # sim (plant/raw/gyro) or serial (port)
    port: /dev/ttyUSB2
    baudrate: 921600            # 52-byte frames at 200 Hz need more than 115200 baud
    segments: [pelvis, thigh_left, shank_left, foot_left, thigh_right, shank_right, foot_right]
    frame_ids: [pelvis, thigh_left, shank_left, foot_left, thigh_right, shank_right, foot_right]
    channels:
      names: [pelvis_x, pelvis_y, pelvis_z,
              thigh_left_x, thigh_left_y, thigh_left_z,
              shank_left_x, shank_left_y, shank_left_z,
              foot_left_x, foot_left_y, foot_left_z,
              thigh_right_x, thigh_right_y, thigh_right_z,
              shank_right_x, shank_right_y, shank_right_z,
              foot_right_x, foot_right_y, foot_right_z]
    calibration:                # (2000 / 32767) * pi / 180 rad/s per count
      gain: [0.0010652969463144809, 0.0010652969463144809, 0.0010652969463144809,
             0.0010652969463144809, 0.0010652969463144809, 0.0010652969463144809,
             0.0010652969463144809, 0.0010652969463144809, 0.0010652969463144809,
             0.0010652969463144809, 0.0010652969463144809, 0.0010652969463144809,
             0.0010652969463144809, 0.0010652969463144809, 0.0010652969463144809,
             0.0010652969463144809, 0.0010652969463144809, 0.0010652969463144809,
             0.0010652969463144809, 0.0010652969463144809, 0.0010652969463144809]
      offset: [0.0, 0.0, 0.0,
             0.0, 0.0, 0.0,
             0.0, 0.0, 0.0,
             0.0, 0.0, 0.0,
             0.0, 0.0, 0.0,
             0.0, 0.0, 0.0,
             0.0, 0.0, 0.0]
      sign: [1.0, 1.0, 1.0,
             1.0, 1.0, 1.0,
             1.0, 1.0, 1.0,
             1.0, 1.0, 1.0,
             1.0, 1.0, 1.0,
             1.0, 1.0, 1.0,
             1.0, 1.0, 1.0]
    # A saturated axis (+-2000 deg/s = +-34.91 rad/s) is out of range (a choice).
    range:
      min: [-34.9, -34.9, -34.9,
             -34.9, -34.9, -34.9,
             -34.9, -34.9, -34.9,
             -34.9, -34.9, -34.9,
             -34.9, -34.9, -34.9,
             -34.9, -34.9, -34.9,
             -34.9, -34.9, -34.9]
      max: [34.9, 34.9, 34.9,
             34.9, 34.9, 34.9,
             34.9, 34.9, 34.9,
             34.9, 34.9, 34.9,
             34.9, 34.9, 34.9,
             34.9, 34.9, 34.9,
             34.9, 34.9, 34.9]
    health:
      stale_timeout_s: 0.05     # 10 sample periods at 200 Hz
      corruption_window_s: 1.0
      period_s: 0.2
