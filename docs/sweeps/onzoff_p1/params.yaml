# Sit-down tuning of onzoff: 20 trials drawn from seed 0 (arm share, arm reaction, spasticity, strengths) of p1_paper002_female
# command: ./fes run fes_bringup tune_sit_down --strategy onzoff --profile p1_paper002_female --trials 20 --candidates 64 --output docs/sweeps/onzoff_p1 --quiet
# written 2026-12-17 23:41 UTC; git 4c92fe02bb23 (uncommitted changes: true); trials ran on local Ray, 2 worker processes, loopback only
# machine: AMD EPYC, 2 cores, 24 GiB RAM, Linux 6.18.44-fc-v2836, Python 3.11.7
# search: Optuna 5.1.0 TPE with constraints, 64 candidates in 002's ranges: sit_down.unlock_knee_deg 0..10, sit_down.seat_knee_deg 80..90, onzoff.max_velocity_deg_s 110..130, onzoff.ox_low_deg -10..0, onzoff.ox_high_deg 90..100, onzoff.zone_width_deg_s 30..70
# objective: mean knee angular velocity at seat contact (faster knee), deg/s; constraint: every trial seated with knee re-extension <= 5 deg
# paper 002 (the parameter file), candidate 0: sit_down.unlock_knee_deg 10, sit_down.seat_knee_deg 80, onzoff.max_velocity_deg_s 120, onzoff.ox_low_deg -10, onzoff.ox_high_deg 100, onzoff.zone_width_deg_s 70
#   same trials: 140.2 +- 15.3 deg/s (worst 169.6), seated 20/20, largest re-extension 5.0 deg, knee end velocity 26.1 deg/s, peak seat force 1596 N (fails the constraint)
#   20 other trials (seed 1): 143.2 +- 13.8 deg/s (worst 165.1), seated 20/20, largest re-extension 6.3 deg, knee end velocity 28.7 deg/s, peak seat force 1629 N
# tuned, candidate 61: sit_down.unlock_knee_deg 9, sit_down.seat_knee_deg 87, onzoff.max_velocity_deg_s 124, onzoff.ox_low_deg -9.5, onzoff.ox_high_deg 96, onzoff.zone_width_deg_s 61
#   same trials: 118.6 +- 10.9 deg/s (worst 133.0), seated 20/20, largest re-extension 4.5 deg, knee end velocity 11.7 deg/s, peak seat force 1464 N
#   20 other trials (seed 1): 119.7 +- 9.3 deg/s (worst 131.6), seated 20/20, largest re-extension 4.8 deg, knee end velocity 12.7 deg/s, peak seat force 1529 N
#
# Load: ./fes run fes_control controller --ros-args --params-file docs/sweeps/onzoff_p1/params.yaml
/**:
  ros__parameters:
    channel_muscles: ["quadriceps_left", "hamstrings_left", "gluteal_left", "none", "quadriceps_right", "hamstrings_right", "gluteal_right", "none"]
    fallback_ramp_down_s: 1.5
    kec:
      left:
        flexion_threshold_deg: 10.0
        gluteal_us: 250.0
        hysteresis_deg: 3.0
        quadriceps_high_us: 320.0
        quadriceps_low_us: 250.0
      right:
        flexion_threshold_deg: 10.0
        gluteal_us: 250.0
        hysteresis_deg: 3.0
        quadriceps_high_us: 320.0
        quadriceps_low_us: 250.0
    onoff:
      left:
        exit_knee_deg: 70.0
        exit_ramp_s: 0.0
        gluteal_ramp_s: 1.0
        gradient_1_s: -2.0
        hamstrings_unlock_s: 0.0
        hamstrings_unlock_us: 250.0
        ox_deg: 100.0
        quadriceps_off_us: 0.0
        quadriceps_on_us: 320.0
        release_s: 0.2
      right:
        exit_knee_deg: 70.0
        exit_ramp_s: 0.0
        gluteal_ramp_s: 1.0
        gradient_1_s: -2.0
        hamstrings_unlock_s: 0.0
        hamstrings_unlock_us: 250.0
        ox_deg: 100.0
        quadriceps_off_us: 0.0
        quadriceps_on_us: 320.0
        release_s: 0.2
    onzoff:
      left:
        buckle1_ramp_s: 0.5
        gluteal_us: 250.0
        hamstrings_max_us: 250.0
        hamstrings_min_us: 0.0
        max_velocity_deg_s: 124.0  # tuned (file given: 120.0)
        ox_high_deg: 96.0  # tuned (file given: 100.0)
        ox_low_deg: -9.5  # tuned (file given: -10.0)
        quadriceps_max_us: 320.0
        quadriceps_min_us: 0.0
        zone_above_fraction: 0.0
        zone_width_deg_s: 61.0  # tuned (file given: 70.0)
      right:
        buckle1_ramp_s: 0.5
        gluteal_us: 250.0
        hamstrings_max_us: 250.0
        hamstrings_min_us: 0.0
        max_velocity_deg_s: 124.0  # tuned (file given: 120.0)
        ox_high_deg: 96.0  # tuned (file given: 100.0)
        ox_low_deg: -9.5  # tuned (file given: -10.0)
        quadriceps_max_us: 320.0
        quadriceps_min_us: 0.0
        zone_above_fraction: 0.0
        zone_width_deg_s: 61.0  # tuned (file given: 70.0)
    open_loop:
      left:
        ramp_time_s: 2.0
      right:
        ramp_time_s: 2.0
    pid:
      left:
        gluteal_us: 250.0
        kd_us_s_per_deg: 0.5
        ki_us_per_deg_s: 4.0
        knee_setpoint_deg: 5.0
        kp_us_per_deg: 8.0
        quadriceps_base_us: 250.0
        quadriceps_max_us: 320.0
        quadriceps_min_us: 150.0
      right:
        gluteal_us: 250.0
        kd_us_s_per_deg: 0.5
        ki_us_per_deg_s: 4.0
        knee_setpoint_deg: 5.0
        kp_us_per_deg: 8.0
        quadriceps_base_us: 250.0
        quadriceps_max_us: 320.0
        quadriceps_min_us: 150.0
    sit_down:
      left:
        ramp_down_s: 0.5
        seat_knee_deg: 87.0  # tuned (file given: 80.0)
        unlock_knee_deg: 9.0  # tuned (file given: 10.0)
      right:
        ramp_down_s: 0.5
        seat_knee_deg: 87.0  # tuned (file given: 80.0)
        unlock_knee_deg: 9.0  # tuned (file given: 10.0)
    sit_down_strategy: "onzoff"
    stand_up:
      left:
        gluteal_max_us: 250.0
        gluteal_ramp_start_s: 1.0
        quadriceps_max_us: 320.0
        ramp_time_s: 2.0
      right:
        gluteal_max_us: 250.0
        gluteal_ramp_start_s: 1.0
        quadriceps_max_us: 320.0
        ramp_time_s: 2.0
    standing_strategy: "pid"
    stimulation:
      left:
        gluteal_current_ma: 110.0
        hamstrings_current_ma: 110.0
        quadriceps_current_ma: 110.0
      right:
        gluteal_current_ma: 110.0
        hamstrings_current_ma: 110.0
        quadriceps_current_ma: 110.0
