# Time response of the interpolated reduced model to a named excitation, at each wing
# sensor station.

std_msgs/Header header

# Mach number the response was computed at (dimensionless).
float64 mach

# Excitation name: "impulse", "step" or "one_minus_cosine_gust".
string excitation

# Sample interval (s).
float64 dt

# Sample times (s), n_samples entries.
float64[] time

# Sensor stations: names and spanwise positions from the wing root (m), n_stations entries.
string[] station_names
float64[] station_positions

# Per station, flattened row-major (n_stations x n_samples):
# element (station k, sample j) at index k * n_samples + j.
# Bending deflection (m).
float64[] bending
# Bending rate (m/s).
float64[] bending_rate
# Torsion angle (rad).
float64[] torsion
# Torsion rate (rad/s).
float64[] torsion_rate
