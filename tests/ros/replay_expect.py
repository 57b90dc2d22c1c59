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
begins, either may come first, and what follows differs (the republication of the tick moves the
deadband's reference): each such moment is a fork, and :func:`expect_all` gives the outputs of
every combination (``tick_first`` of :func:`expect`); the node's outputs must be one of them
(:func:`assert_one_matches`).  With one axis this never happens (no input arrives during a silence).

The modes' stability comes from ``unstable`` (default: the library's ``mode_summary``; the
Mach x altitude replays pass :func:`rgi_unstable`, an independent one).
"""

from __future__ import annotations

import itertools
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
    forks: int = 0  # silences whose onset the tick and an input may notice first (see expect's tick_first)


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
           unstable: Callable[[Point], tuple[str, ...]] | None = None, tick_first: Sequence[bool] = ()) -> Expected:
    """Expected outputs for inputs ``values`` of ``axes`` (default: the grid's one axis) arriving at
    ``times`` (s, as the node receives them).  ``tick_first[k]``: at the k-th fork (a silence that
    begins within a tick and a margin before an input), whether the health tick notices it before that
    input (it republishes the last model, stale) or the input does (default: the tick)."""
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
    served: Point | None = None
    status, condition = OK, "none"
    pub: tuple[Point, int, int] | None = None
    last_key: Event | None = None
    flags_now = 0
    forks = 0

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

    def emit(key: Event) -> None:
        nonlocal last_key
        if key != last_key:
            events.append(key)
            last_key = key

    def offer(flags: int) -> None:
        """Predict a publication of ``served`` with ``flags`` if the on_change rule makes one."""
        nonlocal pub, flags_now
        flags_now = flags
        if served is not None and (pub is None or status != pub[1] or flags != pub[2]
                                   or any(abs(v - w) > db for v, w, db in zip(served, pub[0], deadbands,
                                                                              strict=True))):
            pub = (served, status, flags)
            models.append(pub)

    for t, axis, v in zip(np.asarray(times).tolist(), axes, np.asarray(values).tolist(), strict=True):
        # A silence that began since the previous input: the health tick notices it at the latest
        # one tick after it began; before this input for certain only if that is well before it.
        seen = [lt for lt in last_t.values() if lt is not None]
        if seen and not flags_now & STALE and stale(t) and all(lt is not None for lt in last_t.values()):
            began = min(lt for lt in seen if t - lt > staleness_timeout) + staleness_timeout
            tick = True
            if t <= began + TICK + MARGIN:  # a fork: the tick or this input notices it first
                tick = tick_first[forks] if forks < len(tick_first) else True
                forks += 1
            if tick:
                offer(STALE | (STUCK if stuck() else 0))
                emit((condition, True, stuck(), unstable_modes(served)))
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
    return Expected(models, events, served, forks)


def expect_all(grid: LpvGrid, times: np.ndarray, values: np.ndarray, **rules: Any) -> list[Expected]:
    """:func:`expect` for every combination of which comes first at its forks (``2 ** forks`` of them)."""
    first = expect(grid, times, values, **rules)
    return [expect(grid, times, values, tick_first=c, **rules)
            for c in itertools.product((True, False), repeat=first.forks)]


def same_values(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal arrays, NaN equal to NaN."""
    return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))


def assert_one_matches(got_models: list[Any], got_events: list[Any], alternatives: Sequence[Expected]) -> Expected:
    """The alternative whose models and events are exactly ``got_models`` and ``got_events``; otherwise an
    AssertionError naming the first difference from the alternative that agrees longest."""
    def agree(a: list[Any], b: list[Any]) -> int:
        return next((i for i, (x, y) in enumerate(zip(a, b, strict=False)) if x != y), min(len(a), len(b)))

    for alt in alternatives:
        if alt.models == got_models and alt.events == got_events:
            return alt
    best = max(alternatives, key=lambda alt: (agree(alt.models, got_models), agree(alt.events, got_events)))
    for what, want, got in (("models", best.models, got_models), ("events", best.events, got_events)):
        i = agree(want, got)
        if want != got:
            raise AssertionError(f"{what}: none of the {len(alternatives)} orders predicted matches; the closest "
                                 f"expects #{i} {want[i] if i < len(want) else 'nothing'}, got "
                                 f"{got[i] if i < len(got) else 'nothing'} (got around it: {got[max(0, i - 2):i + 3]}; "
                                 f"expected: {want[max(0, i - 2):i + 3]})")
    raise AssertionError("unreachable")  # pragma: no cover
