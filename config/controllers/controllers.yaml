# The controllers of paper 002 (Poboroniuc et al.), one table per leg (002 III.C: "the
# parameters for left and right controllers have been tuned separately"), with the example
# values of 002 (Figs. 4 and 7, III.B) where the paper gives one. Read by the controller node
# (--params-file) and by batch runs (fes_control.controllers.factory.read_parameter_files).
# "/**" so that the supervisor node reads the same sit_down thresholds as the controllers.
/**:
  ros__parameters:
    # docs/contracts.md channel map: module A the left leg, module B the right leg.
    channel_muscles: ['quadriceps_left', 'hamstrings_left', 'gluteal_left', 'none',
                      'quadriceps_right', 'hamstrings_right', 'gluteal_right', 'none']
    standing_strategy: 'pid'      # 'pid' (002 UK tests) or 'kec' (002 German tests)
    sit_down_strategy: 'onzoff'   # 'open_loop', 'onoff' or 'onzoff'
    # sensor fault while sitting down: time of the open-loop ramp of every channel to zero, s
    # (chosen)
    fallback_ramp_down_s: 1.5
    # Pulse amplitude per muscle (constant; pulse width modulates force, 002 II.C).
    stimulation:
      left:
        # quadriceps pulse amplitude, mA, constant (002 III.A: 110 mA)
        quadriceps_current_ma: 110.0
        # hamstrings pulse amplitude, mA, constant (002 III.A: 110 mA)
        hamstrings_current_ma: 110.0
        # gluteal pulse amplitude, mA, constant (002 III.A: 110 mA)
        gluteal_current_ma: 110.0
      right:
        quadriceps_current_ma: 110.0
        hamstrings_current_ma: 110.0
        gluteal_current_ma: 110.0
    # Standing up: open-loop quadriceps ramp, gluteal ramp towards its end (002 II.D).
    stand_up:
      left:
        # time of the quadriceps ramp from the hand-over level to its maximum, s (002 II.D gives no
        # value; chosen)
        ramp_time_s: 2.0
        # quadriceps pulse width at the end of the ramp, us (002 III.B: 320 us)
        quadriceps_max_us: 320.0
        # gluteal pulse width at the end of the ramp, us (002 III.B: 250 us)
        gluteal_max_us: 250.0
        # time after the start at which the gluteal ramp begins; it ends with the quadriceps ramp
        # (002 II.D: "towards the end of the standing up phase"), s
        gluteal_ramp_start_s: 1.0
      right:
        ramp_time_s: 2.0
        quadriceps_max_us: 320.0
        gluteal_max_us: 250.0
        gluteal_ramp_start_s: 1.0
    # Standing: PID on the knee angle (002 II.D, UK tests after [25]; gains chosen).
    pid:
      left:
        # knee angle the PID holds, deg flexion (chosen: near full extension)
        knee_setpoint_deg: 5.0
        # proportional gain, us per deg
        kp_us_per_deg: 8.0
        # integral gain, us per (deg s)
        ki_us_per_deg_s: 4.0
        # derivative gain on knee velocity, us per deg/s
        kd_us_s_per_deg: 0.5
        # quadriceps pulse width at zero error and zero integral, us
        quadriceps_base_us: 250.0
        # lowest quadriceps pulse width while standing, us
        quadriceps_min_us: 150.0
        # highest quadriceps pulse width while standing, us (002 III.B: 320 us)
        quadriceps_max_us: 320.0
        # gluteal pulse width, constant while standing, us (002 III.B: 250 us)
        gluteal_us: 250.0
      right:
        knee_setpoint_deg: 5.0
        kp_us_per_deg: 8.0
        ki_us_per_deg_s: 4.0
        kd_us_s_per_deg: 0.5
        quadriceps_base_us: 250.0
        quadriceps_min_us: 150.0
        quadriceps_max_us: 320.0
        gluteal_us: 250.0
    # Standing: Knee Extension Controller (002 II.D, German tests after [10]).
    kec:
      left:
        # knee flexion above which the quadriceps go to the high level, deg
        flexion_threshold_deg: 10.0
        # the quadriceps return to the low level below threshold - hysteresis, deg
        hysteresis_deg: 3.0
        # quadriceps pulse width while the knee is extended, us
        quadriceps_low_us: 250.0
        # quadriceps pulse width while the knee flexes, us (002 III.B: 320 us)
        quadriceps_high_us: 320.0
        # gluteal pulse width, constant while standing, us (002 III.B: 250 us)
        gluteal_us: 250.0
      right:
        flexion_threshold_deg: 10.0
        hysteresis_deg: 3.0
        quadriceps_low_us: 250.0
        quadriceps_high_us: 320.0
        gluteal_us: 250.0
    # Sitting down, every strategy: ONZOFF points A and B, On/Off points B and C.
    sit_down:
      left:
        # knee angle at which the knees count as unlocked and Buckle2 starts, deg (002: ONZOFF
        # point A and On/Off point B, 0-10 deg; Figs. 4, 7: 10 deg)
        unlock_knee_deg: 10.0
        # knee angle at which SitDown starts, deg (002: ONZOFF point B 80-90 deg, Fig. 7: 80 deg;
        # On/Off point C 70-90 deg)
        seat_knee_deg: 80.0
        # time of the SitDown ramp of every channel to zero, s (002 gives no value; chosen)
        ramp_down_s: 0.5
      right:
        unlock_knee_deg: 10.0
        seat_knee_deg: 80.0
        ramp_down_s: 0.5
    # Sitting down, strategy /1/: open-loop ramp of every channel to zero.
    open_loop:
      left:
        # time of the ramp of every channel from the standing level to zero, s (002 II.D strategy
        # /1/ gives no value; chosen)
        ramp_time_s: 2.0
      right:
        ramp_time_s: 2.0
    # Sitting down, strategy /2/: On/Off switching line (002 Fig. 4 values).
    onoff:
      left:
        # knee angle where the switching line crosses zero velocity, deg (002: point A, 90-100 deg;
        # Fig. 4: 100 deg)
        ox_deg: 100.0
        # gradient of the switching line, 1/s (002: -1.8 to -2.2; Fig. 4: -2)
        gradient_1_s: -2.0
        # quadriceps pulse width in the On region, us (002 III.B: 320 us)
        quadriceps_on_us: 320.0
        # quadriceps pulse width in the Off region, us (002: minimum, 0)
        quadriceps_off_us: 0.0
        # time for the quadriceps to fall from the standing level to the Off level at the start of
        # sitting down, s (002 gives no value; chosen)
        release_s: 0.2
        # hamstrings pulse width of the optional unlock pulse, us (002 III.B: 250 us)
        hamstrings_unlock_us: 250.0
        # duration of the optional hamstrings unlock pulse, s (0 = none)
        hamstrings_unlock_s: 0.0
        # time of the open-loop gluteal ramp to zero, s (002 gives no value; chosen)
        gluteal_ramp_s: 1.0
        # knee angle where the controller exits and every channel ramps to zero, deg (002:
        # point C, 70-90 deg; Fig. 4: 70 deg); at most sit_down.seat_knee_deg
        exit_knee_deg: 70.0
        # time of the ramp to zero from C, s (0: switched off, 002 III.A: "as sitting is
        # approached ... the stimulation is switched off")
        exit_ramp_s: 0.0
      right:
        ox_deg: 100.0
        gradient_1_s: -2.0
        quadriceps_on_us: 320.0
        quadriceps_off_us: 0.0
        release_s: 0.2
        hamstrings_unlock_us: 250.0
        hamstrings_unlock_s: 0.0
        gluteal_ramp_s: 1.0
        exit_knee_deg: 70.0
        exit_ramp_s: 0.0
    # Sitting down, strategy /3/: ONZOFF (002 Fig. 7 and III.B values).
    onzoff:
      left:
        # Buckle1 ramp time (quadriceps and gluteal down, hamstrings up), s (002: "in a set time";
        # no value given, chosen)
        buckle1_ramp_s: 0.5
        # maximum knee angular velocity of the switching curve, deg/s (002: point C, 110-130 deg/s;
        # Fig. 7: 120)
        max_velocity_deg_s: 120.0
        # lower Ox intersection of the switching curve, deg (002: point D, -10..0 deg; Fig. 7: -10)
        ox_low_deg: -10.0
        # upper Ox intersection of the switching curve, deg (002: point E, 90-100 deg; Fig. 7: 100)
        ox_high_deg: 100.0
        # width of the ZONE in the velocity direction, deg/s (002: Zw, 30-70 deg/s, upper end for
        # spastic patients; Fig. 7: 70)
        zone_width_deg_s: 70.0
        # share of the zone above the switching curve (0: zone below the curve, 0.5: centred, 1:
        # above; 002 does not say, chosen 0)
        zone_above_fraction: 0.0
        # quadriceps pulse width in ON, us (002 III.B: 320 us)
        quadriceps_max_us: 320.0
        # quadriceps pulse width in OFF and at the end of Buckle1, us (002: minimum)
        quadriceps_min_us: 0.0
        # hamstrings pulse width in OFF and at the end of Buckle1, us (002 III.B: 250 us)
        hamstrings_max_us: 250.0
        # hamstrings pulse width in ON, us (002: minimum)
        hamstrings_min_us: 0.0
        # gluteal pulse width, constant in Buckle2, us (002 III.B: 250 us)
        gluteal_us: 250.0
      right:
        buckle1_ramp_s: 0.5
        max_velocity_deg_s: 120.0
        ox_low_deg: -10.0
        ox_high_deg: 100.0
        zone_width_deg_s: 70.0
        zone_above_fraction: 0.0
        quadriceps_max_us: 320.0
        quadriceps_min_us: 0.0
        hamstrings_max_us: 250.0
        hamstrings_min_us: 0.0
        gluteal_us: 250.0
