# One aeroelastic (or rigid-body) mode of the reduced LPV model at the current Mach.

# Mode name, e.g. "short_period", "wing_bending_1", "wing_torsion_1".
string name
# Index of the mode after modal alignment (stable across the Mach grid), 0-based.
uint32 aligned_index
# Undamped natural frequency (rad/s).
float64 natural_frequency
# Damping ratio (dimensionless; negative means the mode grows).
float64 damping_ratio
# True if the mode has a positive real part (unstable, e.g. past flutter onset).
bool unstable
