"""Shared helpers of the report: figures, output channels, units, excitation, grids of time and frequency."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray

from ..model import StateSpaceModel
from ..simulate import forced_response, frequency_response, one_minus_cosine_gust, time_grid

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

DPI = 100
#: Mach numbers of the paper's full- vs reduced-order comparisons (Figs. 17-20).
PAPER_MACH = (0.7, 0.8)


def new_figure(width: float = 10.0, height: float = 4.5) -> Figure:
    """A figure on its own Agg canvas (no pyplot, no global state)."""
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path: Path) -> Path:
    """Write ``fig`` as PNG (overwriting) and return the path."""
    fig.savefig(path, format="png", dpi=DPI)
    return path


# ----------------------------------------------------------------------------------------------- channels


def _find(names: Sequence[str], must: Sequence[str], avoid: Sequence[str] = (), *, last: bool = False) -> int | None:
    hits = [k for k, n in enumerate(names)
            if all(s in n.lower() for s in must) and not any(s in n.lower() for s in avoid)]
    if not hits:
        return None
    return hits[-1] if last else hits[0]


def _quantity(names: Sequence[str], words: Sequence[str], rate: bool) -> int | None:
    """Index of a tip quantity (bending/torsion, displacement or rate); outermost station without "tip"."""
    for word in words:
        must = [word, "rate"] if rate else [word]
        avoid: list[str] = [] if rate else ["rate"]
        k = _find(names, [*must, "tip"], avoid)
        if k is None:
            k = _find(names, must, avoid, last=True)
        if k is not None:
            return k
    return None


_BEND = ("bend",)
_TORSION = ("torsion", "twist")


def tip_channels(names: Sequence[str], limit: int = 4) -> list[int]:
    """Wing-tip bending, torsion, bending rate, torsion rate (those present), else the first outputs."""
    found = [_quantity(names, _BEND, False), _quantity(names, _TORSION, False),
             _quantity(names, _BEND, True), _quantity(names, _TORSION, True)]
    out: list[int] = []
    for k in found:
        if k is not None and k not in out:
            out.append(k)
    if not out:
        out = list(range(min(limit, len(names))))
    return out[:limit]


def bending_channel(names: Sequence[str]) -> int:
    """Tip bending displacement, else the first output."""
    k = _quantity(names, _BEND, False)
    return 0 if k is None else k


def pitch_rate_channel(names: Sequence[str]) -> int | None:
    """Pitch rate (``q`` / ``pitch_rate``), ``None`` when there is none."""
    for k, n in enumerate(names):
        low = n.lower()
        if low == "q" or "pitch_rate" in low or "pitchrate" in low:
            return k
    return None


def unit(name: str) -> str:
    """Physical unit guessed from an output name (m, rad, m/s, rad/s), ``-`` when unknown."""
    low = name.lower()
    rate = "rate" in low or low == "q" or low.endswith("_dot")
    if "bend" in low or "disp" in low or "heave" in low:
        base = "m"
    elif any(w in low for w in ("torsion", "twist", "alpha", "theta", "pitch")) or low == "q":
        base = "rad"
    else:
        return "-"
    return f"{base}/s" if rate else base


def label(name: str) -> str:
    """Axis label ``name (unit)``."""
    return f"{name} ({unit(name)})"


# ----------------------------------------------------------------------------------------------- excitation


@dataclass(frozen=True)
class Excitation:
    """The input channel the report excites: the first disturbance if any, else the first control input."""

    kind: Literal["disturbance", "control"]
    channel: int
    name: str

    @property
    def describe(self) -> str:
        return f"disturbance '{self.name}'" if self.kind == "disturbance" else f"control input '{self.name}'"


def excitation(model: StateSpaceModel) -> Excitation:
    if model.n_disturbances:
        return Excitation("disturbance", 0, model.disturbance_names[0])
    return Excitation("control", 0, model.input_names[0])


@dataclass(frozen=True)
class TimeSetup:
    """Time grid and input signal of a comparison (gust ``1 - cos`` on a disturbance, else a unit step)."""

    t: FloatArray
    signal: FloatArray
    text: str


def _natural_frequencies(eigs: ComplexArray) -> FloatArray:
    w = np.abs(eigs)
    return np.asarray(w[w > 1e-9], dtype=np.float64)


def time_setup(model: StateSpaceModel, exc: Excitation, aero_eigs: ComplexArray, *, points: int = 2001) -> TimeSetup:
    """Horizon of ~10 periods of the lowest aeroelastic mode (2 ... 10 s, shorter when a mode grows)."""
    freqs = _natural_frequencies(aero_eigs)
    if freqs.size == 0:
        freqs = _natural_frequencies(np.linalg.eigvals(model.a).astype(np.complex128))
    w1 = float(freqs.min()) if freqs.size else 1.0
    period = 2.0 * np.pi / w1
    horizon = float(np.clip(10.0 * period, 2.0, 10.0))
    top = float(np.max(np.linalg.eigvals(model.a).real)) if model.n_states else 0.0
    if top > 0:
        horizon = float(np.clip(min(horizon, 5.0 / top), 1.0, horizon))
    t = time_grid(horizon, horizon / (points - 1))
    if exc.kind == "disturbance":
        duration = float(np.clip(period, 0.05, 0.5 * horizon))
        sig = one_minus_cosine_gust(t, amplitude=1.0, duration=duration)
        text = f"1 - cos gust of peak 1 and duration {duration:.3g} s on {exc.describe}"
    else:
        sig = np.ones_like(t)
        text = f"unit step on {exc.describe}"
    return TimeSetup(t, np.asarray(sig, dtype=np.float64), text)


def time_response(model: StateSpaceModel, exc: Excitation, setup: TimeSetup) -> FloatArray:
    """Outputs ``(K, ny)`` for the excitation signal of ``setup``."""
    k = setup.t.size
    col = np.zeros((k, model.n_disturbances if exc.kind == "disturbance" else model.n_inputs))
    col[:, exc.channel] = setup.signal
    if exc.kind == "disturbance":
        return forced_response(model, setup.t, w=col)
    return forced_response(model, setup.t, col)


def omega_grid(eigs: ComplexArray, points: int = 600, *, low: float = 0.1, high: float = 3.0) -> FloatArray:
    """Log-spaced frequencies (rad/s) from ``low`` times the lowest to ``high`` times the highest natural frequency."""
    w = _natural_frequencies(eigs)
    lo, hi = (float(w.min()), float(w.max())) if w.size else (1.0, 10.0)
    return np.asarray(np.geomspace(low * lo, high * hi, points), dtype=np.float64)


def magnitude(model: StateSpaceModel, exc: Excitation, omega: FloatArray, outputs: Sequence[int]) -> FloatArray:
    """``|G(j omega)|`` from the excitation channel to the given outputs, shape ``(K, len(outputs))``."""
    g = frequency_response(model, omega, inputs=exc.kind)
    return np.asarray(np.abs(g[:, list(outputs), exc.channel]), dtype=np.float64)


def comparison_points(parameter: FloatArray) -> list[int]:
    """Grid points nearest Mach 0.7 and 0.8 when both lie in the envelope, else nearest 1/3 and 2/3 of it."""
    lo, hi = float(parameter[0]), float(parameter[-1])
    targets: Sequence[float] = PAPER_MACH
    picks = [int(np.argmin(np.abs(parameter - m))) for m in targets]
    if not all(lo <= m <= hi for m in targets) or len(set(picks)) < len(picks):
        targets = (lo + (hi - lo) / 3.0, lo + 2.0 * (hi - lo) / 3.0)
        picks = [int(np.argmin(np.abs(parameter - m))) for m in targets]
    out: list[int] = []
    for k in picks:
        if k not in out:
            out.append(k)
    return out


def mark_unstable(ax: Axes) -> None:
    """Shade the right half-plane of a root-locus axes (call after the limits are set)."""
    x0, x1 = ax.get_xlim()
    if x1 > 0:
        ax.axvspan(max(x0, 0.0), x1, color="tab:red", alpha=0.08, lw=0, label="unstable region")
        ax.set_xlim(x0, x1)
    ax.axvline(0.0, color="k", lw=0.6)
