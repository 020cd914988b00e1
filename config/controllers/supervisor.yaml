# The phase supervisor (fes_control.supervisor.state_machine). Its per-leg sit-down thresholds
# (sit_down.<leg>.*) come from controllers.yaml: pass both files.
supervisor:
  ros__parameters:
    # standing up ends when both knees are at or below this flexion, deg (002 II.D: "until standing
    # upright is achieved"; chosen at the unlock angle of Fig. 7)
    upright_knee_deg: 10.0
    # a knee sample older than this is stale, s (10 periods of the 100 Hz goniometer)
    sensor_timeout_s: 0.1
    # lowest plausible knee angle, deg (hyperextension beyond it is a sensor fault)
    knee_min_deg: -20.0
    # highest plausible knee angle, deg
    knee_max_deg: 140.0
    # time in STANDING before the automatic calibration, s (the knees are straight when STANDING
    # starts, the hips and trunk still settling; chosen)
    calibration_delay_s: 1.0
    # standing up that has not straightened both knees within this time is abandoned: alarm and
    # closed-loop sit-down, s (chosen: the 2 s ramp and 3 s more at its maximum; must exceed the
    # stand-up ramp time)
    stand_up_timeout_s: 5.0
