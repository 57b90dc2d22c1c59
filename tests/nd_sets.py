"""Synthetic smooth modal sets on N-D grids with known mode identities (shared by the N-D tests).

Each true mode ``j`` has a natural frequency and a damping ratio that vary smoothly over the
axes; modes 0 and 1 cross in frequency along axis 0, modes 2 and 3 along the last axis, and mode
4 goes unstable (negative damping) towards the upper end of axis 0.  Their residue shapes are
fixed random vectors, slowly tilted over the grid.  Every point's model is the block-diagonal
realisation of these modes in a random dense basis of its own (``x = T z``, ``T`` well
conditioned), so that modal form sees nothing of the identities.

With ``real=r``, ``r`` weakly observable real modes are added (like aerodynamic lag roots): their
eigenvalues vary smoothly and never meet (:func:`real_truth`), their residues are 1e-3 of the
oscillatory modes' and point in a new random direction at every point, so that eq. (12) cannot
tell them apart.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lpv_model_server import ModelSet, StateSpaceModel
from lpv_model_server.parameter_grid import ParameterGrid

N_MODES = 6


def truth(grid: ParameterGrid) -> np.ndarray:
    """True eigenvalues ``(p, N_MODES)`` (upper half plane) of every point."""
    u = (grid.points - [v[0] for v in grid.values]) / [max(v[-1] - v[0], 1e-300) for v in grid.values]
    first, last = u[:, 0], u[:, -1]
    omega = np.stack([
        10.0 + 4.0 * first,            # crosses mode 1 along axis 0
        12.0 - 4.0 * first,
        20.0 + 3.0 * last,             # crosses mode 3 along the last axis
        22.0 - 3.0 * last,
        30.0 + 1.0 * first + 0.5 * last,
        40.0 - 1.0 * last,
    ], axis=1)
    one = np.ones_like(first)
    zeta = np.stack([
        0.05 + 0.01 * last, 0.03 + 0.01 * first, 0.04 * one, 0.06 - 0.01 * first,
        0.02 - 0.04 * first,           # unstable beyond u0 = 0.5
        0.08 * one,
    ], axis=1)
    return -zeta * omega + 1j * omega * np.sqrt(1.0 - zeta ** 2)


def real_truth(grid: ParameterGrid, count: int) -> np.ndarray:
    """True real eigenvalues ``(p, count)`` of the weakly observable real modes, in decreasing order."""
    u = (grid.points - [v[0] for v in grid.values]) / [max(v[-1] - v[0], 1e-300) for v in grid.values]
    scale = 1.0 + 0.3 * u[:, 0] + 0.2 * u[:, -1]
    return -np.outer(scale, 2.0 + 3.0 * np.arange(count)) - 0.4 * np.outer(u[:, 0] * u[:, -1], np.arange(count))


def modal_set(axes: dict[str, Sequence[float]], *, seed: int = 0, corrupt: int | None = None,
              real: int = 0) -> ModelSet:
    """The set on ``axes`` (2 inputs, 1 disturbance, 5 outputs, no rigid states).

    ``corrupt``: at this flat point, the input and output shapes of modes 0 and 2 are exchanged
    with those of modes 1 and 3 respectively, while the eigenvalues stay (a mislabelled point).
    """
    grid = ParameterGrid(axes)
    rng = np.random.default_rng(seed)
    lam = truth(grid)
    nu, nw, ny = 2, 1, 5
    b0 = rng.normal(size=(N_MODES, nu + nw)) + 1j * rng.normal(size=(N_MODES, nu + nw))
    c0 = rng.normal(size=(N_MODES, ny)) + 1j * rng.normal(size=(N_MODES, ny))
    tilt_b = 0.05 * (rng.normal(size=(N_MODES, nu + nw)) + 1j * rng.normal(size=(N_MODES, nu + nw)))
    tilt_c = 0.05 * (rng.normal(size=(N_MODES, ny)) + 1j * rng.normal(size=(N_MODES, ny)))
    models = []
    n = 2 * N_MODES + real
    lags = real_truth(grid, real)
    for i in range(grid.size):
        s = float(np.mean(grid.multi_index(i)))
        beta, gamma = b0 + s * tilt_b, c0 + s * tilt_c
        if i == corrupt:
            gamma = gamma[[1, 0, 3, 2, 4, 5]]
        a = np.zeros((n, n))
        bw = np.zeros((n, nu + nw))
        c = np.zeros((ny, n))
        for j in range(N_MODES):
            o = 2 * j
            a[o:o + 2, o:o + 2] = [[lam[i, j].real, lam[i, j].imag], [-lam[i, j].imag, lam[i, j].real]]
            bw[o], bw[o + 1] = 2.0 * beta[j].real, -2.0 * beta[j].imag
            c[:, o], c[:, o + 1] = gamma[j].real, gamma[j].imag
        for k in range(real):
            o = 2 * N_MODES + k
            a[o, o] = lags[i, k]
            bw[o], c[:, o] = 1e-3 * rng.normal(size=nu + nw), 1e-3 * rng.normal(size=ny)
        t = np.eye(n) + 0.3 * rng.normal(size=(n, n)) / np.sqrt(n)
        ti = np.linalg.inv(t)
        models.append(StateSpaceModel(t @ a @ ti, t @ bw[:, :nu], c @ ti, None, t @ bw[:, nu:]))
    return ModelSet.on_grid(grid, models)


def identities(aligned_eigenvalues: np.ndarray, grid: ParameterGrid) -> np.ndarray:
    """For every point and aligned mode, the true mode whose eigenvalue it carries, shape (p, m)."""
    lam = truth(grid)
    d = np.abs(aligned_eigenvalues[:, :, None] - lam[:, None, :])
    return np.argmin(d, axis=2)
