# Description of the reduced LPV grid the server is using (published transient-local).

# Identifier of the grid file (its checksum).
string grid_id

# Retained scheduling-parameter points (Mach number, dimensionless), ascending.
float64[] retained_mach

# Aligned indices (0-based) of the modes kept by model reduction.
uint32[] retained_modes

# Norm used for the modal distance in alignment and gridding: "h2" or "hinf".
string norm

# Gridding tolerance delta of the grid reduction (dimensionless, relative).
float64 delta

# Shift sigma of the sigma-shifted norm (rad/s).
float64 sigma

# Provenance of the grid (source hash, settings, versions) as JSON text.
string provenance
