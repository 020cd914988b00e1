# Example channel map and patient limits of the stimulator node (docs/contracts.md, "Stimulation
# channels"): module A (channels 1-4) drives the left leg, module B (channels 5-8) the right.
# The limits are an EXAMPLE from paper 002's sessions (quadriceps 320 us in ON, hamstrings and
# gluteal 250 us, current 110 mA); set them per patient from the palpation tests.
# Run: ./fes run fes_stimulator stimulator --ros-args --params-file config/stimulator/channels.yaml
stimulator:
  ros__parameters:
    protocol: sciencemode2           # sciencemode1 (RehaStim 1) or sciencemode2 (RehaStim 2)
    port: /dev/ttyUSB0               # or the emulator's link, e.g. /tmp/fes_stim_emulator
    autostart: false                 # true: configure at start, activate once the link is up
    channel_muscles: [quadriceps_left, hamstrings_left, gluteal_left, none,
                      quadriceps_right, hamstrings_right, gluteal_right, none]
    max_pulse_width_us: [320.0, 250.0, 250.0, 0.0, 320.0, 250.0, 250.0, 0.0]
    max_current_ma: [110.0, 110.0, 110.0, 0.0, 110.0, 110.0, 110.0, 0.0]
    # Electrode areas (example: 9 x 10 cm over quadriceps, 5 x 10 cm elsewhere), cm^2.
    electrode_area_cm2: [90.0, 50.0, 50.0, 50.0, 90.0, 50.0, 50.0, 50.0]
    frequency_hz: 20.0               # channel list period t1 = 50 ms
    update_period_s: 0.01            # envelope/link timer (commands are written at once)
    command_max_age_s: 0.1
    clock_stall_s: 0.5
    current_density_warning_ma_cm2: 2.0
    envelope:                        # rises at most this fast (at most the device maximum in 0.1 s)
      max_rise_pulse_width_us_s: 2000.0   # 0 -> 320 us takes at least 0.16 s
      max_rise_current_ma_s: 500.0        # 0 -> 110 mA at least 0.22 s
      max_rise_charge_nc_s: 200000.0      # charge per pulse: 0 -> 320 us x 110 mA at least 0.18 s
    command_max_sequence_step: 100   # a bigger sequence step of one source is refused
    authority:                       # docs/contracts.md, "Command authority"
      controller_node: controller    # the only node obeyed on stim/command (in this namespace)
      supervisor_node: supervisor    # the only node followed on phase
      reaction: refuse               # another publisher: refuse (no rise) or fault (latch FAULT)
    timeout:
      command_timeout_s: 0.1         # 10 control periods at 100 Hz
      hold_s: 0.5
      ramp_down_s: 2.0
    link:                            # the device I/O process (guardian), on the wall clock
      ack_timeout_s: 0.2
      max_consecutive_errors: 3
      keepalive_s: 0.3               # the output again (stopped, SM2: Watchdog) if nothing else
      stop_retry_s: 0.1              # an unconfirmed Stop is written again this often
      reconnect_backoff_initial_s: 0.25
      reconnect_backoff_max_s: 4.0
    guardian:
      heartbeat_timeout_s: 0.2       # then: is the node stopped? (SIGSTOP: ramp down, Stop)
      orphan_ramp_s: 0.4             # node stopped or gone: ramp to zero, then Stop
      realtime_priority: 20          # SCHED_FIFO, so a loaded machine cannot starve the device I/O
                                     # (needs CAP_SYS_NICE or an rtprio limit; else logged, normal)
