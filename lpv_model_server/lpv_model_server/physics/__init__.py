"""Physics-based flexible-wing aircraft models: the built-in model-set generator and flutter solver.

* :func:`load_wing` / :class:`WingConfig` / :func:`list_presets` - the YAML wing description
  (presets ``gtm-like``, the default, and ``goland``), with optional :class:`LumpedMass` bodies
  (engines, stores) on the wing;
* :func:`generate_model_set` / :func:`assemble` - strip-theory aeroelastic LTI models of a clamped
  bending-torsion beam wing on a rigid aircraft (short period), one per Mach number;
* :func:`flutter_analysis` - p-k flutter solution with Theodorsen's function (with the state-space
  onset, per altitude of an envelope: :func:`flutter_by_altitude`);
  :func:`state_space_flutter` - the onset in the generated models (to check them against p-k);
* :func:`mode_names` / :func:`point_mode_names` - physical names of a generated model's modes
  ("torsion 1", "lag 3 of ..."), of one model or of every model of a set;
* :mod:`.unsteady` - the minimum-state approximation of the unsteady strip loads (the default);
* :func:`track_modes` - eigenvalues of the generated models followed over Mach;
* :mod:`.calibrate` - the offline calibration of the ``gtm-like`` preset (flutter onset and
  frequency crossing; its docstring records why those two parameters).
"""

from .analysis import TrackedModes, track_modes
from .beam import BeamModel, build_beam
from .config import AircraftConfig, Distribution, FlapConfig, LumpedMass, WingConfig, list_presets, load_wing
from .flutter import FlutterResult, StateSpaceOnset, flutter_analysis, flutter_by_altitude, state_space_flutter
from .generator import WingAssembly, assemble, build_model, generate_model_set, station_positions
from .naming import mode_names, point_mode_names

__all__ = [
    "AircraftConfig",
    "BeamModel",
    "Distribution",
    "FlapConfig",
    "FlutterResult",
    "LumpedMass",
    "StateSpaceOnset",
    "TrackedModes",
    "WingAssembly",
    "WingConfig",
    "assemble",
    "build_beam",
    "build_model",
    "flutter_analysis",
    "flutter_by_altitude",
    "generate_model_set",
    "list_presets",
    "load_wing",
    "mode_names",
    "point_mode_names",
    "state_space_flutter",
    "station_positions",
    "track_modes",
]
