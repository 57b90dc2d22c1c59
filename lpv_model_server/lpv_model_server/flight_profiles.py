"""Seeded air-data recordings: the flight profiles of the bags in ``bags/``.

Each :class:`FlightProfile` is a stream of scheduling-parameter messages as an air-data computer
would send them, one ``std_msgs/msg/Float64`` topic per axis (``mach``; ``altitude`` in m on the
Mach x altitude envelope): a nominal trajectory, a first-order Gauss-Markov turbulence component
and white sensor noise, sampled at a fixed rate (on two axes both are sampled at the same times
and each time's Mach message is written before its altitude message).  Everything is drawn from
``numpy.random.default_rng(seed)``, so a profile is the same on every machine;
``scripts/make_bags.py`` writes them as rosbag2 bags, and the replay tests rebuild them here to
check that the committed bags are what this module says.

Noise levels (documented choices, not measurements): sensor noise 3e-4 Mach (1 sigma), about the
resolution of a transport air-data computer's Mach output (ARINC 429 label 205 carries Mach with a
resolution of 6.25e-5, and the pitot-static measurement noise is several times that); turbulence
1e-3 Mach (1 sigma) with a 3 s correlation time in cruise (light turbulence, a few m/s of
longitudinal gust velocity at about 230 m/s true airspeed).  Altitude: sensor noise 2 m (1 sigma;
ARINC 429 label 203 carries pressure altitude with a 1 ft resolution) and, in cruise, turbulence
of 5 m (1 sigma, same correlation time).

``faulty_air_data`` carries every fault of :data:`FAULTS` (all on Mach), ``faulty_envelope`` every
fault of :data:`ENVELOPE_FAULTS` (on each of Mach and altitude), at the times listed there.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidValueError

__all__ = ["ENVELOPE_FAULTS", "ENVELOPE_PROFILES", "FAULTS", "PROFILES", "START_NS", "Fault", "FlightProfile",
           "flight_profile"]

#: Start of every recording: 2026-06-01T12:00:00Z in nanoseconds since the Unix epoch.
START_NS = 1_780_315_200 * 1_000_000_000

SENSOR_NOISE = 3e-4
TURBULENCE = 1e-3
TURBULENCE_TAU = 3.0
ALTITUDE_NOISE = 2.0  # m
ALTITUDE_TURBULENCE = 5.0  # m


@dataclass(frozen=True)
class Fault:
    """One injected air-data fault: ``kind`` over ``start`` <= t < ``end`` (s from the start) on ``axis``."""

    kind: str
    start: float
    end: float
    note: str
    axis: str = "mach"


#: The faults of ``faulty_air_data`` (times in s from the first message). Kinds:
#: ``nan`` (NaN samples), ``inf`` (+inf samples), ``negative`` (a negative Mach), ``spike_high`` /
#: ``spike_low`` (values outside the 0.5..0.88 envelope), ``dropout`` (no messages at all),
#: ``stuck`` (the same value repeated bit for bit), ``out_of_order`` (log timestamps of pairs of
#: consecutive messages swapped, so the bag's write order is not its time order).
FAULTS: tuple[Fault, ...] = (
    Fault("nan", 4.0, 4.2, "NaN burst: 10 samples"),
    Fault("spike_high", 7.0, 7.06, "spike to Mach 1.35 (above the envelope): 3 samples"),
    Fault("negative", 8.5, 8.52, "one sample of Mach -0.71 (sign error)"),
    Fault("spike_low", 10.0, 10.04, "spike to Mach 0.31 (below the envelope): 2 samples"),
    Fault("dropout", 12.0, 15.0, "air-data bus silent for 3 s"),
    Fault("stuck", 18.0, 21.0, "value frozen for 3 s (the sample at 18.0 s repeated)"),
    Fault("out_of_order", 24.0, 24.2, "log timestamps of 5 consecutive pairs swapped"),
    Fault("inf", 26.0, 26.02, "one +inf sample"),
    Fault("nan", 27.0, 27.1, "NaN burst: 5 samples"),
)

#: The faults of ``faulty_envelope`` (25 Hz on both axes; times in s from the first message), the
#: kinds of :data:`FAULTS` on each axis.  Spikes: Mach 1.35 / 0.31, altitude 15500 m / 4000 m
#: (outside 9..13 km).  A dropout silences one axis only (the other goes on).
ENVELOPE_FAULTS: tuple[Fault, ...] = (
    Fault("nan", 3.0, 3.2, "Mach NaN burst: 5 samples"),
    Fault("nan", 5.0, 5.12, "altitude NaN burst: 3 samples", "altitude"),
    Fault("spike_high", 7.0, 7.08, "spike to Mach 1.35: 2 samples"),
    Fault("spike_high", 8.0, 8.08, "spike to altitude 15500 m: 2 samples", "altitude"),
    Fault("spike_low", 9.0, 9.04, "spike to altitude 4000 m: 1 sample", "altitude"),
    Fault("spike_low", 10.0, 10.04, "spike to Mach 0.31: 1 sample"),
    Fault("negative", 11.0, 11.04, "one sample of Mach -0.71 (sign error)"),
    Fault("dropout", 12.0, 15.0, "altitude silent for 3 s (Mach goes on)", "altitude"),
    Fault("stuck", 17.0, 20.0, "Mach frozen for 3 s (the sample at 17.0 s repeated)"),
    Fault("stuck", 21.0, 24.0, "altitude frozen for 3 s (the sample at 21.0 s repeated)", "altitude"),
    Fault("dropout", 25.0, 27.0, "Mach silent for 2 s (altitude goes on)"),
    Fault("inf", 28.0, 28.04, "one +inf altitude sample", "altitude"),
    Fault("inf", 28.5, 28.54, "one +inf Mach sample"),
)

#: The value a spike or sign fault writes, per axis and kind.
_FAULT_VALUES = {"mach": {"spike_high": 1.35, "spike_low": 0.31, "negative": -0.71},
                 "altitude": {"spike_high": 15500.0, "spike_low": 4000.0}}


@dataclass(frozen=True)
class FlightProfile:
    """An air-data recording: messages of one or more scheduling axes.

    Attributes
    ----------
    name, description : str
    rate_hz : float
        Nominal sample rate (of each axis).
    times : ndarray (k,)
        Log time of each message (s from the first), in *write* order (may step back: see
        ``out_of_order`` faults).
    values : ndarray (k,)
        The value of each message (Mach, or altitude in m; may be NaN or inf in a faulty profile).
    faults : tuple of Fault
    axes : tuple of str
        The axes (one bag topic each, named after the axis).
    axis : ndarray (k,) of int
        The index in ``axes`` of each message's axis (all 0 on one axis).
    """

    name: str
    description: str
    rate_hz: float
    times: NDArray[np.float64]
    values: NDArray[np.float64]
    faults: tuple[Fault, ...] = ()
    axes: tuple[str, ...] = ("mach",)
    axis: NDArray[np.intp] | None = None

    def __post_init__(self) -> None:
        if self.axis is None:
            object.__setattr__(self, "axis", np.zeros(self.times.size, dtype=np.intp))

    @property
    def axis_index(self) -> NDArray[np.intp]:
        """:attr:`axis`, filled."""
        assert self.axis is not None
        return self.axis

    @property
    def mach(self) -> NDArray[np.float64]:
        """The values of the Mach messages, in write order."""
        mach: NDArray[np.float64] = self.values[self.axis_index == self.axes.index("mach")]
        return mach

    @property
    def duration(self) -> float:
        """Time span of the recording (s)."""
        return float(self.times.max() - self.times.min())

    def timestamps_ns(self, start_ns: int = START_NS) -> NDArray[np.int64]:
        """Log timestamps in nanoseconds since the epoch, in write order."""
        return start_ns + np.round(self.times * 1e9).astype(np.int64)

    def _play_order(self) -> NDArray[np.intp]:
        return np.argsort(self.timestamps_ns(), kind="stable")

    def played(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(times, values) in the order a player publishes them: by timestamp, ties in write order."""
        order = self._play_order()
        return self.times[order], self.values[order]

    def played_axes(self) -> tuple[str, ...]:
        """The axis of each message, in the order of :meth:`played`."""
        return tuple(self.axes[i] for i in self.axis_index[self._play_order()].tolist())


