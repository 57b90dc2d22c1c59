"""Following the aeroelastic modes of the generated models over Mach (for calibration and checks).

The eigenvalues of each model are matched to those at the previous Mach number by the
similarity of their eigenvectors (restricted to ``[alpha, q, eta, eta']``, lag states
excluded), starting from a low Mach number where every mode is close to its in-vacuo
shape.  This is independent of the modal-alignment algorithm of the core library and is
used here only to name the modes of the physics model ("torsion 1" is unstable at ...).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.optimize
from numpy.typing import NDArray

from ..errors import ConvergenceError
from .config import WingConfig
from .generator import WingAssembly, _matrices, assemble

__all__ = ["TrackedModes", "track_modes"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


@dataclass(frozen=True, eq=False)
class TrackedModes:
    """Eigenvalues followed over Mach.

    Attributes
    ----------
    mach : ndarray, shape (p,)
        The requested Mach numbers.
    eigenvalues : ndarray, shape (p, m), complex
        Aeroelastic eigenvalue (upper half plane) of each in-vacuo mode, rad/s.
    short_period : ndarray, shape (p,), complex
        Short-period eigenvalue (upper half plane), rad/s.
    labels : tuple of str
        In-vacuo labels of the columns ("bending 1", "torsion 1", ...).
    """

    mach: FloatArray
    eigenvalues: ComplexArray
    short_period: ComplexArray
    labels: tuple[str, ...]

    def column(self, label: str) -> ComplexArray:
        """Eigenvalues of the mode called ``label`` over Mach."""
        return self.eigenvalues[:, self.labels.index(label)]

    @property
    def frequency(self) -> FloatArray:
        """Natural frequencies ``|lambda|``, rad/s."""
        return np.asarray(np.abs(self.eigenvalues), dtype=np.float64)

    @property
    def damping_ratio(self) -> FloatArray:
        """Damping ratios ``-Re(lambda) / |lambda|``."""
        return np.asarray(-self.eigenvalues.real / np.abs(self.eigenvalues), dtype=np.float64)


def _oscillatory(asm: WingAssembly, mach: float) -> tuple[ComplexArray, ComplexArray]:
    a = _matrices(asm, mach)[0]
    lam, vec = np.linalg.eig(a)
    keep = lam.imag > 1e-8 * np.maximum(1.0, np.abs(lam))
    n_core = 2 + 2 * asm.n_modes
    v = vec[:n_core, keep]
    v = v / np.linalg.norm(v, axis=0)[None, :]
    return lam[keep].astype(np.complex128), v.astype(np.complex128)


def track_modes(cfg: WingConfig | WingAssembly, mach: Sequence[float], *, start: float = 0.02,
                step: float = 0.005) -> TrackedModes:
    """Follow the short period and every aeroelastic mode from Mach ``start`` through ``mach``.

    Parameters
    ----------
    cfg : WingConfig or WingAssembly
    mach : sequence of float
        Increasing Mach numbers at which to report.
    start : float, optional
        Mach number where the tracking starts (modes close to in vacuo).
    step : float, optional
        Largest Mach step of the continuation.

    Raises
    ------
    ConvergenceError
        If a mode stops being oscillatory (no complex pair to follow).
    """
    asm = cfg if isinstance(cfg, WingAssembly) else assemble(cfg)
    want = np.asarray(mach, dtype=np.float64)
    m = asm.n_modes
    n_core = 2 + 2 * m
    grid = np.unique(np.concatenate([np.arange(start, want.max() + step, step), want]))
    grid = grid[grid <= want.max() + 1e-12]
    # reference vectors at the start: short period = alpha/q, mode j = eta_j / eta_j'
    lam, vec = _oscillatory(asm, float(grid[0]))
    ref = np.zeros((n_core, m + 1), dtype=np.complex128)
    ref[0:2, 0] = 1.0
    for j in range(m):
        ref[2 + j, j + 1] = 1.0
        ref[2 + m + j, j + 1] = 1.0j * asm.beam.omega[j] / max(asm.beam.omega[j], 1.0)
    scale = np.ones(n_core)
    scale[2 + m:] = 1.0 / np.maximum(asm.beam.omega, 1.0)
    out = np.zeros((want.size, m + 1), dtype=np.complex128)
    for mk in grid:
        lam, vec = _oscillatory(asm, float(mk))
        if lam.size < m + 1:
            raise ConvergenceError(
                f"at Mach {mk:.4f} only {lam.size} oscillatory eigenvalue pairs remain for {m + 1} modes "
                f"(short period + {m}); a mode has become real (divergence or overdamping)")
        vs = vec * scale[:, None]
        rs = ref * scale[:, None]
        vs /= np.linalg.norm(vs, axis=0)[None, :]
        rs /= np.linalg.norm(rs, axis=0)[None, :]
        sim = np.abs(np.conj(rs.T) @ vs)
        rows, cols = scipy.optimize.linear_sum_assignment(-sim)
        order = cols[np.argsort(rows)]
        ref = vec[:, order]
        hit = np.flatnonzero(np.isclose(want, mk, atol=1e-12))
        if hit.size:
            out[hit[0]] = lam[order]
    return TrackedModes(mach=want, eigenvalues=out[:, 1:], short_period=out[:, 0], labels=asm.beam.labels)
