"""lpv_model_server: LPV models of flexible-wing aircraft.

The ROS-free numerical core (this package's top level) implements the method of
Al-Jiboory, Zhu, Swei, Su and Nguyen, "LPV modeling of a flexible wing aircraft
using modal alignment and adaptive gridding methods", Aerospace Science and
Technology 66 (2017) 92-102: modal canonical form, sigma-shifted H2 / Hinf
norms, modal alignment (Algorithm 1), adaptive grid step size determination
(Algorithm 2), composite modal cost analysis, and the online linear schedule.
Importing it never imports rclpy.
"""

from .errors import (
    AlignmentError,
    ConvergenceError,
    DimensionError,
    EnvelopeError,
    GridError,
    InvalidValueError,
    LpvError,
    ModalFormError,
    ModelFileError,
)
from .model import ModelSet, StateSpaceModel
from .schedule import LpvGrid, ModeDescriptor, ScheduledModel

__version__ = "0.1.0"

__all__ = [
    "__version__",
    "AlignmentError",
    "ConvergenceError",
    "DimensionError",
    "EnvelopeError",
    "GridError",
    "InvalidValueError",
    "LpvError",
    "ModalFormError",
    "ModelFileError",
    "ModelSet",
    "StateSpaceModel",
    "LpvGrid",
    "ModeDescriptor",
    "ScheduledModel",
]
