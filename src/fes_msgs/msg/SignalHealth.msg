# The health of one measured signal (a joint angle, an insole, a gyroscope axis, a handle force).

uint8 FLAG_STALE = 1            # no sample within the configured time
uint8 FLAG_NAN = 2              # the last sample was NaN or infinite
uint8 FLAG_OUT_OF_RANGE = 4     # the last sample was outside its physiological range
uint8 FLAG_CORRUPTED = 8        # corrupted or dropped frames within the configured window
uint8 FLAG_DISCONNECTED = 16    # the acquisition board is not connected

string name                     # signal name, e.g. "knee_left"
uint8 flags                     # bitwise OR of FLAG_* (0 = healthy)
float64 age_s                   # time since the last valid sample, seconds (inf if none yet)
float64 last_value              # last valid value, SI units (NaN if none)
