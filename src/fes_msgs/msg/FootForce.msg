# Vertical ground reaction force under one foot from an insole, with its centre of pressure.

string side                     # "left" or "right"
float64 force_n                 # total vertical force, newtons (NaN = not measured)
float64 cop_x_m                 # centre of pressure, anterior-posterior, metres in the foot frame (NaN if no load)
float64 cop_y_m                 # centre of pressure, medio-lateral, metres in the foot frame (NaN if no load)
float64[] cell_forces_n         # force per sensing cell, newtons, in the order of the insole's configuration
