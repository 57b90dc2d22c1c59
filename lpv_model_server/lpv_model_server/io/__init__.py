"""Readers and writers of model-set files and reduced grid files.

* :func:`load_model_set` / :func:`save_model_set`: ``.npz`` and MATLAB
  ``.mat`` (v5/v7 via scipy, v7.3 via h5py) model sets; see
  :mod:`lpv_model_server.io.modelset_files` for the variables and stack orders.
* :func:`load_grid` / :func:`save_grid` / :func:`grid_id`: the versioned,
  checksummed grid file; see :mod:`lpv_model_server.io.grid_file`.
* :func:`model_set_hash`: SHA-256 of a model set's content, for provenance.

Nothing here ever unpickles, and every writer is atomic (temporary file, fsync,
rename).  Every defect of a file raises
:class:`~lpv_model_server.errors.ModelFileError` naming the file and the problem.
"""

from .grid_file import SCHEMA_VERSION, grid_id, load_grid, save_grid
from .hashing import model_set_hash
from .modelset_files import (
    FlutterPoint,
    StackAxis,
    load_flutter_points,
    load_mode_names,
    load_model_set,
    load_point_mode_names,
    load_stations,
    save_model_set,
)

__all__ = [
    "SCHEMA_VERSION",
    "FlutterPoint",
    "StackAxis",
    "grid_id",
    "load_flutter_points",
    "load_grid",
    "load_mode_names",
    "load_model_set",
    "load_point_mode_names",
    "load_stations",
    "model_set_hash",
    "save_grid",
    "save_model_set",
]
