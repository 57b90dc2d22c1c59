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

Input health
------------
:class:`InputMonitor` watches the input stream itself: *stale* when no input
arrived for longer than a timeout, *stuck* when the same finite value (bit for
bit) keeps arriving for longer than another timeout; real air data carries
sensor noise, so an exactly repeated value means a frozen source.
:func:`health` combines this with the served model into a :class:`Health`
(level, message, condition), and the node publishes a diagnostic at once
whenever :attr:`Health.key` changes, besides its periodic heartbeat.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidValueError
from .schedule import LpvGrid, ScheduledModel
from .simulate import forced_response, impulse_response, one_minus_cosine_gust, step_response, time_grid

__all__ = [
    "INPUT_STALE",
    "INPUT_STUCK",
    "STATUS_CLAMPED",
    "STATUS_HELD",
    "STATUS_OK",
    "Health",
    "InputMonitor",
    "InputRate",
    "LoadedGrid",
    "ModeSummary",
    "ModelServer",
    "PointMonitor",
    "ServedModel",
    "TipResponse",
    "all_finite",
    "check_servable",
    "health",
    "input_flags",
    "load_servable_grid",
    "mode_summary",
    "parameter_unit",
    "signal_unit",
    "station_positions",
    "tip_response",
]

STATUS_OK = 0
STATUS_CLAMPED = 1
STATUS_HELD = 2
#: Bits of ``StateSpaceModel.input_flags``: the input stream is stale / stuck.
INPUT_STALE = 1
INPUT_STUCK = 2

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
    condition : str
        Machine-readable cause: ``"ok"``, ``"clamped"``, ``"held_invalid"`` (NaN, inf or negative
        input) or ``"held_out_of_envelope"`` (hold policy).
    """

    scheduled: ScheduledModel | None
    status: int
    reason: str
    condition: str = "ok"


def _least_stable_eigenvalue(a: NDArray[np.float64], rows: list[list[float]], o: int, size: int) -> complex:
    """The eigenvalue of largest real part of the diagonal block ``a[o:o+size, o:o+size]`` (closed
    form for 1x1 and 2x2, the served case, on ``rows``, ``a`` as Python floats: the same IEEE
    arithmetic as on NumPy scalars, without their per-operation overhead)."""
    if size == 1:
        return complex(rows[o][o])
    if size == 2:
        # lambda = tr/2 +- sqrt((tr/2)^2 - det): the roots of the characteristic polynomial.
        (a00, a01), (a10, a11) = rows[o][o:o + 2], rows[o + 1][o:o + 2]
        half = 0.5 * (a00 + a11)
        disc = half * half - (a00 * a11 - a01 * a10)
        if disc < 0:
            return complex(half, math.sqrt(-disc))
        return complex(half + math.sqrt(disc))
    lam = np.linalg.eigvals(a[o:o + size, o:o + size])
    return complex(lam[int(np.argmax(lam.real))])


def mode_summary(grid: LpvGrid, scheduled: ScheduledModel) -> list[ModeSummary]:
    """Frequency and damping of each block of the interpolated model (rigid block: its least-damped pole).

    Each named by :attr:`.LpvGrid.mode_labels` (the source's names, or ``"mode k (w rad/s)"``).
    """
    a = scheduled.model.a
    rows: list[list[float]] = a.tolist()
    out = []
    o = 0
    for mode, name in zip(grid.modes, grid.mode_labels, strict=True):
        z = _least_stable_eigenvalue(a, rows, o, mode.size)
        wn = abs(z)
        zeta = -z.real / wn if wn > 0 else 1.0
        out.append(ModeSummary(name, max(mode.aligned_index, 0), float(wn), float(zeta), bool(z.real > 0)))
        o += mode.size
    return out


Point = float | Sequence[float]


def _label(axis: str) -> str:
    return "Mach" if axis == "mach" else axis


class ModelServer:
    """Decides the served model for each input point (Mach on a 1-D Mach grid).

    Parameters
    ----------
    grid : LpvGrid
        1-D or N-D; a point is one value per axis, in the grid's axis order.
    out_of_envelope : {"clamp", "hold"}, keyword-only
    deadband : float, keyword-only
        Change below which ``on_change`` publication is suppressed: in Mach on the ``mach`` axis;
        on every other axis the same fraction of its envelope span as ``deadband`` is of the Mach
        span (of its own span on a grid without a Mach axis).
    """

    def __init__(self, grid: LpvGrid, *, out_of_envelope: Literal["clamp", "hold"] = "clamp",
                 deadband: float = 0.0) -> None:
        self.grid = grid
        self.names = grid.parameter_names
        self.bounds = grid.bounds
        #: Whether every point of the envelope has a Mach value >= 0 (or there is no Mach axis).
        self.mach_nonnegative = all(lo >= 0 for n, (lo, _) in zip(self.names, self.bounds, strict=True)
                                    if n == "mach")
        self.set_policy(out_of_envelope)
        self.set_deadband(deadband)
        self.last: ScheduledModel | None = None
        self.last_published_point: tuple[float, ...] | None = None
        self.last_published_status: int | None = None
        self.last_published_flags: int | None = None

    def set_policy(self, policy: str) -> None:
        """Change the out-of-envelope policy ("clamp" or "hold")."""
        if policy not in ("clamp", "hold"):
            raise InvalidValueError(f"out_of_envelope policy {policy!r}; expected 'clamp' or 'hold'")
        self.out_of_envelope = policy

    def set_deadband(self, deadband: float) -> None:
        """Change the on-change deadband (Mach, >= 0; see the class)."""
        if not (math.isfinite(deadband) and deadband >= 0):
            raise InvalidValueError(f"deadband {deadband} must be a finite number >= 0")
        self.deadband = float(deadband)
        spans = {n: hi - lo for n, (lo, hi) in zip(self.names, self.bounds, strict=True)}
        ref = spans.get("mach", 1.0) or 1.0
        self.deadbands = tuple(self.deadband if n == "mach" else self.deadband * spans[n] / ref for n in self.names)

    def _point(self, point: Point) -> tuple[float, ...]:
        if isinstance(point, (int, float)):
            return (float(point),)
        return tuple(float(v) for v in point)

    def evaluate(self, point: Point) -> ServedModel:
        """The decision for one input point on its own (no held model: ``scheduled`` is None where
        :meth:`update` would hold).  What the GetModel service answers."""
        values = self._point(point)
        if (self.mach_nonnegative and len(values) == len(self.names)
                and all(lo <= v <= hi for v, (lo, hi) in zip(values, self.bounds, strict=True))):
            # Inside the envelope, so finite (and a Mach value >= 0): the usual input, checked at once.
            return ServedModel(self.grid.evaluate(values), STATUS_OK, "", "ok")
        if len(values) != len(self.names):
            return ServedModel(None, STATUS_HELD, f"{len(values)} values for the axes {list(self.names)}",
                               "held_invalid")
        bad = [f"{_label(n)} {v!r}" for n, v in zip(self.names, values, strict=True)
               if not math.isfinite(v) or (n == "mach" and v < 0)]
        if bad:
            rule = " and >= 0" if "mach" in self.names else ""
            return ServedModel(None, STATUS_HELD, f"invalid {', '.join(bad)} (must be finite{rule})", "held_invalid")
        outside = [f"{_label(n)} {v:g} outside the envelope [{lo:g}, {hi:g}]"
                   for n, v, (lo, hi) in zip(self.names, values, self.bounds, strict=True) if not lo <= v <= hi]
        if outside:
            if self.out_of_envelope == "hold":
                return ServedModel(None, STATUS_HELD, ", ".join(outside), "held_out_of_envelope")
            sched = self.grid.evaluate(values, out_of_envelope="clamp")
            to = ", ".join(f"{v:g}" for v in sched.point)
            return ServedModel(sched, STATUS_CLAMPED, f"{', '.join(outside)}, clamped to {to}", "clamped")
        return ServedModel(self.grid.evaluate(values), STATUS_OK, "", "ok")

    def update(self, point: Point) -> ServedModel:
        """Validate one input point and return the model to serve (the last valid one held when
        :meth:`evaluate` has none)."""
        served = self.evaluate(point)
        if served.scheduled is None:
            return self._hold(served.reason, served.condition)
        self.last = served.scheduled
        return served

    def _hold(self, reason: str, condition: str) -> ServedModel:
        return ServedModel(self.last, STATUS_HELD, reason + ("; holding the last valid model" if self.last else
                                                            "; no valid model yet"), condition)

    def should_publish(self, served: ServedModel, flags: int = 0) -> bool:
        """On-change policy: publish when a parameter moved by more than its deadband, or the status
        or the input flags (:data:`INPUT_STALE`, :data:`INPUT_STUCK`) changed."""
        if served.scheduled is None:
            return False
        last = self.last_published_point
        if last is None or served.status != self.last_published_status or flags != self.last_published_flags:
            return True
        return any(abs(v - w) > db for v, w, db in zip(served.scheduled.point, last, self.deadbands, strict=True))

    def mark_published(self, served: ServedModel, flags: int = 0) -> None:
        """Record a publication (for the on-change policy)."""
        if served.scheduled is not None:
            self.last_published_point = served.scheduled.point
            self.last_published_status = served.status
            self.last_published_flags = flags


class InputMonitor:
    """Staleness and stuck-value detection on the input stream (times in seconds, any monotonic clock).

    Parameters
    ----------
    staleness_timeout : float
        Input age (s) beyond which the stream is stale; also stale before the first input.
    stuck_timeout : float
        The stream is stuck when one finite value has been repeated exactly, by two or more
        inputs, over longer than this (s); 0 disables the check.
    """

    def __init__(self, *, staleness_timeout: float, stuck_timeout: float) -> None:
        for name, v in (("staleness_timeout", staleness_timeout), ("stuck_timeout", stuck_timeout)):
            if not (math.isfinite(v) and v >= 0):
                raise InvalidValueError(f"{name} {v} must be a finite number >= 0")
        self.staleness_timeout = float(staleness_timeout)
        self.stuck_timeout = float(stuck_timeout)
        self.last_time: float | None = None
        self._run_value = math.nan
        self._run_start = 0.0
        self._run_count = 0

    def observe(self, value: float, t: float) -> None:
        """Record one input ``value`` received at time ``t``."""
        self.last_time = t
        if math.isfinite(value) and value == self._run_value:
            self._run_count += 1
        else:
            self._run_value, self._run_start, self._run_count = value, t, 1

    def age(self, t: float) -> float | None:
        """Seconds since the last input at time ``t`` (None before any input)."""
        return None if self.last_time is None else t - self.last_time

    def stale(self, t: float) -> bool:
        """True before the first input and when the last one is older than the staleness timeout."""
        age = self.age(t)
        return age is None or age > self.staleness_timeout

    def stuck(self) -> bool:
        """True while the latest inputs repeat one finite value over more than the stuck timeout."""
        return (self.stuck_timeout > 0 and self._run_count >= 2 and self.last_time is not None
                and self.last_time - self._run_start > self.stuck_timeout)


def all_finite(x: NDArray[np.float64]) -> bool:
    """Whether every entry of ``x`` is finite: a sum first (half the cost of isfinite().all()), and
    only when the sum is not finite (a NaN, an infinity, or finite entries whose sum overflows) the
    entries themselves."""
    with np.errstate(over="ignore", invalid="ignore"):
        total = float(np.add.reduce(x, axis=None))  # np.sum's reduction, without its Python wrapper
    return math.isfinite(total) or bool(np.isfinite(x).all())


def input_flags(*, stale: bool, stuck: bool) -> int:
    """The ``input_flags`` bits of a model message: :data:`INPUT_STALE` | :data:`INPUT_STUCK`."""
    return (INPUT_STALE if stale else 0) | (INPUT_STUCK if stuck else 0)


class InputRate:
    """Measured input rate over a sliding window, as diagnostic_updater's frequency status does it.

    :meth:`sample` is called at each heartbeat with the count of inputs so far; the rate is the
    count difference over the time difference between the newest and the oldest of the last
    ``window`` samples (Hz).  ``expected_min`` / ``expected_max`` (Hz, 0: no bound) are checked by
    :meth:`problem`.
    """

    def __init__(self, *, expected_min: float = 0.0, expected_max: float = 0.0, window: int = 5) -> None:
        self.expected_min = float(expected_min)
        self.expected_max = float(expected_max)
        self.window = int(window)
        self._samples: list[tuple[float, int]] = []

    def sample(self, t: float, count: int) -> None:
        """Record the input count ``count`` at time ``t`` (s, the node clock)."""
        if self._samples and t <= self._samples[-1][0]:
            # A clock that stood still or went back (sim time restarted): start the window again.
            self._samples.clear()
        self._samples.append((t, count))
        del self._samples[:-self.window]

    @property
    def rate(self) -> float | None:
        """Inputs per second over the window (None until two samples)."""
        if len(self._samples) < 2:
            return None
        (t0, n0), (t1, n1) = self._samples[0], self._samples[-1]
        return (n1 - n0) / (t1 - t0)

    def problem(self) -> str:
        """Why the measured rate is outside the expected bounds ("" when it is not, or not measured yet)."""
        r = self.rate
        if r is None:
            return ""
        if self.expected_min > 0 and r < self.expected_min:
            return f"input rate {r:.3g} Hz below the expected minimum {self.expected_min:g} Hz"
        if self.expected_max > 0 and r > self.expected_max:
            return f"input rate {r:.3g} Hz above the expected maximum {self.expected_max:g} Hz"
        return ""


class PointMonitor:
    """One :class:`InputMonitor` per axis: the stream is stale when any axis is, stuck when any is.

    ``age`` is that of the oldest axis (the input that has gone longest without a value);
    ``last_time`` the time of the newest input on any axis.
    """

    def __init__(self, names: Sequence[str], *, staleness_timeout: float, stuck_timeout: float) -> None:
        self.axes = {n: InputMonitor(staleness_timeout=staleness_timeout, stuck_timeout=stuck_timeout)
                     for n in names}
        self.last_time: float | None = None

    def set_timeouts(self, *, staleness_timeout: float | None = None, stuck_timeout: float | None = None) -> None:
        """Change the timeouts of every axis (s)."""
        for mon in self.axes.values():
            if staleness_timeout is not None:
                mon.staleness_timeout = float(staleness_timeout)
            if stuck_timeout is not None:
                mon.stuck_timeout = float(stuck_timeout)

    def observe(self, axis: str, value: float, t: float) -> None:
        """Record one value of ``axis`` received at ``t``."""
        self.axes[axis].observe(value, t)
        self.last_time = t

    def age(self, t: float) -> float | None:
        """Seconds since the last input of the axis that has gone longest without one (None before
        every axis has had one)."""
        ages = [m.age(t) for m in self.axes.values()]
        return None if any(a is None for a in ages) else max(a for a in ages if a is not None)

    def stale(self, t: float) -> bool:
        return any(m.stale(t) for m in self.axes.values())

    def stuck(self) -> bool:
        return any(m.stuck() for m in self.axes.values())


@dataclass(frozen=True)
class Health:
    """What the diagnostics say about the server at one moment.

    ``level`` is 0 (OK), 1 (WARN) or 2 (ERROR), as diagnostic_msgs/DiagnosticStatus; ``condition``
    as :attr:`ServedModel.condition` (``"none"`` before any input); ``unstable`` the names of the
    unstable modes at the served Mach.  :attr:`key` changes exactly when an event diagnostic is due.
    """

    level: int
    message: str
    condition: str
    stale: bool
    stuck: bool
    unstable: tuple[str, ...]
    input_level: int = 0
    input_message: str = "inputs arrive"
    model_level: int = 0
    model_message: str = "serving"

    @property
    def key(self) -> tuple[str, bool, bool, tuple[str, ...]]:
        """The part of the health whose change is an event."""
        return (self.condition, self.stale, self.stuck, self.unstable)


def health_key(served: ServedModel | None, modes: list[ModeSummary] | None, *, stale: bool,
               stuck: bool) -> tuple[str, bool, bool, tuple[str, ...]]:
    """:attr:`Health.key` of :func:`health` with the same arguments, without building the messages
    (what the node compares on every input: an event diagnostic is due when it changes)."""
    return ("none" if served is None else served.condition, stale, stuck,
            tuple(m.name for m in modes if m.unstable) if modes else ())


def health(served: ServedModel | None, modes: list[ModeSummary] | None, *, stale: bool, stuck: bool,
           age: float | None) -> Health:
    """Combine the last served model, its modes and the input monitor into a :class:`Health`.

    Precedence of the message (the level is the worst that applies): invalid input (ERROR) >
    out-of-envelope (WARN) > stuck input (WARN) > stale input (WARN) > unstable modes (WARN) > OK.
    The same split by concern: ``input_level`` / ``input_message`` (everything but the modes) and
    ``model_level`` / ``model_message`` (the unstable modes).
    """
    condition, stale, stuck, unstable = health_key(served, modes, stale=stale, stuck=stuck)
    found: list[tuple[int, str]] = []
    if served is None:
        found.append((1, "no Mach input received yet"))
    elif served.condition == "held_invalid":
        found.append((2, served.reason))
    elif served.condition in ("clamped", "held_out_of_envelope"):
        found.append((1, served.reason))
    if stuck:
        found.append((1, "input stuck: the same Mach value keeps arriving"))
    if stale and served is not None:
        found.append((1, "input stale (last input " + ("never" if age is None else f"{age:.3f} s") + " ago)"))
    if unstable:
        found.append((1, f"unstable modes at this Mach: {', '.join(unstable)}"))
    inputs = found[:-1] if unstable else found
    in_level, in_message = (max(lv for lv, _ in inputs), inputs[0][1]) if inputs else (0, "inputs arrive")
    mo_level, mo_message = (1, found[-1][1]) if unstable else (0, "serving")
    if not found:
        return Health(0, "serving", condition, stale, stuck, unstable)
    level = max(lv for lv, _ in found)
    return Health(level, found[0][1], condition, stale, stuck, unstable, in_level, in_message, mo_level, mo_message)


# The rate names first: the alternatives are tried in order, and "bend" would also take "bend_rate_s1".
_STATION = re.compile(r"^(bend_rate|torsion_rate|bend|torsion)_(.+)$")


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
            groups.setdefault(station, {})[kind] = k
    stations = tuple(s for s, g in groups.items() if len(g) == 4)
    pick = {kind: np.array([y[:, groups[s][kind]] for s in stations]).reshape(len(stations), t.size)
            for kind in ("bend", "bend_rate", "torsion", "torsion_rate")}
    return TipResponse(t, stations, pick["bend"], pick["bend_rate"], pick["torsion"], pick["torsion_rate"])


# Units of the signals of lpv-grid generate's models (the physics preset's names) and of the modal
# coordinates (modal.py / reduction.py name them mode<j>_re, mode<j>_im, mode<j>).
_UNITS = {"alpha": "rad", "q": "rad/s", "elevator": "rad", "flap": "rad", "gust": "m/s"}
_UNIT_PATTERNS = ((re.compile(r"^bend_rate_.+$"), "m/s"), (re.compile(r"^torsion_rate_.+$"), "rad/s"),
                  (re.compile(r"^bend_.+$"), "m"), (re.compile(r"^torsion_.+$"), "rad"),
                  (re.compile(r"^mode\d+(_re|_im)?$"), "modal"), (re.compile(r"^eta\d+_.+_rate$"), "m/s"),
                  (re.compile(r"^eta\d+_.+$"), "m"))
#: Units of the scheduling axes ("1": dimensionless).
_PARAMETER_UNITS = {"mach": "1", "altitude": "m", "dynamic_pressure": "Pa", "mass": "kg"}


def signal_unit(name: str) -> str:
    """SI unit of a state, input, disturbance or output of the served models, "" when unknown.

    ``"modal"`` marks a modal coordinate (``mode<j>_re``, ``mode<j>_im``, ``mode<j>``): a linear
    combination of physical states without one unit.  The physical names are those of
    :func:`lpv_model_server.physics.generator.signal_names`.
    """
    if name in _UNITS:
        return _UNITS[name]
    for pattern, unit in _UNIT_PATTERNS:
        if pattern.match(name):
            return unit
    return ""


def parameter_unit(name: str) -> str:
    """Unit of a scheduling axis (``"1"`` for Mach, ``"m"`` for altitude), "" when unknown."""
    return _PARAMETER_UNITS.get(name, "")


def station_positions(grid: LpvGrid) -> tuple[dict[str, float], str]:
    """Station positions (m from the root) recorded in the grid by lpv-grid build, and a warning.

    Returns the mapping (empty when the grid has none or they are malformed) and, when malformed,
    why they are ignored ("" otherwise).
    """
    raw = grid.provenance.get("station_positions", {})
    ok = isinstance(raw, dict) and all(isinstance(k, str) and isinstance(v, (int, float)) and
                                       not isinstance(v, bool) and math.isfinite(v) and v >= 0
                                       for k, v in raw.items())
    if not ok:
        return {}, (f"ignoring the grid's station_positions {raw!r}: expected a mapping of station names to "
                    "positions >= 0 (m)")
    return {str(k): float(v) for k, v in raw.items()}, ""


def check_servable(grid: LpvGrid, *, excitation: Excitation = "gust", horizon: float = 2.0,
                   dt: float = 0.01) -> None:
    """Raise unless every model the grid can serve gives finite messages.

    A grid file may hold huge but finite entries that pass its checks yet overflow when served:
    the slope of an interval (a difference over a span), a mode's frequency (products of
    entries), a response (a simulation).  Checked at every retained point and the centre of every
    cell (of every interval on a 1-D grid): the matrices, the slopes with respect to every axis and
    the mode summary; at every retained point, the response to ``excitation``.  Interpolated values
    are convex combinations of a cell's corners, and a partial slope is a convex combination of the
    cell's edge differences, so these points bound the magnitudes of every served value.

    Raises
    ------
    InvalidValueError
        Naming the point and what is not finite.
    """
    import itertools

    names = grid.parameter_names
    values = grid.grid.values
    mids = [0.5 * (v[:-1] + v[1:]) if v.size > 1 else v for v in values]
    points = [(tuple(float(x) for x in pt), True) for pt in itertools.product(*values)]
    points += [(tuple(float(x) for x in pt), False) for pt in itertools.product(*mids)]
    m0 = grid.models[0]
    # (A gust needs a disturbance input: on a grid without one the node publishes no response.)
    respond = m0.n_disturbances if excitation == "gust" else m0.n_disturbances + m0.n_inputs
    with np.errstate(over="ignore", invalid="ignore"):
        for point, node in points:
            where = ", ".join(f"{n} {v:g}" for n, v in zip(names, point, strict=True))
            sched = grid.evaluate(point)
            for key in ("a", "b", "e", "c", "d"):
                if not np.isfinite(getattr(sched.model, key)).all():
                    raise InvalidValueError(f"{key.upper()} at {where} is not finite when interpolated")
                for axis, partial in sched.partials.items():
                    if not np.isfinite(partial[key]).all():
                        raise InvalidValueError(f"the slope of {key.upper()} d/d{axis} at {where} overflows "
                                                "(entries too large for their spacing)")
            for mode in mode_summary(grid, sched):
                if not (math.isfinite(mode.natural_frequency) and math.isfinite(mode.damping_ratio)):
                    raise InvalidValueError(f"mode {mode.name} at {where} has a non-finite frequency or "
                                            "damping (matrix entries too large)")
            if node and respond:
                resp = tip_response(sched, excitation=excitation, horizon=horizon, dt=dt)
                for field in ("bending", "bending_rate", "torsion", "torsion_rate"):
                    if not np.isfinite(getattr(resp, field)).all():
                        raise InvalidValueError(f"the {excitation} response at {where} overflows ({field})")


@dataclass(frozen=True)
class LoadedGrid:
    """A grid file loaded and checked for serving: the grid, its id, its stations, the file."""

    grid: LpvGrid
    grid_id: str
    stations: dict[str, float]
    path: str
    warning: str = ""


def load_servable_grid(path: str, *, excitation: Excitation = "gust", horizon: float = 2.0,
                       dt: float = 0.01) -> LoadedGrid:
    """Load a grid file (:func:`lpv_model_server.io.load_grid`) and :func:`check_servable` it.

    Raises
    ------
    LpvError
        From the loader, or :class:`InvalidValueError` ``"<path>: not servable: ..."``.
    """
    from .io import grid_id, load_grid

    if not path:
        raise InvalidValueError("no grid file given: give the grid file written by lpv-grid build")
    grid = load_grid(path)
    try:
        check_servable(grid, excitation=excitation, horizon=horizon, dt=dt)
    except InvalidValueError as exc:
        raise InvalidValueError(f"{path}: not servable: {exc}") from None
    stations, warning = station_positions(grid)
    return LoadedGrid(grid, grid_id(grid), stations, str(path), warning)