def _turbulence(rng: np.random.Generator, k: int, dt: float, sigma: float = TURBULENCE) -> NDArray[np.float64]:
    # First-order Gauss-Markov process, exactly discretised: x[i+1] = phi x[i] + sqrt(1-phi^2) s n[i].
    phi = np.exp(-dt / TURBULENCE_TAU)
    drive = rng.standard_normal(k) * sigma * np.sqrt(1 - phi * phi)
    x = np.empty(k)
    x[0] = rng.standard_normal() * sigma
    for i in range(1, k):
        x[i] = phi * x[i - 1] + drive[i]
    return x


def _ramp(t: NDArray[np.float64], duration: float) -> NDArray[np.float64]:
    """0 for 2 s, linear to 1 over ``duration - 4`` s, 1 for the last 2 s (``s * s * (3 - 2 * s)`` of it
    is the C1 smoothstep of the climbs)."""
    return np.clip((t - 2.0) / (duration - 4.0), 0.0, 1.0)


def _cruise(name: str, mach0: float, seed: int, duration: float = 20.0, rate: float = 50.0) -> FlightProfile:
    rng = np.random.default_rng(seed)
    k = round(duration * rate)
    t = np.arange(k) / rate
    mach = mach0 + _turbulence(rng, k, 1 / rate) + SENSOR_NOISE * rng.standard_normal(k)
    return FlightProfile(name, f"steady cruise at Mach {mach0:g} in light turbulence, {rate:g} Hz, {duration:g} s",
                         rate, t, mach)


