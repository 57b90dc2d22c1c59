"""What the node must publish for a played input sequence, worked out here from the published rules.

This is a second, plain implementation of the node's contract (the README's topic table and the
docstring of lpv_model_server.serving), written from the rules and not from the node's code, so a
replay test compares two independent derivations.  An input is one value of one axis (a Float64
message on that axis' topic); the point is the latest value of every axis:

* a point with a value that is NaN, +-inf (or not given yet), or a negative Mach, holds the last
  valid model (status HELD);
* a point outside the envelope on some axis is clamped to the nearest edge on that axis (status
  CLAMPED) under the ``clamp`` policy, or holds (HELD) under ``hold``;
* ``on_change`` publishes a model when there is one and either nothing was published yet, the
  status or the input flags differ from the last published ones, or a parameter moved by more
  than its deadband (``deadband`` in Mach; on another axis the same fraction of its span);
* the input flags are STALE (1) while some axis has had no input for longer than the staleness
  timeout (or none yet; the last model is republished with it when the node notices the silence),
  and STUCK (2) while some axis' stream is stuck: one finite value repeated (bit for bit) over
  longer than the stuck timeout;
* an event diagnostic is published whenever (input condition, stale, stuck, unstable modes)
  changes.

The node notices a silence on its 20 Hz health tick, or at the next input, whichever comes first.
When an input of another axis arrives within a tick (plus a margin) of the moment the silence
begins, either may come first: the republication and the event of the tick are then *optional*
(:func:`assert_matches` lets them be absent).  With one axis this never happens (no input arrives
during a silence).

The modes' stability comes from ``unstable`` (default: the library's ``mode_summary``; the
Mach x altitude replays pass :func:`rgi_unstable`, an independent one).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.interpolate import RegularGridInterpolator

from lpv_model_server.schedule import LpvGrid
from lpv_model_server.serving import mode_summary

OK, CLAMPED, HELD = 0, 1, 2
STALE, STUCK = 1, 2
TICK = 0.05  # s, the node's health tick
MARGIN = 0.02  # s, delivery jitter allowed around a moment the node must notice

Point = tuple[float, ...]
Event = tuple[str, bool, bool, tuple[str, ...]]


@dataclass(frozen=True)
class Expected:
    models: list[tuple[Point, int, int]]  # (point of the model, status, input flags) of each publication
    events: list[Event]  # event keys after the first input, in order
    last_point: Point | None  # point of the model served after the last input
    optional_models: frozenset[int] = frozenset()  # indices into models that may be absent
    optional_events: frozenset[int] = frozenset()


def library_unstable(grid: LpvGrid) -> Callable[[Point], tuple[str, ...]]:
    """The names of the unstable modes at a point, from the library (``mode_summary``)."""
    return lambda point: tuple(m.name for m in mode_summary(grid, grid.evaluate(point)) if m.unstable)


class RgiReference:
    """The retained grid's matrices interpolated by ``scipy.interpolate.RegularGridInterpolator``
    (method "linear": multilinear over the cell), independently of ``LpvGrid.evaluate``.

    Partial slopes: within a cell the interpolant is linear along each axis, so the slope along an
    axis is the difference of the interpolant at the cell's two faces on that axis (the other
    coordinates kept) over the cell width; the cell is the one ``numpy.searchsorted(side="right")``
    picks (the last one at the upper end).
    """

    KEYS = ("a", "b", "c", "d", "e")

    def __init__(self, grid: LpvGrid) -> None:
        self.axes = [np.asarray(v, dtype=np.float64) for v in grid.grid.values]
        self.grid = grid
        shape = grid.grid.shape
        self.shapes = {k: getattr(grid.models, k).shape[1:] for k in self.KEYS}
        self.rgi = {k: RegularGridInterpolator(self.axes, getattr(grid.models, k).reshape(*shape, -1),
                                               method="linear") for k in self.KEYS}

    def matrices(self, point: Sequence[float], keys: Sequence[str] = KEYS) -> dict[str, np.ndarray]:
        return {k: self.rgi[k](np.asarray(point, dtype=np.float64))[0].reshape(self.shapes[k]) for k in keys}

    def partials(self, point: Sequence[float]) -> dict[str, dict[str, np.ndarray]]:
        out: dict[str, dict[str, np.ndarray]] = {}
        for a, (name, values) in enumerate(zip(self.grid.parameter_names, self.axes, strict=True)):
            i = min(max(int(np.searchsorted(values, point[a], side="right")) - 1, 0), values.size - 2)
            lo, hi = list(point), list(point)
            lo[a], hi[a] = values[i], values[i + 1]
            m_lo, m_hi = self.matrices(lo), self.matrices(hi)
            out[name] = {k: (m_hi[k] - m_lo[k]) / (values[i + 1] - values[i]) for k in self.KEYS}
        return out

    def unstable(self, point: Sequence[float]) -> tuple[str, ...]:
        """Modes with an eigenvalue of positive real part (numpy.linalg.eigvals of each block), by the
        names the grid file gives them (:attr:`.LpvGrid.mode_labels`, what the node publishes)."""
        a = self.matrices(point, ("a",))["a"]
        names, o = [], 0
        for mode, label in zip(self.grid.modes, self.grid.mode_labels, strict=True):
            if np.linalg.eigvals(a[o:o + mode.size, o:o + mode.size]).real.max() > 0:
                names.append(label)
            o += mode.size
        return tuple(names)


def expect(grid: LpvGrid, times: np.ndarray, values: np.ndarray, *, axes: Sequence[str] | None = None,
           deadband: float, policy: str = "clamp", staleness_timeout: float, stuck_timeout: float,
           unstable: Callable[[Point], tuple[str, ...]] | None = None) -> Expected:
    """Expected outputs for inputs ``values`` of ``axes`` (default: the grid's one axis) arriving at
    ``times`` (s, as the node receives them)."""
    names = grid.parameter_names
    axes = list(axes) if axes is not None else [names[0]] * len(values)
    bounds = dict(zip(names, grid.bounds, strict=True))
    spans = {n: hi - lo for n, (lo, hi) in bounds.items()}
    ref_span = spans.get("mach", 1.0)
    deadbands = [deadband if n == "mach" else deadband * spans[n] / ref_span for n in names]
    unstable_at = unstable or library_unstable(grid)
    cache: dict[Point, tuple[str, ...]] = {}

    latest = dict.fromkeys(names, math.nan)
    last_t: dict[str, float | None] = dict.fromkeys(names, None)
    run: dict[str, tuple[float, float, int]] = {n: (math.nan, 0.0, 0) for n in names}  # value, start, count
    models: list[tuple[Point, int, int]] = []
    events: list[Event] = []
    optional_models: set[int] = set()
    optional_events: set[int] = set()
    served: Point | None = None
    status, condition = OK, "none"
    pub: tuple[Point, int, int] | None = None
    last_key: Event | None = None
    flags_now = 0
    near_stale = False  # a tentative stale republication was predicted (see offer)

    def unstable_modes(point: Point | None) -> tuple[str, ...]:
        if point is None:
            return ()
        if point not in cache:
            cache[point] = unstable_at(point)
        return cache[point]

    def stale(t: float) -> bool:
        return any(lt is None or t - lt > staleness_timeout for lt in last_t.values())

    def stuck() -> bool:
        return any(count >= 2 and stuck_timeout > 0 and (last_t[n] or 0.0) - start > stuck_timeout
                   for n, (_, start, count) in run.items())

    def emit(key: Event, optional: bool = False) -> None:
        nonlocal last_key
        if key != last_key:
            if optional:
                optional_events.add(len(events))
            events.append(key)
            last_key = key

    def offer(flags: int, optional: bool = False, tentative: bool = False) -> None:
        """Predict a publication of ``served`` with ``flags``; a ``tentative`` one (the node may or may not
        make it) leaves the deadband reference as it was, and makes the next stale one optional."""
        nonlocal pub, flags_now, near_stale
        if near_stale and flags & STALE:  # the node made the tentative one instead, or this one
            optional, near_stale = True, False
        flags_now = flags
        if served is not None and (pub is None or status != pub[1] or flags != pub[2]
                                   or any(abs(v - w) > db for v, w, db in zip(served, pub[0], deadbands,
                                                                              strict=True))):
            entry = (served, status, flags)
            if optional:
                optional_models.add(len(models))
            models.append(entry)
            if tentative:
                near_stale = True
            else:
                pub = entry

    for t, axis, v in zip(np.asarray(times).tolist(), axes, np.asarray(values).tolist(), strict=True):
        # A silence that began since the previous input: the health tick notices it at the latest
        # one tick after it began; before this input for certain only if that is well before it.
        seen = [lt for lt in last_t.values() if lt is not None]
        if seen and not flags_now & STALE and stale(t) and all(lt is not None for lt in last_t.values()):
            began = min(lt for lt in seen if t - lt > staleness_timeout) + staleness_timeout
            optional = t <= began + TICK + MARGIN
            offer(STALE | (STUCK if stuck() else 0), optional, tentative=optional)
            emit((condition, True, stuck(), unstable_modes(served)), optional)
        latest[axis] = v
        last_t[axis] = t
        value, start, count = run[axis]
        run[axis] = (value, start, count + 1) if math.isfinite(v) and v == value else (v, t, 1)
        point = tuple(latest[n] for n in names)
        if any(not math.isfinite(x) or (n == "mach" and x < 0) for n, x in zip(names, point, strict=True)):
            status, condition = HELD, "held_invalid"
        elif any(not bounds[n][0] <= x <= bounds[n][1] for n, x in zip(names, point, strict=True)):
            if policy == "hold":
                status, condition = HELD, "held_out_of_envelope"
            else:
                status, condition = CLAMPED, "clamped"
                served = tuple(min(max(x, bounds[n][0]), bounds[n][1]) for n, x in zip(names, point, strict=True))
        else:
            status, condition, served = OK, "ok", point
        is_stale, is_stuck = stale(t), stuck()
        offer((STALE if is_stale else 0) | (STUCK if is_stuck else 0))
        emit((condition, is_stale, is_stuck, unstable_modes(served)))
    # After the last input the stream goes stale.
    offer(STALE | (STUCK if stuck() else 0))
    emit((condition, True, stuck(), unstable_modes(served)))
    return Expected(models, events, served, frozenset(optional_models), frozenset(optional_events))


def same_values(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal arrays, NaN equal to NaN."""
    return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))


def assert_matches(got: list[Any], want: list[Any], optional: frozenset[int], what: str) -> None:
    """``got`` is ``want`` with some of its ``optional`` entries left out."""
    j = 0
    for i, w in enumerate(want):
        if j < len(got) and got[j] == w:
            j += 1
        elif i not in optional:
            around = [(k, want[k], k in optional) for k in range(max(0, i - 3), min(len(want), i + 3))]
            raise AssertionError(f"{what}: expected #{i} {w}, got #{j} {got[j] if j < len(got) else 'nothing'} "
                                 f"(context: {got[max(0, j - 2):j + 3]}; expected around it: {around})")
    assert j == len(got), f"{what}: {len(got) - j} more than expected from #{j}: {got[j:j + 5]}"
