# Interpolated (gain-scheduled) linear model at one Mach number:
#   x' = A x + B u + E w,   y = C x + D u
# x: states, u: control inputs, w: disturbances (gust), y: outputs.
# The units of each entry are those of the named states, inputs, disturbances and
# outputs (SI: m, m/s, rad, rad/s, s); time derivatives are per second.

uint8 STATUS_OK=0       # Mach inside the envelope, model interpolated at the requested Mach
uint8 STATUS_CLAMPED=1  # Mach outside the envelope, clamped to the nearest edge
uint8 STATUS_HELD=2     # invalid or out-of-envelope input, last valid model held

std_msgs/Header header

# Scheduling parameter the model is evaluated at (Mach number, dimensionless).
float64 mach

# Dimensions: A is n_states x n_states, B n_states x n_inputs, E n_states x n_disturbances,
# C n_outputs x n_states, D n_outputs x n_inputs.
uint32 n_states
uint32 n_inputs
uint32 n_disturbances
uint32 n_outputs

# Matrices, row-major (element (i, j) at index i * n_cols + j).
float64[] a
float64[] b
float64[] e
float64[] c
float64[] d

# Slopes of the matrices with respect to Mach (per unit Mach), row-major, same shapes.
float64[] da_dmach
float64[] db_dmach
float64[] de_dmach
float64[] dc_dmach
float64[] dd_dmach

# Names of the states, inputs, disturbances and outputs (with units, e.g. "tip_bending [m]").
string[] state_names
string[] input_names
string[] disturbance_names
string[] output_names

# Bracketing grid points (0-based indices into the retained Mach points) and the
# interpolation weight in [0, 1]: model = (1 - weight) * lower + weight * upper.
uint32 lower_index
uint32 upper_index
float64 weight

# Modes of the model at this Mach (frequency in rad/s, damping ratio dimensionless).
lpv_msgs/ModeInfo[] modes

# Identifier of the grid file the model comes from (its checksum).
string grid_id

# One of the STATUS_* constants above.
uint8 status
