# The state of the stimulator node and device, and what the device confirmed it delivers after the
# safety envelope (published on `stim/state`, latched, at every update period and on every change).

# device_state: the serial link and the device
uint8 DEVICE_DISCONNECTED = 0   # no serial port open (lifecycle unconfigured, or the port vanished)
uint8 DEVICE_CONNECTING = 1     # port open, handshake/initialisation in progress
uint8 DEVICE_READY = 2          # link up, device initialised, no output (lifecycle inactive or disarmed)
uint8 DEVICE_STIMULATING = 3    # channel list running (or its Stop not yet confirmed by the device)
uint8 DEVICE_FAULT = 4          # device error, missing acks or CRC errors; re-arm required

# envelope_state: the software safety envelope
uint8 ENVELOPE_DISARMED = 0     # no output until re-armed
uint8 ENVELOPE_TRACKING = 1     # following commands within limits and rate bounds
uint8 ENVELOPE_HOLDING = 2      # commands stopped: holding the last output briefly
uint8 ENVELOPE_RAMPING_DOWN = 3 # commands stopped: ramping every channel to zero
uint8 ENVELOPE_ESTOP = 4        # emergency stop latched: output zero, re-arm required
uint8 ENVELOPE_FAULT = 5        # fault latched: output zero, re-arm required

std_msgs/Header header
string protocol                 # "sciencemode1" or "sciencemode2"
string port                     # serial device path
uint8 device_state              # DEVICE_* above
uint8 envelope_state            # ENVELOPE_* above
bool armed                      # true once re-armed after start, e-stop or fault
float32[8] pulse_width_us       # pulse width per channel the device confirmed it delivers, microseconds
float32[8] current_ma           # current per channel the device confirmed it delivers, milliamperes
float32[8] current_density_ma_cm2 # rms current over electrode area per channel, mA/cm^2
string last_command_source      # source of the last accepted command
uint8 last_command_phase        # phase of the last accepted command
uint32 last_command_sequence    # sequence of the last accepted command
float64 command_age_s           # time since the last accepted command, seconds (inf if none)
string fault                    # text of the latched fault, empty if none
uint32 commands_received        # every StimulationCommand received
uint32 commands_rejected        # stale, wrong-phase, out-of-order or malformed commands
uint32 values_clamped           # channel values limited by the envelope (per channel, per command)
uint32 nonfinite_values         # NaN or infinite channel values replaced by zero
uint32 crc_errors               # replies that failed CRC/checksum or framing
uint32 missing_acks             # commands that got no ack in time
uint32 device_errors            # StimulationError packets and negative acks
uint32 reconnects               # successful reconnections to the port
uint32 packets_sent             # packets written to the serial port
# What the device confirmed (added after the fields above; old recordings lack them).
bool output_confirmed           # true: pulse_width_us/current_ma are what the device delivers (every packet
                                # that changes its output was answered); false while such a packet is
                                # unanswered or went missing: the device then delivers either these values
                                # or those of that packet (docs/contracts.md, "What the device confirmed")
uint32 unanswered_packets       # packets that change the output and still wait for the device's answer
bool io_limited                 # the device I/O process lowers the output on its own: this node is behind
                                # wall time (silence bound), stopped or gone
uint32 resends                  # packets written again because the device did not confirm them
# Who may command (added after the fields above; docs/contracts.md, "Command authority").
string authority_alarm          # a foreign publisher of stim/command or phase, or a lost supervisor; empty if none
bool supervisor_alive           # the supervisor's phase publisher asserts its liveliness (PHASE_QOS)
bool output_may_rise            # false: no channel may rise above what it is (a contested topic, or no
                                # live supervisor seen; the ceiling only falls until this is true again)
uint32 foreign_publishers       # publishers of stim/command or phase other than the configured nodes, now
uint32 phases_refused           # phase messages not followed while the phase publishers were contested