def _accel_climb(seed: int = 105, duration: float = 40.0, rate: float = 100.0) -> FlightProfile:
    rng = np.random.default_rng(seed)
    k = round(duration * rate)
    t = np.arange(k) / rate
    # Smooth (C1) acceleration: 2 s at the start Mach, a smoothstep over 36 s, 2 s at the end Mach.
    # The ends stay 2.5e-3 inside the 0.5..0.88 envelope, over 8 sigma of the sensor noise, so
    # the recording never leaves the envelope; it crosses the flutter onset near Mach 0.775.
    lo, hi = 0.5025, 0.8775
    s = _ramp(t, duration)
    mach = lo + (hi - lo) * s * s * (3 - 2 * s) + SENSOR_NOISE * rng.standard_normal(k)
    return FlightProfile("accel_climb", f"smooth acceleration from Mach {lo:g} to {hi:g} over 36 s (crossing "
                         "the flutter onset), sensor noise only, 100 Hz, 40 s", rate, t, mach)


def _inject(t: NDArray[np.float64], values: NDArray[np.float64], faults: Sequence[Fault],
            axis: str) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """The faults of ``axis`` applied to one axis' samples ``values`` at ``t``: (times in write order,
    values, which samples are kept)."""
    values = values.copy()
    keep = np.ones(t.size, dtype=bool)
    eps = 1e-9
    order = np.arange(t.size)
    for f in faults:
        if f.axis != axis:
            continue
        w = (t >= f.start - eps) & (t < f.end - eps)
        if f.kind == "nan":
            values[w] = np.nan
        elif f.kind == "inf":
            values[w] = np.inf
        elif f.kind in ("negative", "spike_high", "spike_low"):
            values[w] = _FAULT_VALUES[axis][f.kind]
        elif f.kind == "dropout":
            keep &= ~w
        elif f.kind == "stuck":
            idx = np.flatnonzero(w)
            values[idx] = values[idx[0]]
        elif f.kind == "out_of_order":
            idx = np.flatnonzero(w)
            for a in idx[0:-1:2]:
                order[a], order[a + 1] = order[a + 1], order[a]
        else:  # pragma: no cover - the fault lists are constants of this module
            raise AssertionError(f.kind)
    # Write order stays 0..k-1; swapped pairs carry each other's timestamps.
    return t[order], values, keep


def _faulty(seed: int = 106, duration: float = 30.0, rate: float = 50.0) -> FlightProfile:
    rng = np.random.default_rng(seed)
    k = round(duration * rate)
    t = np.arange(k) / rate
    mach = 0.70 + _turbulence(rng, k, 1 / rate) + SENSOR_NOISE * rng.standard_normal(k)
    times, mach, keep = _inject(t, mach, FAULTS, "mach")
    return FlightProfile("faulty_air_data", "cruise at Mach 0.70 with every air-data fault of FAULTS "
                         "(NaN/inf/negative samples, spikes out of the envelope, a 3 s dropout, a stuck value, "
                         "out-of-order timestamps), 50 Hz, 30 s", rate, times[keep], mach[keep], FAULTS)


