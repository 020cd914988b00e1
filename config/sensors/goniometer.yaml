# Goniometer board: electrogoniometers at hip, knee and ankle, both legs (paper 002).
# Calibration per docs/contracts.md: value = sign * (gain * counts + offset);
# 16-bit unsigned counts over -pi..+pi rad, 100 Hz.
goniometer:
  ros__parameters:
    source: sim                 # sim (plant/raw/goniometer) or serial (port)
    port: /dev/ttyUSB0
    baudrate: 460800
    channels:
      names: [hip_left, knee_left, ankle_left, hip_right, knee_right, ankle_right]
    calibration:
      gain: [9.587526218325454e-05, 9.587526218325454e-05, 9.587526218325454e-05,
             9.587526218325454e-05, 9.587526218325454e-05, 9.587526218325454e-05]
      offset: [-3.141592653589793, -3.141592653589793, -3.141592653589793,
               -3.141592653589793, -3.141592653589793, -3.141592653589793]
      sign: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    # Plausible angles, rad (a choice: hip -30..130 deg, knee -20..150 deg, ankle -60..60 deg).
    range:
      min: [-0.52, -0.35, -1.05, -0.52, -0.35, -1.05]
      max: [2.27, 2.62, 1.05, 2.27, 2.62, 1.05]
    health:
      stale_timeout_s: 0.1      # 10 sample periods at 100 Hz
      corruption_window_s: 1.0
      period_s: 0.2
    velocity_filter:
      num_taps: 7               # delay 3.5 samples = 35 ms at 100 Hz
      cutoff_hz: 27.5           # paper 002: 25-30 Hz
    zero:
      max_correction_deg: 20.0
    frame_id: ''
