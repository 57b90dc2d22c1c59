"""The on-board serving logic, free of ROS: input validation, policies, staleness, responses.

The ROS node (:mod:`lpv_model_server.ros.node`) is a thin shell around
:class:`ModelServer`: it converts each Mach message to a float, calls
:meth:`ModelServer.update`, and converts the :class:`ServedModel` it gets back
to messages.  Everything that decides *what* is published lives here and is
tested without rclpy.

Policies
--------
* ``out_of_envelope="clamp"``: a Mach outside the envelope is evaluated at the
  nearest edge (status CLAMPED); ``"hold"``: the last valid model is kept
  (status HELD).
* Invalid input (NaN, +-inf, negative) always holds the last valid model.
  Before the first valid input nothing is served.
* ``publish="on_change"`` publishes when Mach moved by more than ``deadband``
  since the last publication (or the status changed); ``"rate"`` publishes the
  latest model on a timer.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidValueError
from .schedule import LpvGrid, ScheduledModel
from .simulate import forced_response, impulse_response, one_minus_cosine_gust, step_response, time_grid

__all__ = [
    "STATUS_CLAMPED",
    "STATUS_HELD",
    "STATUS_OK",
    "ModeSummary",
    "ModelServer",
    "ServedModel",
    "TipResponse",
    "mode_summary",
    "tip_response",
]

STATUS_OK = 0
STATUS_CLAMPED = 1
STATUS_HELD = 2

Excitation = Literal["impulse", "step", "gust"]


@dataclass(frozen=True)
class ModeSummary:
    """Natural frequency (rad/s), damping ratio and stability of one modal block."""

    name: str
    aligned_index: int
    natural_frequency: float
    damping_ratio: float
    unstable: bool


@dataclass(frozen=True)
class ServedModel:
    """What the server decided for one input.

    Attributes
    ----------
    scheduled : ScheduledModel or None
        The model to publish (the held one when ``status`` is HELD); None before any valid input.
    status : int
        STATUS_OK, STATUS_CLAMPED or STATUS_HELD.
    reason : str
        Empty when OK; otherwise why the input was clamped or held.
    """

    scheduled: ScheduledModel | None
    status: int
    reason: str


def mode_summary(grid: LpvGrid, scheduled: ScheduledModel) -> list[ModeSummary]:
    """Frequency and damping of each block of the interpolated model (rigid block: its least-damped pole)."""
    a = scheduled.model.a
    out = []
    o = 0
    for mode in grid.modes:
        blk = a[o:o + mode.size, o:o + mode.size]
        lam = np.linalg.eigvals(blk)
        k = int(np.argmax(lam.real))
        z = complex(lam[k])
        wn = abs(z)
        zeta = -z.real / wn if wn > 0 else 1.0
        out.append(ModeSummary(mode.name, max(mode.aligned_index, 0), float(wn), float(zeta), bool(z.real > 0)))
        o += mode.size
    return out


class ModelServer:
    """Decides the served model for each Mach input.

    Parameters
    ----------
    grid : LpvGrid
    out_of_envelope : {"clamp", "hold"}, keyword-only
    deadband : float, keyword-only
        Mach change below which ``on_change`` publication is suppressed.
    """

    def __init__(self, grid: LpvGrid, *, out_of_envelope: Literal["clamp", "hold"] = "clamp",
                 deadband: float = 0.0) -> None:
        self.grid = grid
        self.set_policy(out_of_envelope)
        self.set_deadband(deadband)
        self.last: ScheduledModel | None = None
        self.last_published_mach: float | None = None
        self.last_published_status: int | None = None

    def set_policy(self, policy: str) -> None:
        """Change the out-of-envelope policy ("clamp" or "hold")."""
        if policy not in ("clamp", "hold"):
            raise InvalidValueError(f"out_of_envelope policy {policy!r}; expected 'clamp' or 'hold'")
        self.out_of_envelope = policy

    def set_deadband(self, deadband: float) -> None:
        """Change the on-change deadband (Mach, >= 0)."""
        if not (math.isfinite(deadband) and deadband >= 0):
            raise InvalidValueError(f"deadband {deadband} must be a finite number >= 0")
        self.deadband = float(deadband)

    def update(self, mach: float) -> ServedModel:
        """Validate one Mach input and return the model to serve."""
        if not math.isfinite(mach) or mach < 0:
            return self._hold(f"invalid Mach {mach!r} (must be finite and >= 0)")
        lo, hi = self.grid.envelope
        if not lo <= mach <= hi:
            if self.out_of_envelope == "hold":
                return self._hold(f"Mach {mach:g} outside the envelope [{lo:g}, {hi:g}]")
            sched = self.grid.evaluate(mach, out_of_envelope="clamp")
            self.last = sched
            return ServedModel(sched, STATUS_CLAMPED, f"Mach {mach:g} outside the envelope [{lo:g}, {hi:g}], "
                               f"clamped to {sched.parameter:g}")
        sched = self.grid.evaluate(mach)
        self.last = sched
        return ServedModel(sched, STATUS_OK, "")

    def _hold(self, reason: str) -> ServedModel:
        return ServedModel(self.last, STATUS_HELD, reason + ("; holding the last valid model" if self.last else
                                                            "; no valid model yet"))

    def should_publish(self, served: ServedModel) -> bool:
        """On-change policy: publish when Mach moved by more than the deadband or the status changed."""
        if served.scheduled is None:
            return False
        mach = served.scheduled.parameter
        changed = (self.last_published_mach is None or served.status != self.last_published_status
                   or abs(mach - self.last_published_mach) > self.deadband)
        return changed

    def mark_published(self, served: ServedModel) -> None:
        """Record a publication (for the on-change policy)."""
        if served.scheduled is not None:
            self.last_published_mach = served.scheduled.parameter
            self.last_published_status = served.status


_STATION = re.compile(r"^(bend|torsion|bend_rate|torsion_rate)_(.+)$")


@dataclass(frozen=True)
class TipResponse:
    """Responses at every sensor station: arrays (n_stations, n_samples) in m, m/s, rad, rad/s."""

    time: NDArray[np.float64]
    stations: tuple[str, ...]
    bending: NDArray[np.float64]
    bending_rate: NDArray[np.float64]
    torsion: NDArray[np.float64]
    torsion_rate: NDArray[np.float64]


def tip_response(scheduled: ScheduledModel, *, excitation: Excitation, horizon: float, dt: float,
                 input_name: str | None = None, gust_amplitude: float = 1.0, gust_duration: float = 0.5) -> TipResponse:
    """Responses of the interpolated model at every station to one excitation.

    Stations are found from output names ``bend_<s>``, ``torsion_<s>``,
    ``bend_rate_<s>``, ``torsion_rate_<s>``.  ``impulse`` and ``step`` act on
    ``input_name`` (default: the first disturbance, else the first control
    input); ``gust`` is a 1-cosine vertical gust on the first disturbance.
    """
    model = scheduled.model
    t = time_grid(horizon, dt)
    names = list(model.input_names) + list(model.disturbance_names)
    if excitation == "gust":
        if not model.n_disturbances:
            raise InvalidValueError("a gust excitation needs a disturbance input")
        w = one_minus_cosine_gust(t, amplitude=gust_amplitude, duration=gust_duration)
        y = forced_response(model, t, w=np.column_stack([w] + [np.zeros_like(w)] * (model.n_disturbances - 1)))
    elif excitation in ("impulse", "step"):
        chan = input_name or (model.disturbance_names[0] if model.n_disturbances else model.input_names[0])
        if chan not in names:
            raise InvalidValueError(f"input {chan!r} not among {names}")
        fn = impulse_response if excitation == "impulse" else step_response
        y = fn(model, t, inputs="all")[:, :, names.index(chan)]
    else:
        raise InvalidValueError(f"excitation {excitation!r}; expected 'impulse', 'step' or 'gust'")
    groups: dict[str, dict[str, int]] = {}
    for k, name in enumerate(model.output_names):
        mt = _STATION.match(name)
        if mt:
            kind, station = mt.groups()
            if kind in ("bend", "torsion") and station.startswith("rate_"):
                continue
            groups.setdefault(station, {})[kind] = k
    stations = tuple(s for s, g in groups.items() if len(g) == 4)
    pick = {kind: np.array([y[:, groups[s][kind]] for s in stations]).reshape(len(stations), t.size)
            for kind in ("bend", "bend_rate", "torsion", "torsion_rate")}
    return TipResponse(t, stations, pick["bend"], pick["bend_rate"], pick["torsion"], pick["torsion_rate"])
