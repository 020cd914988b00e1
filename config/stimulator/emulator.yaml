# The emulated RehaStim on a pseudo-terminal; point the stimulator's `port` at `link`.
# Run: ./fes run fes_stimulator stimulator_emulator --ros-args --params-file config/stimulator/emulator.yaml
stimulator_emulator:
  ros__parameters:
    protocol: sciencemode2
    link: /tmp/fes_stim_emulator
    fault:
      drop_acks: false
      ack_delay_s: 0.0
      corrupt_replies: false
      disconnect_s: 1.0
