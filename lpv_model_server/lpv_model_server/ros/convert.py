"""Conversion between library values and lpv_msgs messages (no node needed)."""

from __future__ import annotations

import array
import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time

from lpv_msgs.msg import GridInfo, ModeInfo, StateSpaceModel, WingTipResponse

from ..model import StateSpaceModel as Model
from ..schedule import LpvGrid, ScheduledModel
from ..serving import ModeSummary, TipResponse

__all__ = ["grid_info_msg", "model_to_msg", "msg_to_model", "response_to_msg"]

_SLOTS = ("a", "b", "e", "c", "d")


def _flat(x: np.ndarray) -> array.array[float]:
    # An array.array of type 'd' is what the generated message classes store, and assigning one
    # skips their per-element Python checks (the bulk of the conversion time otherwise).
    return array.array("d", np.ascontiguousarray(x, dtype=np.float64).reshape(-1).tobytes())


def model_to_msg(sched: ScheduledModel, *, status: int, grid_id: str, modes: list[ModeSummary],
                 stamp: Time | None = None, frame_id: str = "") -> StateSpaceModel:
    """A StateSpaceModel message (row-major matrices and slopes) from a scheduled model."""
    m = sched.model
    for key in _SLOTS:
        # A NaN or an infinity anywhere makes the sum non-finite (so does an overflow of the sum,
        # which refuses the message too: the safe side); half the cost of isfinite().all().
        if not (math.isfinite(float(np.sum(getattr(m, key)))) and math.isfinite(float(np.sum(sched.slopes[key])))):
            raise ValueError(f"non-finite entry in {key}: refusing to build a message")
    msg = StateSpaceModel()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.mach = float(sched.parameter)
    msg.n_states, msg.n_inputs = m.n_states, m.n_inputs
    msg.n_disturbances, msg.n_outputs = m.n_disturbances, m.n_outputs
    for key in _SLOTS:
        setattr(msg, key, _flat(getattr(m, key)))
        setattr(msg, f"d{key}_dmach", _flat(sched.slopes[key]))
    msg.state_names = list(m.state_names)
    msg.input_names = list(m.input_names)
    msg.disturbance_names = list(m.disturbance_names)
    msg.output_names = list(m.output_names)
    msg.lower_index, msg.upper_index, msg.weight = int(sched.lower), int(sched.upper), float(sched.weight)
    msg.modes = [ModeInfo(name=s.name, aligned_index=int(s.aligned_index), natural_frequency=s.natural_frequency,
                          damping_ratio=s.damping_ratio, unstable=s.unstable) for s in modes]
    msg.grid_id = grid_id
    msg.status = int(status)
    return msg


def msg_to_model(msg: StateSpaceModel) -> tuple[Model, dict[str, np.ndarray]]:
    """The model and its slopes from a StateSpaceModel message (validated like any model)."""
    n, nu, nw, ny = int(msg.n_states), int(msg.n_inputs), int(msg.n_disturbances), int(msg.n_outputs)
    shapes = {"a": (n, n), "b": (n, nu), "e": (n, nw), "c": (ny, n), "d": (ny, nu)}

    def arr(values: Any, key: str) -> np.ndarray:
        a = np.asarray(values, dtype=np.float64)
        if a.size != int(np.prod(shapes[key])):
            raise ValueError(f"field {key} has {a.size} values but (n, nu, nw, ny) = {(n, nu, nw, ny)} "
                             f"needs {int(np.prod(shapes[key]))}")
        return a.reshape(shapes[key])

    model = Model(arr(msg.a, "a"), arr(msg.b, "b"), arr(msg.c, "c"), arr(msg.d, "d"), arr(msg.e, "e"),
                  state_names=list(msg.state_names), input_names=list(msg.input_names),
                  disturbance_names=list(msg.disturbance_names), output_names=list(msg.output_names))
    slopes = {k: arr(getattr(msg, f"d{k}_dmach"), k) for k in _SLOTS}
    return model, slopes


def grid_info_msg(grid: LpvGrid, grid_id: str) -> GridInfo:
    """GridInfo from a loaded grid."""
    prov = grid.provenance
    return GridInfo(grid_id=grid_id, retained_mach=[float(v) for v in grid.parameter],
                    retained_modes=[int(m.aligned_index) for m in grid.modes if not m.rigid],
                    norm=str(prov.get("norm", "")), delta=float(prov.get("delta", 0.0) or 0.0),
                    sigma=float(prov.get("sigma", 0.0) or 0.0), provenance=json.dumps(prov, sort_keys=True))


def response_to_msg(resp: TipResponse, *, mach: float, excitation: str, dt: float,
                    stamp: Time | None = None, stations: Mapping[str, float] | None = None) -> WingTipResponse:
    """WingTipResponse (station-major, row-major arrays) from a computed response.

    ``stations`` (name -> spanwise position from the root, m; a grid's
    ``provenance["station_positions"]``) fills ``station_positions`` when it names every station
    of the response; otherwise that field stays empty.
    """
    for name in ("bending", "bending_rate", "torsion", "torsion_rate"):
        if not np.all(np.isfinite(getattr(resp, name))):
            raise ValueError(f"non-finite {name} response: refusing to build a message")
    msg = WingTipResponse()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.mach = float(mach)
    msg.excitation = excitation
    msg.dt = float(dt)
    msg.time = _flat(resp.time)
    msg.station_names = list(resp.stations)
    if stations and all(name in stations for name in resp.stations):
        msg.station_positions = [float(stations[name]) for name in resp.stations]
    else:
        msg.station_positions = []
    msg.bending, msg.bending_rate = _flat(resp.bending), _flat(resp.bending_rate)
    msg.torsion, msg.torsion_rate = _flat(resp.torsion), _flat(resp.torsion_rate)
    return msg