def _two_axes(name: str, description: str, rate: float, t: NDArray[np.float64], mach: NDArray[np.float64],
              altitude: NDArray[np.float64], faults: tuple[Fault, ...] = ()) -> FlightProfile:
    """A Mach x altitude profile: both axes sampled at ``t``, each time's Mach message written first."""
    streams = [_inject(t, v, faults, axis) for axis, v in (("mach", mach), ("altitude", altitude))]
    times = np.stack([s[0] for s in streams], axis=1).ravel()
    values = np.stack([s[1] for s in streams], axis=1).ravel()
    keep = np.stack([s[2] for s in streams], axis=1).ravel()
    axis = np.tile(np.arange(2, dtype=np.intp), t.size)
    return FlightProfile(name, description, rate, times[keep], values[keep], faults, ("mach", "altitude"),
                         axis[keep])


def _envelope_climb(seed: int = 107, duration: float = 40.0, rate: float = 50.0) -> FlightProfile:
    rng = np.random.default_rng(seed)
    k = round(duration * rate)
    t = np.arange(k) / rate
    # Climb from 9.05 to 12.95 km while accelerating from Mach 0.5025 to 0.8775, both on the same
    # smoothstep: 50 m and 2.5e-3 Mach inside the envelope (over 8 sigma of the noise).  On the
    # gtm-like-envelope grid the flutter boundary lies near Mach 0.72 at 9 km and 0.84 at 13 km:
    # the path crosses it in the last quarter of the climb.
    s = _ramp(t, duration)
    (m0, m1), (h0, h1) = (0.5025, 0.8775), (9050.0, 12950.0)
    mach = m0 + (m1 - m0) * s * s * (3 - 2 * s) + SENSOR_NOISE * rng.standard_normal(k)
    altitude = h0 + (h1 - h0) * s * s * (3 - 2 * s) + ALTITUDE_NOISE * rng.standard_normal(k)
    return _two_axes("envelope_climb", f"climb from {h0:g} to {h1:g} m while accelerating from Mach {m0:g} to "
                     f"{m1:g} over 36 s (through the flutter boundary), sensor noise only, Mach and altitude at "
                     f"{rate:g} Hz, {duration:g} s", rate, t, mach, altitude)


def _faulty_envelope(seed: int = 108, duration: float = 30.0, rate: float = 25.0) -> FlightProfile:
    rng = np.random.default_rng(seed)
    k = round(duration * rate)
    t = np.arange(k) / rate
    mach = 0.76 + _turbulence(rng, k, 1 / rate) + SENSOR_NOISE * rng.standard_normal(k)
    altitude = 11500.0 + _turbulence(rng, k, 1 / rate, ALTITUDE_TURBULENCE) + ALTITUDE_NOISE * rng.standard_normal(k)
    return _two_axes("faulty_envelope", "cruise at Mach 0.76, 11.5 km with every fault of ENVELOPE_FAULTS on each "
                     "axis (NaN/inf/negative samples, spikes out of the envelope, one-axis dropouts, stuck values), "
                     f"Mach and altitude at {rate:g} Hz, {duration:g} s", rate, t, mach, altitude, ENVELOPE_FAULTS)


_CRUISE = {"cruise_m055": (0.55, 101), "cruise_m065": (0.65, 102), "cruise_m074": (0.74, 103)}
_BUILDERS: dict[str, Callable[[], FlightProfile]] = {
    **{name: partial(_cruise, name, mach0, seed) for name, (mach0, seed) in _CRUISE.items()},
    "accel_climb": _accel_climb,
    "faulty_air_data": _faulty,
}
_ENVELOPE_BUILDERS: dict[str, Callable[[], FlightProfile]] = {
    "envelope_climb": _envelope_climb,
    "faulty_envelope": _faulty_envelope,
}

#: Names of the Mach-only input profiles, in the order of bags/README.md.
PROFILES = tuple(_BUILDERS)
#: Names of the Mach x altitude input profiles (for grids of the gtm-like-envelope preset).
ENVELOPE_PROFILES = tuple(_ENVELOPE_BUILDERS)


def flight_profile(name: str) -> FlightProfile:
    """The profile called ``name`` (one of :data:`PROFILES` or :data:`ENVELOPE_PROFILES`)."""
    builders = {**_BUILDERS, **_ENVELOPE_BUILDERS}
    if name not in builders:
        raise InvalidValueError(f"unknown flight profile {name!r}; expected one of "
                                f"{', '.join(PROFILES + ENVELOPE_PROFILES)}")
    return builders[name]()
