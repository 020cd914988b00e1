# Insole board: three cells per foot (docs/contracts.md), 12-bit over 0..1000 N, 100 Hz.
insole:
  ros__parameters:
    source: sim
    port: /dev/ttyUSB1
    baudrate: 460800
    channels:
      names: [left_heel, left_first_metatarsal, left_fifth_metatarsal,
              right_heel, right_first_metatarsal, right_fifth_metatarsal]
    calibration:
      gain: [0.2442002442002442, 0.2442002442002442, 0.2442002442002442,
             0.2442002442002442, 0.2442002442002442, 0.2442002442002442]
      offset: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      sign: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    # A saturated cell (4095 counts = 1000 N) is out of range: its true load is unknown.
    range:
      min: [-1.0, -1.0, -1.0, -1.0, -1.0, -1.0]
      max: [999.7, 999.7, 999.7, 999.7, 999.7, 999.7]
    cells:                      # foot frame: x forward from the heel, y to the left, m
      x_m: [0.02, 0.17, 0.16, 0.02, 0.17, 0.16]
      y_m: [0.0, 0.03, -0.03, 0.0, -0.03, 0.03]
    min_load_n: 20.0
    health:
      stale_timeout_s: 0.1
      corruption_window_s: 1.0
      period_s: 0.2
    frame_id: foot
